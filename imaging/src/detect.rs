//! Detection in one radiograph (the paper's chain): circular mask, background removal,
//! segmentation of metal and bone, connected components, morphological clean-up, skeletons,
//! centreline fits refined on sub-pixel bone edges, and the fragments' fracture ends.

use image::{GrayImage, Luma};
use imageproc::distance_transform::Norm;
use imageproc::morphology::{Mask, close, grayscale_open, open};
use imageproc::region_labelling::{Connectivity, connected_components};
use serde::Serialize;

use crate::attenuation::{Attenuation, Circle, find_field};
use crate::error::ImagingError;
use crate::geometry::{ProximalSide, ViewGeometry};
use crate::marker::{MarkerDetection, fit_marker};
use crate::render::Image16;
use crate::thinning::{Binary, thin};

/// Downsampling of the segmentation stage.
const FACTOR: usize = 4;
/// Quantisation of attenuation for the grayscale opening (u8 levels per unit).
const LEVELS_PER_UNIT: f32 = 40.0;
/// Residual attenuation above the background that counts as metal.
const METAL_RESIDUAL: f32 = 1.5;
/// Residual attenuation somewhere along a pin (steel across a 5 mm pin adds about 4.5).
const PIN_RESIDUAL: f32 = 3.0;

/// One fragment's centreline in the image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Centreline {
    /// The fracture end on the centreline, px.
    pub end_px: [f64; 2],
    /// A point towards the fragment's far end (inside the field), px.
    pub far_px: [f64; 2],
    /// RMS distance of the edge midpoints from the line, px.
    pub rms_px: f64,
    /// Edge midpoints used.
    pub samples: usize,
    /// Length of the axis fit, from the fracture end, px.
    pub fit_length_px: f64,
    /// Half the shaft's width measured in this image, px: the median of the edge profiles' half-
    /// maximum widths over the fit (the bone mask's own estimate when there are none).
    pub half_width_px: f64,
}

/// Settings of the detection that are not in the view's sidecar.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DetectOptions {
    /// Length of diaphysis from each fracture end over which the shaft axis is fitted, mm at
    /// the isocentre (default 60, as the twin's anatomical frames).
    pub axis_fit_length_mm: f64,
}

impl Default for DetectOptions {
    fn default() -> Self {
        Self {
            axis_fit_length_mm: 60.0,
        }
    }
}

/// Everything detected in one view.
#[derive(Debug, Clone, Serialize)]
pub struct Detection {
    /// The circular field used.
    pub field: Circle,
    /// The marker.
    pub marker: MarkerDetection,
    /// The hip-side fragment.
    pub proximal: Centreline,
    /// The knee-side fragment.
    pub distal: Centreline,
    /// The half-pins seen, each with the fragment that holds it.
    pub pins: Vec<crate::pins::PinImage>,
}

struct Component {
    pixels: Vec<(usize, usize)>,
}

impl Component {
    fn centroid(&self) -> [f64; 2] {
        let n = self.pixels.len() as f64;
        let sx: f64 = self.pixels.iter().map(|p| p.0 as f64).sum();
        let sy: f64 = self.pixels.iter().map(|p| p.1 as f64).sum();
        [sx / n, sy / n]
    }

    /// Second-moment eigenvalues (largest first).
    fn spread(&self) -> (f64, f64) {
        let c = self.centroid();
        let n = self.pixels.len() as f64;
        let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
        for p in &self.pixels {
            let (dx, dy) = (p.0 as f64 - c[0], p.1 as f64 - c[1]);
            xx += dx * dx;
            xy += dx * dy;
            yy += dy * dy;
        }
        let (xx, xy, yy) = (xx / n, xy / n, yy / n);
        let mean = 0.5 * (xx + yy);
        let root = (0.25 * (xx - yy).powi(2) + xy * xy).sqrt();
        (mean + root, (mean - root).max(0.0))
    }
}

