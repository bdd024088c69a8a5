//! Detection in one radiograph (the paper's chain): circular mask, background removal,
//! segmentation of metal and bone, connected components, morphological clean-up, skeletons,
//! centreline fits refined on sub-pixel bone edges, and the fragments' fracture ends.

use image::{GrayImage, Luma};
use imageproc::distance_transform::Norm;
use imageproc::morphology::{Mask, close, grayscale_open, open};
use serde::Serialize;

use crate::detect::centreline::check_width;
use crate::detect::centreline::{Centreline, centreline, fit_line};
use crate::detect::lone_fragment::LoneFragment;
use crate::detect::marker::{CoinSeed, MarkerDetection, fit_marker};
use crate::detect::segmentation::{PIN_RESIDUAL, PinSegment};
use crate::error::ImagingError;
use crate::geometry::view::{ProximalSide, ViewGeometry};
use crate::image::attenuation::{Attenuation, Circle};
use crate::image::components::{Component, components};
use crate::image::thinning::{Binary, thin};
use crate::image::transmission::Image16;

/// Downsampling of the segmentation stage.
const FACTOR: usize = 4;
/// Quantisation of attenuation for the grayscale opening (u8 levels per unit).
const LEVELS_PER_UNIT: f32 = 40.0;
/// Residual attenuation above the background that counts as metal.
const METAL_RESIDUAL: f32 = 1.5;
/// Residual attenuation above the background that counts as bone.
const BONE_RESIDUAL: f32 = 0.15;
/// How far inside the field's edge the segmentation looks, low-resolution pixels.
const FIELD_MARGIN_LOW: f64 = 3.0;
/// Radius of the closing that cleans the bone mask, low-resolution pixels.
const BONE_CLOSING_LOW: u8 = 3;
/// Most scatter estimates subtracted in turn, each adding the scatter still measured under the
/// coin of the view corrected by the last (under a single energy the second pass measures
/// almost none).
const SCATTER_PASSES: usize = 3;

/// Settings of the detection that are not in the view's sidecar.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DetectOptions {
    /// Length of diaphysis from each fracture end over which the shaft axis is fitted, mm at
    /// the isocentre (default 60, as the twin's anatomical frames).
    pub axis_fit_length_mm: f64,
    /// Width of the scatter kernel assumed when a scatter estimate is subtracted before the
    /// fragments are segmented, Gaussian sigma at the detector, mm (default 40, the renderer's
    /// default; 0: never subtracted). See [`crate::detect::scatter`].
    pub scatter_kernel_sigma_mm: f64,
    /// The rows where the other view puts the fracture ends, proximal then distal, px in this
    /// view (see [`crate::detect::both_views`]): where no fall of the attenuation shows a
    /// fragment's end here, its centreline ends at that row. `None` (default): every end is read
    /// in this view.
    pub end_rows_px: Option<[f64; 2]>,
}

impl Default for DetectOptions {
    fn default() -> Self {
        Self {
            axis_fit_length_mm: 60.0,
            scatter_kernel_sigma_mm: 40.0,
            end_rows_px: None,
        }
    }
}

/// The fragments found in one view: both centrelines and the pins.
#[derive(Debug, Clone, Serialize)]
pub struct Fragments {
    /// The hip-side fragment.
    pub proximal: Centreline,
    /// The knee-side fragment.
    pub distal: Centreline,
    /// The half-pins seen, each with the fragment that holds it.
    pub pins: Vec<crate::detect::pins::PinImage>,
}

/// What one view shows, item by item: the coin and the fragments, each found or refused with
/// its reason, so that a calibration shot of the coin alone still gives its angle and scale.
#[derive(Debug)]
pub struct Survey {
    /// The circular field used.
    pub field: Circle,
    /// The marker, or why it was not found or was refused.
    pub marker: Result<MarkerDetection, ImagingError>,
    /// The two fragments, or why they were not.
    pub fragments: Result<Fragments, ImagingError>,
    /// When the two were not found: the one fragment that was, alone in the field (the other
    /// out of it). `None` whenever `fragments` is `Ok`.
    pub lone_fragment: Option<LoneFragment>,
}

/// The shafts' segmentation in one view, with one candidate taken for the coin.
struct Segmented {
    /// The dense parts that are pins (not the coin).
    pin_parts: Vec<Component>,
    /// Half the shafts' width in this image, px.
    half_width_px: f64,
    /// The bone's shaft-shaped components, largest first.
    shafts: Vec<Component>,
}

