//! One fragment's centreline in a radiograph: sub-pixel edge midpoints across the shaft, the
//! trimmed total-least-squares axis, the fracture end where the attenuation falls along it, and
//! the local axis refitted over the stated length from that end.

use serde::Serialize;

use crate::detect::segmentation::PIN_RESIDUAL;
use crate::error::ImagingError;
use crate::image::attenuation::Attenuation;

/// The least share of the image's shaft width a fragment's centreline must show.
const MIN_WIDTH_SHARE: f64 = 0.5;

/// The least share of a centreline's direction along the image rows' normal (the cosine of its
/// tilt from upright, here 70 deg) at which another view's row places its end: a shallower line
/// meets a row where a fraction of a pixel in the row moves the end by pixels. The femur runs
/// along the C-arm's axis, the images' columns, so its shafts stand near upright.
const MIN_ROW_SLOPE: f64 = 0.35;

/// The least fall of the mean attenuation across the shaft that is taken for a fracture end.
pub(crate) const MIN_END_FALL: f64 = 0.05;
/// How far a sample across the shaft must rise above the profile's median to be metal (a pin):
/// steel across a 5 mm pin adds some 4.5, two cortices seen together well under 1.
pub(crate) const METAL_ABOVE_PROFILE: f64 = 1.5;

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
    /// Standard uncertainty of the fracture end along the centreline, px: the attenuation
    /// profile's noise propagated through the fall's centroid.
    pub end_sigma_px: f64,
    /// The edge midpoints' worth as independent samples: `samples (1 - r) / (1 + r)`, `r` the
    /// lag-one correlation of their residuals along the line (neighbours share blur and the
    /// bone's own waviness), between 2 and `samples`.
    pub effective_samples: f64,
    /// Where the fracture end was read.
    pub end_from: EndReading,
}

/// Where a centreline's fracture end was read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReading {
    /// The fall of the bone's attenuation along the line, in this view.
    Fall,
    /// The row the other view puts it at (no fall was found here: the fragments overlap in
    /// projection); its uncertainty along the line is then unknown (`end_sigma_px` NaN) and
    /// only registration, which reads the end from the bone, uses it.
    OtherView,
}

