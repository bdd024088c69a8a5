//! The coin marker: find it, trace its outline to sub-pixel accuracy, fit the ellipse (the
//! paper's angle, acos(minor / major)), then fit the coin's pose by synthesis: the C-arm angle
//! and the coin's position that reproduce the measured outline through the exact projection of a
//! coin of the sidecar's diameter and thickness. That corrects the thickness bias (the paper's
//! 13 % at 30 degrees), the tilt of the coin against its own ray in perspective, and the offset
//! of the ellipse centre from the projected coin centre. The pose from the outline's crossings
//! is then refined on the edge profiles themselves ([`crate::detect::coin_profile`]), which also fit the
//! coin's primary contrast and the blur, so that a scatter background does not bias it.

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use crate::detect::coin_profile::MAX_VIEW_DEG;
use crate::detect::ellipse::{Ellipse, fit_ellipse};
use crate::error::ImagingError;
use crate::geometry::view::{Projection, ViewGeometry, ViewPose};
use crate::image::attenuation::Attenuation;
use crate::scene::bodies::Cylinder;

/// Number of outline rays.
const RAYS: usize = 180;
/// Gauss-Newton iterations of the crossings' fit: it only brings the pose within the edge
/// profiles' reach (a pixel), which the profile fit then refines.
const CROSSING_ITERATIONS: usize = 8;
/// The outline model's crossing is found to this, px (what twenty bisections of the 0.5 px
/// march step gave).
const CROSSING_TOLERANCE_PX: f64 = 5e-7;
/// Regula falsi steps at most (it converges in a handful; bisection needs 20 for the
/// tolerance).
const MAX_FALSI_STEPS: usize = 40;
/// The relative error of a view angle that the target allows (1 %).
pub const READING_TOLERANCE: f64 = 0.01;
/// Largest distance of an outline crossing from the fitted coin for its edge profile to be
/// used, px.
const OUTLIER_PX: f64 = 1.0;
/// Most edge profiles fitted (every second ray: neighbours 2 degrees apart overlap little).
const MAX_PROFILES: usize = 60;
/// The least share of the outline rays that must find the coin's edge (the arc coverage).
pub const MIN_ARC_COVERAGE: f64 = 0.5;

/// The thinnest the coin's silhouette gets within `MAX_VIEW_DEG` of face-on: minor over major
/// axis, `cos(theta) + (thickness / diameter) sin(theta)`.
pub fn thinnest_axis_ratio(marker: &crate::geometry::view::MarkerSize) -> f64 {
    let theta = MAX_VIEW_DEG.to_radians();
    theta.cos() + marker.thickness_mm / marker.diameter_mm * theta.sin()
}

/// Where the segmentation found the coin, px.
#[derive(Debug, Clone, Copy)]
pub struct CoinSeed {
    /// The blob's centre.
    pub centre_px: [f64; 2],
    /// The coin's radius face-on at the view's magnification.
    pub radius_px: f64,
    /// The blob's minor semi-axis (from its second moments).
    pub minor_radius_px: f64,
}