/// The fragments found with one candidate taken for the coin.
struct Findings {
    pair: Result<Fragments, ImagingError>,
    lone: Option<LoneFragment>,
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
    pub pins: Vec<crate::detect::pins::PinImage>,
}

/// The extremes of a component's pixels along their principal axis, full-resolution px.
fn axis_extremes(component: &Component) -> Option<([f64; 2], [f64; 2])> {
    let points: Vec<[f64; 2]> = component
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
    Some((at(lo), at(hi)))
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

/// Run the whole chain on one image with its geometry, with the default options.
pub fn detect(image: &Image16, geometry: &ViewGeometry) -> Result<Detection, ImagingError> {
    detect_with(image, geometry, &DetectOptions::default())
}

/// Run the whole chain on one image with its geometry: the coin and both fragments, or the
/// first reason one of them is missing.
pub fn detect_with(
    image: &Image16,
    geometry: &ViewGeometry,
    options: &DetectOptions,
) -> Result<Detection, ImagingError> {
    survey(image, geometry, options)?.into_detection()
}

impl Survey {
    /// The coin and both fragments, or the first reason one of them is missing.
    pub fn into_detection(self) -> Result<Detection, ImagingError> {
        let marker = self.marker?;
        let fragments = self.fragments?;
        Ok(Detection {
            field: self.field,
            marker,
            proximal: fragments.proximal,
            distal: fragments.distal,
            pins: fragments.pins,
        })
    }
}

/// Look for the coin and for the fragments in one image, each on its own. `Err` only when the
/// image itself cannot be used (its size differs from the sidecar's, no field).
pub fn survey(
    image: &Image16,
    geometry: &ViewGeometry,
    options: &DetectOptions,
) -> Result<Survey, ImagingError> {
    if image.width() != geometry.width_px || image.height() != geometry.height_px {
        return Err(ImagingError::SizeMismatch {
            image: [image.width(), image.height()],
            sidecar: [geometry.width_px, geometry.height_px],
        });
    }
    let field = crate::image::attenuation::field_of(image, geometry)?;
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
            FIELD_MARGIN_LOW * FACTOR as f64,
        )
    };
    // Metal: the coin is the compact one among the dense blobs.
    let metal_at = |threshold: f32| {
        GrayImage::from_fn(w as u32, h as u32, |x, y| {
            let k = y as usize * w + x as usize;
            Luma([
                if in_field_low(x as usize, y as usize) && residual[k] > threshold {
                    255
                } else {
                    0
                },
            ])
        })
    };
    let metal = metal_at(METAL_RESIDUAL);
    let expected_area = std::f64::consts::PI * coin_radius_low * coin_radius_low;
    let metal_parts = components(&metal, 6);
    // The coin's candidates: the dense blobs shaped like it, the ones holding the most
    // attenuating material first. Its major semi-axis is its radius at every angle (within the
    // magnification of a coin off the isocentre), it is no thinner than at MAX_VIEW_DEG (a
    // margin for the threshold and the 4x downsampling), and the sum of its residual is its
    // volume times its attenuation, whatever the angle: far more than where cortices overlap in
    // projection. A pin's stub can pass all of this (under a hard beam its steel outweighs the
    // coin), so each candidate is fitted in turn and the first that fits as a coin is the coin.
    let thinnest = crate::detect::marker::thinnest_axis_ratio(&geometry.marker);
    let coin_candidates = |parts: Vec<Component>| -> Vec<Component> {
        let material = |c: &Component| {
            c.pixels
                .iter()
                .map(|&(x, y)| residual[y * w + x])
                .sum::<f32>()
        };
        let mut shaped: Vec<(f32, Component)> = parts
            .into_iter()
            .filter(|c| {
                let (major, minor) = c.spread();
                // A uniform ellipse of semi-axis s has a second moment of s^2 / 4 along it.
                let semi_major = 2.0 * major.sqrt();
                let area = c.pixels.len() as f64;
                minor > 0.0
                    && (minor / major).sqrt() > 0.6 * thinnest
                    && (0.7..=1.4).contains(&(semi_major / coin_radius_low))
                    && area > 0.1 * expected_area
                    && area < 2.0 * expected_area
            })
            .map(|c| (material(&c), c))
            .collect();
        shaped.sort_by(|a, b| b.0.total_cmp(&a.0));
        shaped.into_iter().map(|(_, c)| c).collect()
    };
    let fit_candidate = |coin: &Component| {
        let c = coin.centroid();
        // A uniform ellipse of semi-axis s has a second moment of s^2 / 4 along it.
        let (_, minor) = coin.spread();
        let seed = CoinSeed {
            centre_px: to_full(c[0], c[1]),
            radius_px: coin_radius_low * FACTOR as f64,
            minor_radius_px: 2.0 * minor.sqrt() * FACTOR as f64,
        };
        fit_marker(&att, geometry, &seed)
    };
    let first_guess = coin_candidates(metal_parts.clone()).into_iter().next();
    // The candidates in the order they are tried: at the metal threshold; then, should none
    // fit, opened by disks up to the coin's thinnest half-width (a pin across the coin joins
    // them into one blob that is not coin-shaped; at MAX_VIEW_DEG the coin keeps that width at
    // every angle, the thinner pin falls away); then at lower thresholds, halving in two steps
    // down to the bone's, as a scatter background lowers every residual attenuation (the
    // coin's by 40 % at a scatter-to-primary ratio of 0.2). A blob already tried (the same
    // centre within a low-resolution pixel) is not fitted again.
    let marker = || -> (Result<MarkerDetection, ImagingError>, Option<Component>) {
        let thinnest_half_width = coin_radius_low * thinnest;
        let stages = std::iter::once(metal_parts.clone())
            .chain(
                (1..)
                    .map(|r| r as f64)
                    .take_while(move |r| *r < thinnest_half_width)
                    .map(|r| components(&open(&metal, Norm::L2, r as u8), 6)),
            )
            .chain(
                (1..)
                    .map(|k| METAL_RESIDUAL * 0.5f32.powf(0.5 * k as f32))
                    .take_while(|t| *t > BONE_RESIDUAL)
                    .map(|t| components(&metal_at(t), 6)),
            );
        let mut tried: Vec<[f64; 2]> = Vec::new();
        let mut first_error = None;
        for parts in stages {
            for candidate in coin_candidates(parts) {
                let c = candidate.centroid();
                if tried.iter().any(|t| (t[0] - c[0]).hypot(t[1] - c[1]) < 1.0) {
                    continue;
                }
                tried.push(c);
                match fit_candidate(&candidate) {
                    Ok(m) => return (Ok(m), Some(candidate)),
                    Err(e) => {
                        first_error.get_or_insert(e);
                    }
                }
            }
        }
        let error = first_error.unwrap_or_else(|| ImagingError::NoMarker {
            reason: "no compact dense blob of the coin's size in the field".into(),
        });
        (Err(error), None)
    };
    // The fragments' segmentation, with `coin` taken for the coin.
    let segment = |coin: Option<&Component>| -> Result<Segmented, ImagingError> {
        // Every other dense part is a pin (seen end-on, a short blob); the elongated ones give
        // segments between the extremes of their pixels along their principal axis.
        // (Overlapping cortices seen edge-on can pass the metal threshold; steel across a pin
        // adds several times more.)
        let pin_parts: Vec<Component> = metal_parts
            .iter()
            .filter(|c| {
                // Not the coin, nor a denser core of a coin found at a lower threshold.
                coin.is_none_or(|coin| c.pixels.first().is_none_or(|p| !coin.pixels.contains(p)))
            })
            .filter(|c| {
                c.pixels
                    .iter()
                    .any(|&(x, y)| residual[y * w + x] > PIN_RESIDUAL)
            })
            .cloned()
            .collect();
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
                && residual[k] > BONE_RESIDUAL
                && metal_margin.as_raw()[k] == 0;
            Luma([if keep { 255 } else { 0 }])
        });
        // The shafts' half-width, from the image itself: inside a ribbon of half-width w the
        // distance to the background is spread evenly over [0, w], so w is twice its median. The
        // candidates are the parts larger than the coin (whose size the sidecar states) and longer
        // than wide; the shafts are the thickest of them (the soft tissue's edges leave thin
        // ribbons; an overlap in projection or a pin moves a shaft's median little).
        let half_width_px = {
            let cleaned = close(&open(&bone, Norm::LInf, 1), Norm::L2, BONE_CLOSING_LOW);
            let outside = GrayImage::from_fn(w as u32, h as u32, |x, y| {
                Luma([255 - cleaned.get_pixel(x, y)[0]])
            });
            let depth =
                imageproc::distance_transform::euclidean_squared_distance_transform(&outside);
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
        let bone = close(&open(&bone, Norm::LInf, 1), Norm::L2, BONE_CLOSING_LOW);
        let min_area = (half_width_px / FACTOR as f64).powi(2) * 8.0;
        let mut shafts = components(&bone, min_area as usize);
        shafts.retain(|c| {
            let (major, minor) = c.spread();
            major > 4.0 * minor.max(1e-9)
        });
        Ok(Segmented {
            pin_parts,
            half_width_px,
            shafts,
        })
    };
    // The pins' image segments: every elongated pin part, between the extremes of its pixels
    // along its principal axis, with its half-width.
    let pin_segments = |seg: &Segmented| -> Vec<PinSegment> {
        seg.pin_parts
            .iter()
            .filter(|c| {
                let (major, minor) = c.spread();
                major > 0.0 && (minor / major).sqrt() < 0.6
            })
            .filter_map(|c| {
                let (a, b) = axis_extremes(c)?;
                // A pin cut by the field's edge has no visible tip.
                let margin = 2.0 * FACTOR as f64;
                // A uniform bar of width w has a spread of w^2 / 12 across it.
                let (_, minor) = c.spread();
                let half_width = 0.5 * (12.0 * minor).sqrt() * FACTOR as f64;
                (field.contains(a[0], a[1], margin) && field.contains(b[0], b[1], margin))
                    .then_some((a, b, half_width))
            })
            .collect()
    };
    // Both fragments from the shaft-shaped components: two of them, or one merged component
    // (the fragments overlap in projection).
    let pair = |seg: &Segmented, segments: &[PinSegment]| -> Result<Fragments, ImagingError> {
        let half_width_px = seg.half_width_px;
        let merged = seg.shafts.len() == 1;
        let no_end = |fragment: &str, why: &str| ImagingError::NoFractureEnd {
            fragment: fragment.into(),
            reason: if merged {
                format!(
                    "the bone is one shape across the field (the fragments overlap in \
                     projection, or the femur is intact) and {why} along this fragment's part \
                     of it: the fragments cannot be separated in this view"
                )
            } else {
                format!("{why} along its shaft towards the other fragment")
            },
        };
        let too_short = "its skeleton has fewer than 5 points clear of its ends (too short)";
        let no_fall = format!(
            "no fall of a bone's attenuation (at least {}) was found",
            crate::detect::centreline::MIN_END_FALL
        );
        // Skeleton points of each fragment alone: two components, or one merged component (the
        // fragments overlap in projection) split into its top and bottom thirds.
        let (mut top, mut bottom): (Vec<[f64; 2]>, Vec<[f64; 2]>) = match seg.shafts.len() {
            0 => return Err(ImagingError::Fragments { found: 0 }),
            1 => {
                let mut points = skeleton_points(&att, &seg.shafts[0]);
                points.sort_by(|a, b| a[1].total_cmp(&b[1]));
                let third = points.len() * 35 / 100;
                if third < 5 {
                    return Err(no_end("proximal", too_short));
                }
                (
                    points[..third].to_vec(),
                    points[points.len() - third..].to_vec(),
                )
            }
            _ => {
                let a = skeleton_points(&att, &seg.shafts[0]);
                let b = skeleton_points(&att, &seg.shafts[1]);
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
        let names = match geometry.proximal_side {
            ProximalSide::Top => ["proximal", "distal"],
            ProximalSide::Bottom => ["distal", "proximal"],
        };
        for (points, name) in [&mut top, &mut bottom].into_iter().zip(names) {
            points.sort_by(|a, b| a[1].total_cmp(&b[1]));
            let (first, last) = (
                points.first().map_or(0.0, |p| p[1]),
                points.last().map_or(0.0, |p| p[1]),
            );
            points.retain(|p| p[1] > first + half_width_px && p[1] < last - half_width_px);
            if points.len() < 5 {
                return Err(no_end(name, too_short));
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
            options.end_rows_px.map(|r| r[0]),
        )
        .ok_or_else(|| no_end("proximal", &no_fall))?;
        let distal = centreline(
            &att,
            &dist_points,
            half_width_px,
            centroid(&prox_points),
            reach,
            fit_px,
            others.map(|o| into(o.0)),
            options.end_rows_px.map(|r| r[1]),
        )
        .ok_or_else(|| no_end("distal", &no_fall))?;
        Ok((proximal, distal))
    };
        let (first_proximal, first_distal) = pass(None)?;
        let (proximal, distal) = pass(Some((&first_proximal, &first_distal)))?;
        check_width("proximal", &proximal, half_width_px)?;
        check_width("distal", &distal, half_width_px)?;
        let pins = crate::detect::pins::assign(
            segments,
            &[
                (&proximal, crate::detect::pins::Holder::Proximal),
                (&distal, crate::detect::pins::Holder::Distal),
            ],
            1.5 * half_width_px,
        );
        Ok(Fragments {
            proximal,
            distal,
            pins,
        })
    };
    // One fragment alone (the other out of the field): a single shaft with one end cut by the
    // field's edge; the other end is its fracture end.
    let lone = |seg: &Segmented, segments: &[PinSegment]| -> Option<LoneFragment> {
        let [shaft] = seg.shafts.as_slice() else {
            return None;
        };
        crate::detect::lone_fragment::find(&crate::detect::lone_fragment::Shaft {
            att: &att,
            extremes_px: axis_extremes(shaft)?,
            skeleton_px: skeleton_points(&att, shaft),
            half_width_px: seg.half_width_px,
            // A cut end reaches the bone mask's edge: the field less the segmentation's margin
            // and the closing's reach, within a low-resolution pixel.
            cut_margin_px: (FIELD_MARGIN_LOW + f64::from(BONE_CLOSING_LOW) + 1.0) * FACTOR as f64,
            fit_px: options.axis_fit_length_mm / magnified_mm_per_px,
            proximal_side: geometry.proximal_side,
            pin_segments: segments,
        })
    };
    let fragments = |coin: Option<&Component>| -> Findings {
        match segment(coin) {
            Err(e) => Findings {
                pair: Err(e),
                lone: None,
            },
            Ok(seg) => {
                let segments = pin_segments(&seg);
                let pair = pair(&seg, &segments);
                // With the other view's ends given, both fragments are in view (the other view
                // found them): a single shape is their overlap, not one alone.
                let lone = if pair.is_err() && options.end_rows_px.is_none() {
                    lone(&seg, &segments)
                } else {
                    None
                };
                // One fragment alone is one fragment found, not an overlap left unseparated.
                let pair = match (pair, &lone) {
                    (Err(_), Some(_)) => Err(ImagingError::Fragments { found: 1 }),
                    (pair, _) => pair,
                };
                Findings { pair, lone }
            }
        }
    };
    // The coin and the fragments are found on two threads, the fragments with the first
    // candidate taken for the coin; should another candidate be the coin, they are found again
    // with it (its pins would otherwise be lost to the wrong coin).
    let ((marker, coin), guessed) = rayon::join(marker, || fragments(first_guess.as_ref()));
    let same = match (&coin, &first_guess) {
        (Some(a), Some(b)) => a.pixels == b.pixels,
        (None, None) => true,
        _ => false,
    };
    // (Found again only when the uncorrected view's fragments are the answer: a view whose
    // scatter is subtracted below is segmented on the corrected image instead.)
    let uncorrected = || {
        if same {
            guessed
        } else {
            fragments(coin.as_ref())
        }
    };
    // Under scatter (measured under the coin) the fragments are found again on the view with
    // the scatter estimate subtracted. Where the beam also hardens, the coin's fit shares the
    // plateau's brightness between the hardening and the scatter and measures too little
    // scatter: the scatter left in the corrected view is measured again under its coin and
    // added, for at most `SCATTER_PASSES` passes.
    let fragments = match &marker {
        Ok(m) if options.scatter_kernel_sigma_mm > 0.0 => {
            let plain = DetectOptions {
                scatter_kernel_sigma_mm: 0.0,
                ..*options
            };
            let bone_threshold = f64::from(BONE_RESIDUAL);
            let mut share = crate::detect::scatter::share_under_coin(m);
            let mut residual = share;
            let mut best = None;
            for _ in 0..SCATTER_PASSES {
                if !crate::detect::scatter::worth_subtracting(residual, bone_threshold) {
                    break;
                }
                let Some(corrected) = crate::detect::scatter::subtract(
                    image,
                    &att,
                    geometry,
                    m,
                    share,
                    options.scatter_kernel_sigma_mm,
                ) else {
                    break;
                };
                let again = survey(&corrected, geometry, &plain)?;
                best = Some(Findings {
                    pair: again.fragments,
                    lone: again.lone_fragment,
                });
                residual = match &again.marker {
                    Ok(m) => crate::detect::scatter::share_under_coin(m),
                    Err(_) => break,
                };
                share += residual;
            }
            best.unwrap_or_else(uncorrected)
        }
        _ => uncorrected(),
    };
    Ok(Survey {
        field,
        marker,
        fragments: fragments.pair,
        lone_fragment: fragments.lone,
    })
}