/// Total-least-squares line through points: centroid and unit direction.
pub(crate) fn fit_line(points: &[[f64; 2]]) -> Option<([f64; 2], [f64; 2])> {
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

/// A fragment's centreline from the skeleton points that belong to it alone (`own`), refined on
/// sub-pixel edge midpoints over that part; its fracture end is the sharpest fall of the mean
/// attenuation along the line, walking from its own part towards `towards` (where the bone ends,
/// the attenuation drops by the bone's share whether or not the other fragment continues
/// alongside in projection). Where no fall is found, `end_row_px` (the row the other view puts
/// the end at, px) places it on the line, if given.
#[allow(clippy::too_many_arguments)]
pub(crate) fn centreline(
    att: &Attenuation,
    own: &[[f64; 2]],
    half_width: f64,
    towards: [f64; 2],
    reach: f64,
    fit_px: f64,
    other: Option<([f64; 2], [f64; 2])>,
    end_row_px: Option<f64>,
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
        if *v > median + METAL_ABOVE_PROFILE {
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
    let fall = best.filter(|(_, drop)| *drop >= MIN_END_FALL);
    let (end, end_sigma_px, end_from) = match fall {
        Some((k, drop)) => {
            let (end, sigma) =
                end_at_fall(&profile, &near_metal, (k, drop), (lag, step, half_width));
            (start_s + facing * end, sigma, EndReading::Fall)
        }
        // The line meets the other view's row where it runs along the rows.
        None if d[1].abs() > MIN_ROW_SLOPE => {
            let row = end_row_px?;
            ((row - c[1]) / d[1], f64::NAN, EndReading::OtherView)
        }
        None => return None,
    };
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
    let effective_samples = {
        let mut ordered: Vec<(f64, f64)> = mids
            .iter()
            .map(|m| (along(*m), (m[0] - c[0]) * -d[1] + (m[1] - c[1]) * d[0]))
            .collect();
        ordered.sort_by(|a, b| a.0.total_cmp(&b.0));
        let power: f64 = ordered.iter().map(|(_, r)| r * r).sum();
        let lagged: f64 = ordered.windows(2).map(|w| w[0].1 * w[1].1).sum();
        let n = mids.len() as f64;
        let r = if power > 0.0 {
            (lagged / power).clamp(-0.9, 0.99)
        } else {
            0.0
        };
        (n * (1.0 - r) / (1.0 + r)).clamp(2.0_f64.min(n), n.max(2.0))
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
        end_sigma_px,
        effective_samples,
        end_from,
    })
}

/// Both fragments are the one femur's shaft: a centreline whose edges are less than half the
/// shaft's width apart (the width this image shows, `half_width_px`) was fitted to something
/// else.
pub(crate) fn check_width(
    name: &str,
    c: &Centreline,
    half_width_px: f64,
) -> Result<(), ImagingError> {
    if c.half_width_px < MIN_WIDTH_SHARE * half_width_px {
        return Err(ImagingError::Refused {
            item: format!("{name} fragment"),
            figure: format!(
                "its edges are {:.1} px apart, less than {MIN_WIDTH_SHARE} of the shaft's \
                 {:.1} px in this image: the fit is not on the shaft (low contrast, scatter or \
                 an overlap)",
                2.0 * c.half_width_px,
                2.0 * half_width_px
            ),
        });
    }
    Ok(())
}

/// Where the fall found at window `k` (falling by `drop` over `lag` samples) is centred, px
/// from the profile's start along it (its samples `step` px apart, across a shaft of
/// `half_width` px), and its standard uncertainty, px.
fn end_at_fall(
    profile: &[f64],
    near_metal: &[bool],
    (k, drop): (usize, f64),
    (lag, step, half_width): (usize, f64, f64),
) -> (f64, f64) {
    // The profile's noise: from its second differences on the shaft before the fall (a
    // straight or gently curved profile has none), sigma = rms / sqrt(6).
    let noise = {
        let from = k.saturating_sub(4 * lag);
        let second: Vec<f64> = (from + 1..k.max(from + 1))
            .filter(|&j| j + 1 < profile.len() && !near_metal[j - 1] && !near_metal[j + 1])
            .map(|j| profile[j + 1] - 2.0 * profile[j] + profile[j - 1])
            .collect();
        if second.is_empty() {
            f64::NAN
        } else {
            (second.iter().map(|v| v * v).sum::<f64>() / second.len() as f64 / 6.0).sqrt()
        }
    };
    // The fracture end: the centroid of the fall, `sum s_j (p_j - p_j+1) / (p_a - p_b)`, over
    // the whole fall. A blurred transverse end falls symmetrically about its place; an oblique
    // cut, or an end seen at a slant, falls over several windows, where the half-way level
    // between two single samples slides along the slow part of the fall as the window moves (on
    // the project's renders the end then scattered by 3 px between noise seeds); the centroid
    // takes the whole fall. The fall's extent: every window within reach of the steepest that falls by more than a
    // tenth as much, in runs joined across gaps narrower than a shaft half-width, then widened
    // by a window each side for the blur. A transverse end falls over its blur alone; an
    // oblique cut over its whole length along the axis (up to 3.5 half-widths at the anatomy's
    // 60 deg limit), in steps where the band crosses the marrow canal (whose shadow is under a
    // half-width wide), and the centroid of that whole fall is where the cut plane meets the
    // shaft's axis whatever the view (the band is symmetric about the axis, and so is the
    // bone). The soft tissue's slow trends fall by far less than a tenth of an end per window.
    let falls = |j: usize| {
        j + lag < profile.len()
            && !near_metal[j]
            && !near_metal[j + lag]
            && profile[j] - profile[j + lag] > 0.1 * drop
    };
    let within = (3.5 * half_width / step) as usize;
    let gap = (half_width / step) as usize;
    let mut first = k;
    for j in (k.saturating_sub(within)..k).rev() {
        if falls(j) {
            first = j;
        } else if first - j > gap {
            break;
        }
    }
    let mut last = k;
    for j in k + 1..(k + within).min(profile.len()) {
        if falls(j) {
            last = j;
        } else if j - last > gap {
            break;
        }
    }
    let (a, b) = (
        first.saturating_sub(lag),
        (last + 2 * lag).min(profile.len() - 1),
    );
    let total = profile[a] - profile[b];
    let (end_k, end_sigma_px) = if total > 0.5 * drop {
        let moment: f64 = (a..b)
            .map(|j| (j as f64 + 0.5) * (profile[j] - profile[j + 1]))
            .sum();
        let centre = moment / total;
        // First order in each sample's noise: interior samples weigh 1 / total, the two ends
        // their distance from the centroid over it.
        let weights = (b - a - 1) as f64
            + (a as f64 + 0.5 - centre).powi(2)
            + (b as f64 - 0.5 - centre).powi(2);
        (centre, noise * weights.sqrt() / total * step)
    } else {
        (k as f64 + 0.5 * lag as f64, f64::NAN)
    };
    (end_k * step, end_sigma_px)
}