fn components(binary: &GrayImage, min_pixels: usize) -> Vec<Component> {
    let labels = connected_components(binary, Connectivity::Eight, Luma([0u8]));
    let mut by_label: std::collections::BTreeMap<u32, Vec<(usize, usize)>> = Default::default();
    for (x, y, p) in labels.enumerate_pixels() {
        if p[0] > 0 {
            by_label
                .entry(p[0])
                .or_default()
                .push((x as usize, y as usize));
        }
    }
    let mut out: Vec<Component> = by_label
        .into_values()
        .filter(|v| v.len() >= min_pixels)
        .map(|pixels| Component { pixels })
        .collect();
    out.sort_by_key(|c| std::cmp::Reverse(c.pixels.len()));
    out
}

/// Total-least-squares line through points: centroid and unit direction.
fn fit_line(points: &[[f64; 2]]) -> Option<([f64; 2], [f64; 2])> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let c = [
        points.iter().map(|p| p[0]).sum::<f64>() / n,
        points.iter().map(|p| p[1]).sum::<f64>() / n,
    ];
    let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
    for p in points {
        let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
        xx += dx * dx;
        xy += dx * dy;
        yy += dy * dy;
    }
    let angle = 0.5 * (2.0 * xy).atan2(xx - yy);
    let d = [angle.cos(), angle.sin()];
    (xx + yy > 0.0).then_some((c, d))
}

/// The outer edges of a bone across the line at `p` (direction `d`): the sub-pixel midpoint and
/// the width between the edges, px.
fn edge_midpoint(
    att: &Attenuation,
    p: [f64; 2],
    d: [f64; 2],
    half_width: f64,
) -> Option<([f64; 2], f64)> {
    let normal = [-d[1], d[0]];
    let reach = 2.0 * half_width;
    let step = 0.5;
    let n = (2.0 * reach / step) as usize;
    let profile: Vec<f64> = (0..=n)
        .map(|k| {
            let s = -reach + k as f64 * step;
            att.sample(p[0] + s * normal[0], p[1] + s * normal[1])
        })
        .collect();
    // Remove the soft tissue's sloping shadow: a straight line through the background at both
    // ends of the profile (a shaft off the thigh's centre sits on a gradient that would
    // otherwise pull the half-way crossings towards the darker side).
    let edge = 6.min(n / 4).max(1);
    // Both ends must be plain soft tissue: flat, with nothing dense (the coin, a pin, the other
    // fragment's edge) in them.
    let spread = |seg: &[f64]| {
        seg.iter().copied().fold(f64::MIN, f64::max) - seg.iter().copied().fold(f64::MAX, f64::min)
    };
    if spread(&profile[..edge]) > 0.15 || spread(&profile[n + 1 - edge..]) > 0.15 {
        return None;
    }
    let left = profile[..edge].iter().sum::<f64>() / edge as f64;
    let right = profile[n + 1 - edge..].iter().sum::<f64>() / edge as f64;
    let centre_left = 0.5 * (edge as f64 - 1.0);
    let centre_right = n as f64 - centre_left;
    let profile: Vec<f64> = profile
        .iter()
        .enumerate()
        .map(|(k, v)| {
            v - (left + (right - left) * (k as f64 - centre_left) / (centre_right - centre_left))
        })
        .collect();
    let peak = profile.iter().copied().fold(f64::MIN, f64::max);
    // Bone adds about 1 (two 8 mm cortices; up to 2 for a thick shaft seen along its cortex);
    // steel across the shaft adds several times more (a pin's threshold).
    if !(0.1..=f64::from(PIN_RESIDUAL)).contains(&peak) {
        return None;
    }
    let level = 0.5 * peak;
    let first = (0..n).find(|&k| profile[k] < level && profile[k + 1] >= level)?;
    let last = (0..n)
        .rev()
        .find(|&k| profile[k] >= level && profile[k + 1] < level)?;
    let f1 = (level - profile[first]) / (profile[first + 1] - profile[first]);
    let f2 = (profile[last] - level) / (profile[last] - profile[last + 1]);
    let s1 = -reach + (first as f64 + f1) * step;
    let s2 = -reach + (last as f64 + f2) * step;
    let width = s2 - s1;
    if !(0.5 * half_width..=3.0 * half_width).contains(&width) {
        return None;
    }
    let s = 0.5 * (s1 + s2);
    Some(([p[0] + s * normal[0], p[1] + s * normal[1]], width))
}