/// What the marker tells about a view.
#[derive(Debug, Clone, Serialize)]
pub struct MarkerDetection {
    /// The ellipse fitted to the outline (direct least squares).
    pub ellipse: Ellipse,
    /// The paper's angle, acos(minor / major), deg (unsigned).
    pub theta_paper_deg: f64,
    /// The C-arm angle from the coin's pose fit, with the sidecar's sign, deg; fused with the
    /// C-arm's reported angle where the view gives one (its sign then the fit's).
    pub theta_deg: f64,
    /// The paper's scale (eq. 1): coin diameter over the major axis, mm per pixel.
    pub scale_mm_per_px: f64,
    /// The coin centre in the view's camera coordinates (along u, v, w from the source; in
    /// parallel projection w is 0), m.
    pub coin_in_camera_m: [f64; 3],
    /// The view's pose in the marker frame from the fit.
    pub pose: ViewPose,
    /// Sub-pixel outline points `[u, v]`, px.
    pub outline_px: Vec<[f64; 2]>,
    /// RMS distance between measured and fitted outline, px.
    pub fit_rms_px: f64,
    /// Share of the outline rays that found the coin's edge within `OUTLIER_PX` of the fitted
    /// coin (0 to 1); their edge profiles are the ones fitted.
    pub arc_coverage: f64,
    /// Standard uncertainty of `theta_deg` from the edge-profile fit's residuals and the
    /// reported angle's uncertainty (the Gauss-Newton covariance), deg.
    pub theta_sigma_deg: f64,
    /// Covariance of the coin's pose parameters from the edge-profile fit: the angle times the
    /// sidecar's sign (rad), the coin centre along u and v (m) and its depth along w (m; in
    /// parallel projection a scale of the coin instead).
    pub pose_covariance: [[f64; 4]; 4],
    /// The coin's contrast read from its plateau and the background, `ln(outside / plateau)`
    /// (a scatter background lowers it).
    pub contrast_read: f64,
    /// The coin's contrast in the primary beam at the outline's centre, `mu * chord`, fitted
    /// to the edge profiles. Over `contrast_read` it tells how much scatter lies under the
    /// coin: `contrast_read` is `-ln((t + s) / (1 + s))` for primary transmission `t =
    /// exp(-contrast_primary)` and scatter `s` (a share of the primary outside the coin).
    pub contrast_primary: f64,
    /// The blur of the edge profiles (detector and sampling together), Gaussian sigma, px.
    pub blur_px: f64,
    /// The beam's hardening in the coin from the edge-profile fit: `b` in `a / (1 + b a)`, the
    /// coin's attenuation against the single-energy one `a = mu c` (0 for a single energy; 0.1
    /// to 0.5 at 80 kVp).
    pub beam_hardening: f64,
    /// RMS residual of the edge-profile fit, in transmission (0 to 1).
    pub profile_rms: f64,
}

impl MarkerDetection {
    /// The same coin read at another angle `theta_deg` (the sidecar's sign) with the angle's
    /// standard uncertainty `sigma_deg` and no correlation with the rest: what the views look
    /// like to registration when the angle is known only that well (a C-arm's own readout, a
    /// coin seen face-on). The coin's place is kept.
    pub fn with_angle(&self, geometry: &ViewGeometry, theta_deg: f64, sigma_deg: f64) -> Self {
        let mut out = self.clone();
        out.theta_deg = theta_deg;
        out.theta_sigma_deg = sigma_deg;
        for k in 0..4 {
            out.pose_covariance[0][k] = 0.0;
            out.pose_covariance[k][0] = 0.0;
        }
        out.pose_covariance[0][0] = sigma_deg.to_radians().powi(2);
        out.pose = pose_from(
            theta_deg.to_radians(),
            &Vector3::from(self.coin_in_camera_m),
            geometry.projection,
        );
        out
    }
}

/// The view pose of a coin at camera coordinates `c` (m) seen at C-arm angle `theta`.
pub(crate) fn pose_from(theta: f64, c: &Vector3<f64>, projection: Projection) -> ViewPose {
    let (s, co) = theta.sin_cos();
    let u = Vector3::new(co, 0.0, -s);
    let v = -Vector3::y();
    let w = Vector3::new(s, 0.0, co);
    let origin = match projection {
        Projection::Perspective => -(u * c.x + v * c.y + w * c.z),
        Projection::Parallel => -(u * c.x + v * c.y),
    };
    ViewPose {
        origin_in_marker: Point3::from(origin),
        u,
        v,
        w,
    }
}