/// Skeleton points of a component, full-resolution coordinates.
fn skeleton_points(att: &Attenuation, component: &Component) -> Vec<[f64; 2]> {
    let mut skeleton = Binary::new(att.width / FACTOR, att.height / FACTOR);
    for &(x, y) in &component.pixels {
        skeleton.pixels[y * skeleton.width + x] = true;
    }
    thin(&mut skeleton);
    skeleton
        .points()
        .into_iter()
        .map(|p| to_full(p.0 as f64, p.1 as f64))
        .collect()
}

fn to_full(x: f64, y: f64) -> [f64; 2] {
    [
        x * FACTOR as f64 + 0.5 * FACTOR as f64,
        y * FACTOR as f64 + 0.5 * FACTOR as f64,
    ]
}

/// A fragment's centreline from the skeleton points that belong to it alone (`own`), refined on
/// sub-pixel edge midpoints over that part; its fracture end is the sharpest fall of the mean
/// attenuation along the line, walking from its own part towards `towards` (where the bone ends,
/// the attenuation drops by the bone's share whether or not the other fragment continues
/// alongside in projection).
/// Edge midpoints and widths (px) every 3 px along the line `(c, d)`: at the parameters
/// `base + sign t` for `t` from `t0` to `t1` (px), at the points inside the field that `keep`
/// accepts.
fn edge_samples(
    att: &Attenuation,
    (c, d): ([f64; 2], [f64; 2]),
    half_width: f64,
    (base, sign): (f64, f64),
    (t0, t1): (f64, f64),
    keep: impl Fn([f64; 2]) -> bool,
) -> Vec<([f64; 2], f64)> {
    let mut out = Vec::new();
    let mut t = t0;
    while t <= t1 {
        let s = base + sign * t;
        let p = [c[0] + s * d[0], c[1] + s * d[1]];
        if keep(p)
            && att.field.contains(p[0], p[1], 2.0 * half_width)
            && let Some(m) = edge_midpoint(att, p, d, half_width)
        {
            out.push(m);
        }
        t += 3.0;
    }
    out
}

/// The points within three median absolute deviations (and half a pixel) of their fitted line;
/// `None` for fewer than five points.
fn trim_outliers(points: &[[f64; 2]]) -> Option<Vec<[f64; 2]>> {
    if points.len() < 5 {
        return None;
    }
    let (c0, d0) = fit_line(points)?;
    let dist: Vec<f64> = points
        .iter()
        .map(|m| ((m[0] - c0[0]) * -d0[1] + (m[1] - c0[1]) * d0[0]).abs())
        .collect();
    let mut sorted = dist.clone();
    sorted.sort_by(f64::total_cmp);
    let mad = sorted[sorted.len() / 2].max(0.05);
    Some(
        points
            .iter()
            .zip(&dist)
            .filter(|(_, e)| **e <= 3.0 * mad + 0.5)
            .map(|(m, _)| *m)
            .collect(),
    )
}