/// Where, along the image ray from `centre` at angle `phi`, the transmission through the coin
/// rises half-way from its value at `centre` to the background's: the model's outline radius,
/// px (`None` if the centre misses). `contrast` is the coin's attenuation at the centre,
/// `mu * chord(centre)`, as measured, so that the half-transmission chord is
/// `chord(centre) * -ln((exp(-contrast) + 1) / 2) / contrast`. `guess` (px), the measured
/// radius, only says where to start marching: 4 px inside it, on the same 0.5 px grid as from
/// the centre, when that point is inside (the chord falls once along the ray, so the crossing
/// found is the same).
#[allow(clippy::too_many_arguments)]
fn model_radius(
    coin: &Cylinder,
    geometry: &ViewGeometry,
    pose: &ViewPose,
    centre: [f64; 2],
    phi: f64,
    max_r: f64,
    contrast: f64,
    guess: f64,
) -> Option<f64> {
    let chord_at = |r: f64| {
        let (o, d) = pose.ray(
            geometry,
            centre[0] + r * phi.cos(),
            centre[1] + r * phi.sin(),
        );
        coin.chord_outer(&o, &d)
    };
    let fraction = -(0.5 * ((-contrast).exp() + 1.0)).ln() / contrast;
    let half = fraction * chord_at(0.0);
    if half <= 0.0 {
        return None;
    }
    // March out, then close on the crossing by regula falsi (Illinois: the end kept twice has
    // its value halved, so both ends close in): a handful of chords where bisection took
    // twenty, to the same tolerance.
    let step = 0.5;
    let start = ((guess - 4.0) / step).floor().max(0.0) * step;
    let mut inside = if start > 0.0 && chord_at(start) >= half {
        start
    } else {
        0.0
    };
    let mut r = inside + step;
    while r <= max_r {
        let f_out = chord_at(r) - half;
        if f_out < 0.0 {
            let (mut a, mut fa) = (inside, chord_at(inside) - half);
            let (mut b, mut fb) = (r, f_out);
            let mut kept = 0i8;
            let mut estimate = 0.5 * (a + b);
            for _ in 0..MAX_FALSI_STEPS {
                let next = if fa > fb {
                    (a * fb - b * fa) / (fb - fa)
                } else {
                    0.5 * (a + b)
                };
                let f = chord_at(next) - half;
                let moved = (next - estimate).abs();
                estimate = next;
                if f >= 0.0 {
                    (a, fa) = (next, f);
                    if kept == 1 {
                        fb *= 0.5;
                    }
                    kept = 1;
                } else {
                    (b, fb) = (next, f);
                    if kept == -1 {
                        fa *= 0.5;
                    }
                    kept = -1;
                }
                if moved < CROSSING_TOLERANCE_PX || b - a < CROSSING_TOLERANCE_PX {
                    break;
                }
            }
            return Some(estimate);
        }
        inside = r;
        r += step;
    }
    None
}

/// Measured outline: along each ray from `centre`, where the transmission rises half-way from
/// the coin's plateau to the background just outside the edge, by linear interpolation (px);
/// with each ray's contrast (the coin's attenuation over the background).
fn measure_outline(
    att: &Attenuation,
    centre: [f64; 2],
    radius_guess: f64,
    plateau_radius: f64,
) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::with_capacity(RAYS);
    let step = 0.25;
    for k in 0..RAYS {
        let phi = std::f64::consts::TAU * k as f64 / RAYS as f64;
        let (c, s) = (phi.cos(), phi.sin());
        let samples: Vec<f64> = (0..((2.0 * radius_guess / step) as usize))
            .map(|n| {
                att.sample_transmission(
                    centre[0] + n as f64 * step * c,
                    centre[1] + n as f64 * step * s,
                )
            })
            .collect();
        if samples.len() < 8 {
            continue;
        }
        // The plateau: inside the coin along every ray, whichever way it is tilted.
        let plateau_end = ((plateau_radius / step) as usize).max(2);
        let mut inner: Vec<f64> = samples[..plateau_end.max(1)].to_vec();
        inner.sort_by(f64::total_cmp);
        let plateau = inner[inner.len() / 2];
        // The background just beyond the largest possible edge (the major semi-axis), not the
        // end of the ray, which may reach the thigh's silhouette and the air beyond.
        let major = radius_guess / 1.4;
        let (from, to) = (
            (1.1 * major / step) as usize,
            ((1.3 * major / step) as usize).min(samples.len()),
        );
        if to <= from {
            continue;
        }
        let mut ring: Vec<f64> = samples[from..to].to_vec();
        ring.sort_by(f64::total_cmp);
        let far = ring[ring.len() / 2];
        if plateau <= 0.0 || far < 1.3 * plateau {
            continue;
        }
        // First pass with the far background; then the level between the plateau and the
        // background just outside the edge (the coin may sit on a sloping shadow).
        let crossing = |level: f64| {
            (plateau_end..to.min(samples.len() - 1))
                .find(|&n| samples[n] <= level && samples[n + 1] > level)
                .map(|n| n as f64 + (level - samples[n]) / (samples[n + 1] - samples[n]))
        };
        let Some(first) = crossing(0.5 * (plateau + far)) else {
            continue;
        };
        let gap = (3.0 / step) as usize;
        let width = (4.0 / step) as usize;
        let from = first as usize + gap;
        if from + width >= samples.len() {
            continue;
        }
        let outside = samples[from..from + width].iter().sum::<f64>() / width as f64;
        if let Some(n) = crossing(0.5 * (plateau + outside)) {
            out.push((phi, n * step, (outside / plateau).ln()));
        }
    }
    out
}