fn centreline(
    att: &Attenuation,
    own: &[[f64; 2]],
    half_width: f64,
    towards: [f64; 2],
    reach: f64,
    fit_px: f64,
    other: Option<([f64; 2], [f64; 2])>,
) -> Option<Centreline> {
    let (c, d) = fit_line(own)?;
    let along = |p: [f64; 2]| (p[0] - c[0]) * d[0] + (p[1] - c[1]) * d[1];
    let (lo, hi) = own.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(along(*p)), hi.max(along(*p)))
    });
    let samples = edge_samples(
        att,
        (c, d),
        half_width,
        (0.0, 1.0),
        (lo + 0.3 * half_width, hi - 0.3 * half_width),
        |_| true,
    );
    // Where the other fragment touches this one in projection, the outer edge found on that
    // side is the other's and the width grows; towards the knee and the hip a real femur
    // flares. Both only widen it: keep samples of the diaphysis' width, the narrow end of the
    // distribution (its first quintile; on a cylinder the same as the median).
    let mut widths: Vec<f64> = samples.iter().map(|m| m.1).collect();
    widths.sort_by(f64::total_cmp);
    let median_width = widths.get(widths.len() / 5).copied().unwrap_or(0.0);
    let mut mids: Vec<[f64; 2]> = samples
        .iter()
        .filter(|m| (m.1 - median_width).abs() <= 0.04 * median_width + 1.0)
        .map(|m| m.0)
        .collect();
    // Trim outliers (3 median absolute deviations) and refit.
    if let Some(kept) = trim_outliers(&mids) {
        mids = kept;
    }
    let (c, d) = if mids.len() >= 5 {
        fit_line(&mids)?
    } else {
        (c, d)
    };
    let along = |p: [f64; 2]| (p[0] - c[0]) * d[0] + (p[1] - c[1]) * d[1];
    let (lo, hi) = own.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(along(*p)), hi.max(along(*p)))
    });
    let middle = 0.5 * (lo + hi);
    let facing = if along(towards) >= middle { 1.0 } else { -1.0 };
    let start_s = middle;
    // Mean and largest attenuation across the central half of the shaft, every 0.5 px along
    // the line.
    let band = |s: f64| {
        let normal = [-d[1], d[0]];
        let p = [c[0] + s * d[0], c[1] + s * d[1]];
        let n = 9;
        let values = (0..n).map(|k| {
            let o = (k as f64 / (n - 1) as f64 - 0.5) * half_width;
            att.sample(p[0] + o * normal[0], p[1] + o * normal[1])
        });
        let (sum, max) = values.fold((0.0, f64::MIN), |(s, m), v| (s + v, m.max(v)));
        (sum / n as f64, max)
    };
    let step = 0.5;
    // The end lies between this fragment's own part and the other fragment's: never search past
    // the other's centre (beyond it lie the coin, pins and the field's edge).
    let reach = reach.min(((along(towards) - start_s) * facing).max(0.0) + half_width);
    let count = (reach / step) as usize;
    let (profile, peaks): (Vec<f64>, Vec<f64>) = (0..count)
        .map(|k| band(start_s + facing * k as f64 * step))
        .unzip();
    // A pin across the shaft is a spike of metal, not the fracture: candidates whose window
    // comes within a third of a shaft half-width of a sample denser than bones could make it (the
    // profile's median plus 1.5; steel across a 5 mm pin adds some 4.5) are skipped.
    let mut sorted = profile.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
    let guard = (0.35 * half_width / step) as usize;
    let mut near_metal = vec![false; profile.len()];
    for (k, v) in peaks.iter().enumerate() {
        if *v > median + 1.5 {
            let lo = k.saturating_sub(guard);
            let hi = (k + guard).min(profile.len() - 1);
            near_metal[lo..=hi].iter_mut().for_each(|m| *m = true);
        }
    }
    // Bridge each guarded run linearly between the samples either side of it, so that the
    // blurred flanks of a pin do not pose as the end.
    let mut profile = profile;
    let mut k = 0;
    while k < profile.len() {
        if !near_metal[k] {
            k += 1;
            continue;
        }
        let start = k;
        while k < profile.len() && near_metal[k] {
            k += 1;
        }
        let before = start.checked_sub(1).map(|i| profile[i]);
        let after = profile.get(k).copied();
        let (a, b) = match (before, after) {
            (Some(a), Some(b)) => (a, b),
            (Some(a), None) => (a, a),
            (None, Some(b)) => (b, b),
            (None, None) => (median, median),
        };
        let span = (k - start + 1) as f64;
        for (j, v) in profile[start..k].iter_mut().enumerate() {
            *v = a + (b - a) * (j + 1) as f64 / span;
        }
    }
    let lag = (0.25 * half_width / step).max(2.0) as usize;
    let mut best = None;
    for k in 0..profile.len().saturating_sub(lag) {
        let s = start_s + facing * k as f64 * step;
        if !att
            .field
            .contains(c[0] + s * d[0], c[1] + s * d[1], 0.5 * half_width)
        {
            break;
        }
        if near_metal[k] || near_metal[k + lag] {
            continue;
        }
        let drop = profile[k] - profile[k + lag];
        if best.is_none_or(|(_, b)| drop > b) {
            best = Some((k, drop));
        }
    }
    let (k, drop) = best?;
    if drop < 0.05 {
        return None;
    }
    // The half-way crossing between the levels before and after the fall.
    let before = profile[k];
    let after = profile[k + lag];
    let level = 0.5 * (before + after);
    let mut end_k = k as f64 + 0.5 * lag as f64;
    for j in k..k + lag {
        if profile[j] >= level && profile[j + 1] < level {
            end_k = j as f64 + (profile[j] - level) / (profile[j] - profile[j + 1]);
            break;
        }
    }
    let end = start_s + facing * end_k * step;
    let end_px = [c[0] + end * d[0], c[1] + end * d[1]];
    // The local axis: refit on the diaphysis within the stated length of the fracture end (a
    // bowed shaft's axis turns along it; the metaphysis flares), as the anatomical frames do.
    // There the shaft's width changes by a few per cent; where the other fragment overlaps in
    // projection, or a pin crosses, the width found changes by more than a tenth (narrower
    // where two bones add, wider where an edge is another's): those samples are left out, then
    // outliers beyond three median deviations.
    // The edges are sampled afresh along the whole length from the end (the skeleton may not
    // reach the end where the fragments overlap in projection).
    // Where the other fragment lies beside this one in projection (its centreline within
    // three half-widths: its silhouette reaches into this one's edge profile), the edges are
    // partly the other's: those samples are left out. `other` is its end and the unit
    // direction into it.
    let beside = |p: [f64; 2]| {
        other.is_some_and(|(o, into)| {
            let r = [p[0] - o[0], p[1] - o[1]];
            let along_other = r[0] * into[0] + r[1] * into[1];
            let across = (r[0] * -into[1] + r[1] * into[0]).abs();
            along_other > -half_width && across < 3.0 * half_width
        })
    };
    let in_span = edge_samples(
        att,
        (c, d),
        half_width,
        (end, -facing),
        (0.3 * half_width, fit_px),
        |p| !beside(p),
    );
    let mut widths: Vec<f64> = in_span.iter().map(|m| m.1).collect();
    widths.sort_by(f64::total_cmp);
    let typical = widths.get(widths.len() / 2).copied().unwrap_or(0.0);
    let near: Vec<[f64; 2]> = in_span
        .iter()
        .filter(|m| (m.1 - typical).abs() <= 0.1 * typical)
        .map(|m| m.0)
        .collect();
    let near = trim_outliers(&near).unwrap_or(near);
    let (c, d, mids) = match (near.len() >= 5).then(|| fit_line(&near)).flatten() {
        Some((c2, mut d2)) => {
            if d2[0] * d[0] + d2[1] * d[1] < 0.0 {
                d2 = [-d2[0], -d2[1]];
            }
            (c2, d2, near)
        }
        None => (c, d, mids),
    };
    let along = |p: [f64; 2]| (p[0] - c[0]) * d[0] + (p[1] - c[1]) * d[1];
    let end = along(end_px);
    let span = mids
        .iter()
        .map(|m| (facing * (end - along(*m))).max(0.0))
        .fold(0.0, f64::max);
    let rms = if mids.is_empty() {
        0.0
    } else {
        (mids
            .iter()
            .map(|m| ((m[0] - c[0]) * -d[1] + (m[1] - c[1]) * d[0]).powi(2))
            .sum::<f64>()
            / mids.len() as f64)
            .sqrt()
    };
    let far = end - facing * span.max(half_width);
    Some(Centreline {
        end_px: [c[0] + end * d[0], c[1] + end * d[1]],
        far_px: [c[0] + far * d[0], c[1] + far * d[1]],
        rms_px: rms,
        samples: mids.len(),
        fit_length_px: span,
        half_width_px: if typical > 0.0 {
            0.5 * typical
        } else {
            half_width
        },
    })
}