/// Detect and fit the marker in one view. `seed_px` is the coin's approximate centre and
/// `radius_px` its approximate radius (from the segmentation).
pub fn fit_marker(
    att: &Attenuation,
    geometry: &ViewGeometry,
    seed: &CoinSeed,
) -> Result<MarkerDetection, ImagingError> {
    let radius_px = seed.radius_px;
    // Two passes of outline tracing: the second from the fitted ellipse's centre, with the
    // fitted minor semi-axis.
    let mut centre = seed.centre_px;
    let mut plateau = 0.5 * seed.minor_radius_px;
    let mut outline = Vec::new();
    let mut ellipse = None;
    for _ in 0..2 {
        outline = measure_outline(att, centre, radius_px * 1.4, plateau);
        let points: Vec<[f64; 2]> = outline
            .iter()
            .map(|(phi, r, _)| [centre[0] + r * phi.cos(), centre[1] + r * phi.sin()])
            .collect();
        ellipse = fit_ellipse(&points);
        match ellipse {
            Some(e) => {
                centre = e.centre_px;
                plateau = 0.25 * e.minor_px;
            }
            None => break,
        }
    }
    let Some(ellipse) = ellipse else {
        return Err(ImagingError::NoMarker {
            reason: format!(
                "could not fit an ellipse to {} outline points",
                outline.len()
            ),
        });
    };
    let arc_coverage = outline.len() as f64 / RAYS as f64;
    if arc_coverage < MIN_ARC_COVERAGE {
        return Err(ImagingError::Refused {
            item: "coin".into(),
            figure: format!(
                "arc coverage {arc_coverage:.2} ({} of {RAYS} outline rays found its edge), \
                 below {MIN_ARC_COVERAGE}: the coin is occluded or not a clean ellipse",
                outline.len()
            ),
        });
    }
    let d_mm = geometry.marker.diameter_mm;
    let ratio = (ellipse.minor_px / ellipse.major_px).clamp(0.0, 1.0);
    let theta_paper = ratio.acos();
    let scale_mm_per_px = d_mm / ellipse.major_px;
    let sign = f64::from(geometry.angle_sign);
    // The C-arm's reported angle, as the fit's first parameter (the angle times the sidecar's
    // sign) sees it, with its standard uncertainty (rad). The coin's outline fixes only the
    // angle's magnitude, and near face-on barely that: the report fixes its sign and holds it
    // where the outline cannot.
    let angle_prior = geometry
        .reported_angle_rad()
        .map(|(reported, sigma)| (sign * reported, sigma));
    // The fit starts on the report's side of face-on.
    let start_side = match angle_prior {
        Some((reported, _)) if reported < 0.0 => -1.0,
        _ => 1.0,
    };
    let coin = Cylinder::coin(&geometry.marker);
    // A tilted coin is seen at `acos(cos(tilt) cos(theta))`: the outline's ratio over cos(tilt)
    // starts the angle. Its outline's orientation turns with the angle's sign, so the fit's own
    // sign stands, as it does with a reported angle.
    let tilt = geometry.marker.tilt_deg.to_radians();
    let start_angle = (ratio / tilt.cos()).min(1.0).acos().max(0.05);
    let signed = angle_prior.is_some() || tilt != 0.0;
    // Initial pose: the paper's angle and the centre back-projected at the magnification the
    // major axis implies.
    let pitch = geometry.pitch_m();
    let a = (centre[0] - geometry.principal_point_px[0]) * pitch;
    let b = (centre[1] - geometry.principal_point_px[1]) * pitch;
    let params: Vec<f64> = match geometry.projection {
        Projection::Perspective => {
            let z = geometry.sid_m() * d_mm * 1e-3 / (ellipse.major_px * pitch);
            let s = z / geometry.sid_m();
            vec![start_side * start_angle, a * s, b * s, z]
        }
        // In parallel projection a fourth parameter scales the coin: the edge spread shifts
        // every outline point alike, and a free scale takes that up as a free depth does in
        // perspective, instead of leaving it to the angle.
        Projection::Parallel => vec![start_side * start_angle, a, b, 1.0],
    };
    let mut contrasts: Vec<f64> = outline.iter().map(|o| o.2).collect();
    contrasts.sort_by(f64::total_cmp);
    let measured_contrast = contrasts[contrasts.len() / 2];
    let depth_of = |p: &[f64]| match geometry.projection {
        Projection::Perspective => p[3],
        Projection::Parallel => 0.0,
    };
    // The coin the parameters describe: in parallel projection scaled by the fourth.
    let coin_of = |p: &[f64]| match geometry.projection {
        Projection::Perspective => coin.clone(),
        Projection::Parallel => Cylinder {
            base: coin.base * p[3],
            length: coin.length * p[3],
            radius: coin.radius * p[3],
            ..coin.clone()
        },
    };
    let pose_of = |p: &[f64]| {
        let c = Vector3::new(p[1], p[2], depth_of(p));
        pose_from(sign * p[0], &c, geometry.projection)
    };
    // The outline's crossings against the model's, for one contrast.
    let residuals = |p: &[f64], contrast: f64| -> Option<Vec<f64>> {
        let pose = pose_of(p);
        let coin = coin_of(p);
        outline
            .iter()
            .map(|(phi, r, _)| {
                model_radius(
                    &coin,
                    geometry,
                    &pose,
                    centre,
                    *phi,
                    3.0 * radius_px,
                    contrast,
                    *r,
                )
                .map(|m| r - m)
            })
            .collect()
    };
    // Forward differences: the angle (rad) and the parallel scale by 1e-5, positions (m) by 1e-7.
    let steps = match geometry.projection {
        Projection::Perspective => [1e-5, 1e-7, 1e-7, 1e-7],
        Projection::Parallel => [1e-5, 1e-7, 1e-7, 1e-5],
    };
    // First the outline's crossings with the contrast read from the plateau and the
    // background; then the edge profiles themselves, which also fit the coin's primary contrast
    // and the blur, from that pose (see `coin_profile`).
    let crossings = |p: &[f64]| residuals(p, measured_contrast);
    let (params, current) =
        crate::detect::gauss_newton::minimise(params, CROSSING_ITERATIONS, &steps, &crossings)
            .ok_or_else(|| ImagingError::NoMarker {
                reason: "the initial coin pose does not cover the outline's centre".into(),
            })?;
    let fit_rms_px = (crate::detect::gauss_newton::cost(&current) / current.len() as f64).sqrt();
    if params[0].abs() >= std::f64::consts::FRAC_PI_2 {
        return Err(ImagingError::Refused {
            item: "coin".into(),
            figure: format!(
                "the outline fits no coin pose (fit RMS {fit_rms_px:.2} px at an angle of \
                 {:.0} deg): it is not the coin's alone",
                params[0].to_degrees()
            ),
        });
    }
    // The edge profiles are taken where the crossings fit the coin (within a pixel: beyond it
    // a crossing is on something else, a pin or the bone across the coin), at most
    // `MAX_PROFILES` of them spread evenly along the outline.
    let fitting: Vec<[f64; 2]> = outline
        .iter()
        .zip(&current)
        .filter(|(_, residual)| residual.abs() <= OUTLIER_PX)
        .map(|((phi, r, _), _)| [centre[0] + r * phi.cos(), centre[1] + r * phi.sin()])
        .collect();
    let fitting_share = fitting.len() as f64 / RAYS as f64;
    if fitting_share < MIN_ARC_COVERAGE {
        return Err(ImagingError::Refused {
            item: "coin".into(),
            figure: format!(
                "only {} of {RAYS} outline rays found an edge within {OUTLIER_PX} px of the \
                 fitted coin (arc coverage {fitting_share:.2}, below {MIN_ARC_COVERAGE}; fit \
                 RMS {fit_rms_px:.2} px): the coin is occluded or not a clean ellipse",
                fitting.len()
            ),
        });
    }
    let stride = fitting.len().div_ceil(MAX_PROFILES);
    let points: Vec<[f64; 2]> = fitting.iter().step_by(stride).copied().collect();
    let profile_model = crate::detect::coin_profile::PoseModel {
        geometry,
        pose_of: &pose_of,
        coin_of: &coin_of,
        fourth_is_scale: geometry.projection == Projection::Parallel,
        angle_prior,
    };
    let profiles = crate::detect::coin_profile::fit_profiles(
        att,
        &profile_model,
        &ellipse,
        &points,
        &params,
        measured_contrast,
    )
    .ok_or_else(|| ImagingError::Refused {
        item: "coin".into(),
        figure: "its edge profiles fit no coin pose (the coin is cut by the field's edge, or \
                 the fit left the range of angles or blurs)"
            .into(),
    })?;
    let theta_sigma = profiles.theta_sigma;
    let params = profiles.params.clone();
    // The sidecar says which way the C-arm turned and the magnitude is the marker's; with a
    // reported angle or a tilted coin the fit's own sign stands. The reading limit is on how
    // obliquely the coin is seen.
    let theta = if signed {
        sign * params[0]
    } else {
        sign * params[0].abs()
    };
    let magnitude_deg = geometry.marker.obliquity_rad(theta).to_degrees();
    // A view at the limit may read a little beyond it: within the 1 % target it is answered.
    if magnitude_deg > MAX_VIEW_DEG * (1.0 + READING_TOLERANCE) {
        return Err(ImagingError::Refused {
            item: "coin".into(),
            figure: format!(
                "seen at {magnitude_deg:.1} deg from face-on, beyond the {MAX_VIEW_DEG} deg the \
                 marker is read at"
            ),
        });
    }
    // The angle is answered with its standard uncertainty, however close to face-on: what it
    // costs the alignment is judged once both views are located (refusal by consequence,
    // `src/pipeline/consequence.rs`), not by a share of the angle. Only a fit that does not fix
    // the angle at all is refused here.
    if !theta_sigma.is_finite() {
        return Err(ImagingError::Refused {
            item: "coin".into(),
            figure: format!(
                "the outline does not fix the view angle at all (its standard uncertainty is not \
                 finite; fit RMS {fit_rms_px:.3} px): {}",
                if magnitude_deg < 20.0 {
                    "a view this close to face-on: turn the C-arm further"
                } else {
                    "the coin is occluded, nearly edge-on, or not a clean ellipse"
                }
            ),
        });
    }
    let c = Vector3::new(params[1], params[2], depth_of(&params));
    let pose = pose_from(theta, &c, geometry.projection);
    Ok(MarkerDetection {
        outline_px: outline
            .iter()
            .map(|(phi, r, _)| [centre[0] + r * phi.cos(), centre[1] + r * phi.sin()])
            .collect(),
        ellipse,
        theta_paper_deg: theta_paper.to_degrees(),
        theta_deg: theta.to_degrees(),
        scale_mm_per_px,
        coin_in_camera_m: [c.x, c.y, c.z],
        pose,
        fit_rms_px,
        arc_coverage: fitting_share,
        theta_sigma_deg: theta_sigma.to_degrees(),
        pose_covariance: profiles.pose_covariance,
        contrast_read: measured_contrast,
        contrast_primary: profiles.contrast,
        blur_px: profiles.blur_px,
        beam_hardening: profiles.hardening,
        profile_rms: profiles.rms,
    })
}