/// Run the whole chain on one image with its geometry, with the default options.
pub fn detect(image: &Image16, geometry: &ViewGeometry) -> Result<Detection, ImagingError> {
    detect_with(image, geometry, &DetectOptions::default())
}

/// Run the whole chain on one image with its geometry.
pub fn detect_with(
    image: &Image16,
    geometry: &ViewGeometry,
    options: &DetectOptions,
) -> Result<Detection, ImagingError> {
    if image.width() != geometry.width_px || image.height() != geometry.height_px {
        return Err(ImagingError::SizeMismatch {
            image: [image.width(), image.height()],
            sidecar: [geometry.width_px, geometry.height_px],
        });
    }
    let field = match geometry.field_of_view_diameter_mm {
        Some(d) => Circle {
            centre_px: geometry.principal_point_px,
            radius_px: 0.5 * d / geometry.pixel_pitch_mm,
        },
        None => find_field(image).ok_or(ImagingError::NoField)?,
    };
    let att = Attenuation::new(image, field);
    // Background: a grayscale opening wider than the coin and the shafts, at 1/4 resolution.
    let (w, h, low) = att.downsample(FACTOR);
    let quantised = GrayImage::from_fn(w as u32, h as u32, |x, y| {
        Luma([(low[y as usize * w + x as usize] * LEVELS_PER_UNIT).clamp(0.0, 255.0) as u8])
    });
    let magnified_mm_per_px = geometry.pixel_pitch_mm / geometry.magnification();
    let coin_radius_low = 0.5 * geometry.marker.diameter_mm / magnified_mm_per_px / FACTOR as f64;
    let opening_radius = (coin_radius_low * 1.6).clamp(6.0, 120.0) as u8;
    let background = grayscale_open(&quantised, &Mask::disk(opening_radius));
    let residual: Vec<f32> = (0..w * h)
        .map(|k| low[k] - f32::from(background.as_raw()[k]) / LEVELS_PER_UNIT)
        .collect();
    let in_field_low = |x: usize, y: usize| {
        field.contains(
            (x * FACTOR) as f64 + 2.0,
            (y * FACTOR) as f64 + 2.0,
            3.0 * FACTOR as f64,
        )
    };
    // Metal: the coin is the compact one among the dense blobs.
    let metal = GrayImage::from_fn(w as u32, h as u32, |x, y| {
        let k = y as usize * w + x as usize;
        Luma([
            if in_field_low(x as usize, y as usize) && residual[k] > METAL_RESIDUAL {
                255
            } else {
                0
            },
        ])
    });
    let expected_area = std::f64::consts::PI * coin_radius_low * coin_radius_low;
    let metal_parts = components(&metal, 6);
    let coin = metal_parts
        .iter()
        .filter(|c| {
            let (major, minor) = c.spread();
            let area = c.pixels.len() as f64;
            minor > 0.0
                && (minor / major).sqrt() > 0.25
                && area > 0.1 * expected_area
                && area < 2.0 * expected_area
        })
        .max_by(|a, b| {
            let score = |c: &Component| {
                let (major, minor) = c.spread();
                (minor / major).sqrt() * (c.pixels.len() as f64).min(expected_area)
            };
            score(a).total_cmp(&score(b))
        })
        .ok_or(ImagingError::NoMarker {
            reason: "no compact dense blob of the coin's size in the field".into(),
        })?;
    // Every other dense part is a pin (seen end-on, a short blob); the elongated ones give
    // segments between the extremes of their pixels along their principal axis.
    // (Overlapping cortices seen edge-on can pass the metal threshold; steel across a pin adds
    // several times more.)
    let pin_parts: Vec<&Component> = metal_parts
        .iter()
        .filter(|c| !std::ptr::eq(*c, coin))
        .filter(|c| {
            c.pixels
                .iter()
                .any(|&(x, y)| residual[y * w + x] > PIN_RESIDUAL)
        })
        .collect();
    let coin_centre = coin.centroid();
    let seed = [
        coin_centre[0] * FACTOR as f64 + 2.0,
        coin_centre[1] * FACTOR as f64 + 2.0,
    ];
    let marker = fit_marker(&att, geometry, seed, coin_radius_low * FACTOR as f64)?;
    // Bone: above the background, not metal (with a margin), cleaned up. Pins are kept in
    // (cutting them out would cut the shaft at every pin) and their parts outside the bone
    // opened away: they are far thinner than a shaft.
    let mut excluded = metal.clone();
    for c in &pin_parts {
        for &(x, y) in &c.pixels {
            excluded.put_pixel(x as u32, y as u32, Luma([0]));
        }
    }
    let metal_margin = close(&excluded, Norm::LInf, 1);
    let metal_margin = imageproc::morphology::dilate(&metal_margin, Norm::LInf, 3);
    let bone = GrayImage::from_fn(w as u32, h as u32, |x, y| {
        let k = y as usize * w + x as usize;
        let keep = in_field_low(x as usize, y as usize)
            && residual[k] > 0.15
            && metal_margin.as_raw()[k] == 0;
        Luma([if keep { 255 } else { 0 }])
    });
    // The shafts' half-width, from the image itself: inside a ribbon of half-width w the
    // distance to the background is spread evenly over [0, w], so w is twice its median. The
    // candidates are the parts larger than the coin (whose size the sidecar states) and longer
    // than wide; the shafts are the thickest of them (the soft tissue's edges leave thin
    // ribbons; an overlap in projection or a pin moves a shaft's median little).
    let half_width_px = {
        let cleaned = close(&open(&bone, Norm::LInf, 1), Norm::L2, 3);
        let outside = GrayImage::from_fn(w as u32, h as u32, |x, y| {
            Luma([255 - cleaned.get_pixel(x, y)[0]])
        });
        let depth = imageproc::distance_transform::euclidean_squared_distance_transform(&outside);
        let mut thickness: Vec<f64> = components(&cleaned, expected_area as usize)
            .iter()
            .filter(|c| {
                let (major, minor) = c.spread();
                major > 4.0 * minor.max(1e-9)
            })
            .map(|c| {
                let mut inside: Vec<f64> = c
                    .pixels
                    .iter()
                    .map(|&(x, y)| depth.get_pixel(x as u32, y as u32)[0].sqrt())
                    .collect();
                inside.sort_by(f64::total_cmp);
                2.0 * inside[inside.len() / 2]
            })
            .collect();
        thickness.sort_by(|a, b| b.total_cmp(a));
        let Some(&thickest) = thickness.first() else {
            return Err(ImagingError::Fragments { found: 0 });
        };
        let shafts: Vec<f64> = thickness
            .iter()
            .take(2)
            .copied()
            .filter(|t| *t > 0.5 * thickest)
            .collect();
        shafts.iter().sum::<f64>() / shafts.len() as f64 * FACTOR as f64
    };
    let bone = if pin_parts.is_empty() {
        bone
    } else {
        let radius = (0.35 * half_width_px / FACTOR as f64)
            .round()
            .clamp(2.0, 30.0) as u8;
        open(&bone, Norm::L2, radius)
    };
    let bone = close(&open(&bone, Norm::LInf, 1), Norm::L2, 3);
    let min_area = (half_width_px / FACTOR as f64).powi(2) * 8.0;
    let mut fragments = components(&bone, min_area as usize);
    fragments.retain(|c| {
        let (major, minor) = c.spread();
        major > 4.0 * minor.max(1e-9)
    });
    // Skeleton points of each fragment alone: two components, or one merged component (the
    // fragments overlap in projection) split into its top and bottom thirds.
    let (mut top, mut bottom): (Vec<[f64; 2]>, Vec<[f64; 2]>) = match fragments.len() {
        0 => return Err(ImagingError::Fragments { found: 0 }),
        1 => {
            let mut points = skeleton_points(&att, &fragments[0]);
            points.sort_by(|a, b| a[1].total_cmp(&b[1]));
            let third = points.len() * 35 / 100;
            if third < 5 {
                return Err(ImagingError::Fragments { found: 1 });
            }
            (
                points[..third].to_vec(),
                points[points.len() - third..].to_vec(),
            )
        }
        _ => {
            let a = skeleton_points(&att, &fragments[0]);
            let b = skeleton_points(&att, &fragments[1]);
            let mean_row =
                |p: &[[f64; 2]]| p.iter().map(|q| q[1]).sum::<f64>() / p.len().max(1) as f64;
            if mean_row(&a) <= mean_row(&b) {
                (a, b)
            } else {
                (b, a)
            }
        }
    };
    // Drop the skeleton's end spurs: a fragment's points within a shaft width of its ends.
    for points in [&mut top, &mut bottom] {
        points.sort_by(|a, b| a[1].total_cmp(&b[1]));
        let (first, last) = (
            points.first().map_or(0.0, |p| p[1]),
            points.last().map_or(0.0, |p| p[1]),
        );
        points.retain(|p| p[1] > first + half_width_px && p[1] < last - half_width_px);
        if points.len() < 5 {
            return Err(ImagingError::Fragments { found: 1 });
        }
    }
    let (prox_points, dist_points) = match geometry.proximal_side {
        ProximalSide::Top => (top, bottom),
        ProximalSide::Bottom => (bottom, top),
    };
    let centroid = |p: &[[f64; 2]]| {
        let n = p.len() as f64;
        [
            p.iter().map(|q| q[0]).sum::<f64>() / n,
            p.iter().map(|q| q[1]).sum::<f64>() / n,
        ]
    };
    let reach = 2.0 * field.radius_px;
    let fit_px = options.axis_fit_length_mm / magnified_mm_per_px;
    // Two passes: the ends, then each local axis fitted clear of the other's end.
    let into = |c: &Centreline| {
        let v = [c.far_px[0] - c.end_px[0], c.far_px[1] - c.end_px[1]];
        let n = v[0].hypot(v[1]).max(1e-9);
        (c.end_px, [v[0] / n, v[1] / n])
    };
    let pass = |others: Option<(&Centreline, &Centreline)>| -> Result<(Centreline, Centreline), ImagingError> {
        let proximal = centreline(
            &att,
            &prox_points,
            half_width_px,
            centroid(&dist_points),
            reach,
            fit_px,
            others.map(|o| into(o.1)),
        )
        .ok_or(ImagingError::Fragments { found: 1 })?;
        let distal = centreline(
            &att,
            &dist_points,
            half_width_px,
            centroid(&prox_points),
            reach,
            fit_px,
            others.map(|o| into(o.0)),
        )
        .ok_or(ImagingError::Fragments { found: 1 })?;
        Ok((proximal, distal))
    };
    let (first_proximal, first_distal) = pass(None)?;
    let (proximal, distal) = pass(Some((&first_proximal, &first_distal)))?;
    let segments: Vec<([f64; 2], [f64; 2], f64)> = pin_parts
        .iter()
        .filter(|c| {
            let (major, minor) = c.spread();
            major > 0.0 && (minor / major).sqrt() < 0.6
        })
        .filter_map(|c| {
            let points: Vec<[f64; 2]> = c
                .pixels
                .iter()
                .map(|&(x, y)| to_full(x as f64, y as f64))
                .collect();
            let (centre, d) = fit_line(&points)?;
            let along = |p: &[f64; 2]| (p[0] - centre[0]) * d[0] + (p[1] - centre[1]) * d[1];
            let (lo, hi) = points.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
                (lo.min(along(p)), hi.max(along(p)))
            });
            let at = |s: f64| [centre[0] + s * d[0], centre[1] + s * d[1]];
            let (a, b) = (at(lo), at(hi));
            // A pin cut by the field's edge has no visible tip.
            let margin = 2.0 * FACTOR as f64;
            // A uniform bar of width w has a spread of w^2 / 12 across it.
            let (_, minor) = c.spread();
            let half_width = 0.5 * (12.0 * minor).sqrt() * FACTOR as f64;
            (field.contains(a[0], a[1], margin) && field.contains(b[0], b[1], margin))
                .then_some((a, b, half_width))
        })
        .collect();
    let pins = crate::pins::assign(&segments, &proximal, &distal, 1.5 * half_width_px);
    Ok(Detection {
        field,
        marker,
        proximal,
        distal,
        pins,
    })
}
