//! The coin marker: find it, trace its outline to sub-pixel accuracy, fit the ellipse (the
//! paper's angle, acos(minor / major)), then fit the coin's pose by synthesis: the C-arm angle
//! and the coin's position that reproduce the measured outline through the exact projection of a
//! coin of the sidecar's diameter and thickness. That corrects the thickness bias (the paper's
//! 13 % at 30 degrees), the tilt of the coin against its own ray in perspective, and the offset
//! of the ellipse centre from the projected coin centre.

use nalgebra::{DMatrix, DVector, Point3, Vector3};
use serde::Serialize;

use crate::attenuation::Attenuation;
use crate::ellipse::{Ellipse, fit_ellipse};
use crate::error::ImagingError;
use crate::geometry::{Projection, ViewGeometry, ViewPose};
use crate::scene::Cylinder;

/// Number of outline rays.
const RAYS: usize = 180;
/// The largest view angle from face-on that the marker is read at, deg.
pub const MAX_VIEW_DEG: f64 = 80.0;
/// The least share of the outline rays that must find the coin's edge (the arc coverage).
pub const MIN_ARC_COVERAGE: f64 = 0.5;
/// The largest relative standard uncertainty of the view angle that is given as an answer: a
/// tenth of the 1 % target, so that a given angle is within the target at 10 sigma of
/// the fit's own noise (the residual-based uncertainty knows nothing of model error).
pub const MAX_ANGLE_UNCERTAINTY: f64 = 0.001;

/// The thinnest the coin's silhouette gets within `MAX_VIEW_DEG` of face-on: minor over major
/// axis, `cos(theta) + (thickness / diameter) sin(theta)`.
pub fn thinnest_axis_ratio(marker: &crate::geometry::MarkerSize) -> f64 {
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
    /// The C-arm angle from the coin's pose fit, with the sidecar's sign, deg.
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
    /// Share of the outline rays that found the coin's edge (0 to 1).
    pub arc_coverage: f64,
    /// Standard uncertainty of `theta_deg` from the fit's residuals (the Gauss-Newton
    /// covariance), deg.
    pub theta_sigma_deg: f64,
}

/// The view pose of a coin at camera coordinates `c` (m) seen at C-arm angle `theta`.
fn pose_from(theta: f64, c: &Vector3<f64>, projection: Projection) -> ViewPose {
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
    // March out, then bisect the crossing.
    let step = 0.5;
    let start = ((guess - 4.0) / step).floor().max(0.0) * step;
    let mut inside = if start > 0.0 && chord_at(start) >= half {
        start
    } else {
        0.0
    };
    let mut r = inside + step;
    while r <= max_r {
        if chord_at(r) < half {
            let mut outside = r;
            for _ in 0..40 {
                let mid = 0.5 * (inside + outside);
                if chord_at(mid) >= half {
                    inside = mid;
                } else {
                    outside = mid;
                }
            }
            return Some(0.5 * (inside + outside));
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
    let coin = Cylinder {
        base: Point3::new(0.0, 0.0, -0.5e-3 * geometry.marker.thickness_mm),
        axis: Vector3::z(),
        length: 1e-3 * geometry.marker.thickness_mm.max(1e-6),
        radius: 0.5e-3 * d_mm,
        inner_radius: 0.0,
        cuts: Vec::new(),
    };
    // Initial pose: the paper's angle and the centre back-projected at the magnification the
    // major axis implies.
    let pitch = geometry.pitch_m();
    let a = (centre[0] - geometry.principal_point_px[0]) * pitch;
    let b = (centre[1] - geometry.principal_point_px[1]) * pitch;
    let mut params: Vec<f64> = match geometry.projection {
        Projection::Perspective => {
            let z = geometry.sid_m() * d_mm * 1e-3 / (ellipse.major_px * pitch);
            let s = z / geometry.sid_m();
            vec![theta_paper.max(0.05), a * s, b * s, z]
        }
        // In parallel projection a fourth parameter scales the coin: the edge spread shifts
        // every outline point alike, and a free scale takes that up as a free depth does in
        // perspective, instead of leaving it to the angle.
        Projection::Parallel => vec![theta_paper.max(0.05), a, b, 1.0],
    };
    let mut contrasts: Vec<f64> = outline.iter().map(|o| o.2).collect();
    contrasts.sort_by(f64::total_cmp);
    let contrast = contrasts[contrasts.len() / 2];
    let depth_of = |p: &[f64]| match geometry.projection {
        Projection::Perspective => p[3],
        Projection::Parallel => 0.0,
    };
    let residuals = |p: &[f64]| -> Option<Vec<f64>> {
        let c = Vector3::new(p[1], p[2], depth_of(p));
        let pose = pose_from(sign * p[0], &c, geometry.projection);
        let scaled;
        let coin = match geometry.projection {
            Projection::Perspective => &coin,
            Projection::Parallel => {
                scaled = Cylinder {
                    base: coin.base * p[3],
                    length: coin.length * p[3],
                    radius: coin.radius * p[3],
                    ..coin.clone()
                };
                &scaled
            }
        };
        outline
            .iter()
            .map(|(phi, r, _)| {
                model_radius(
                    coin,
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
    let mut current = residuals(&params).ok_or_else(|| ImagingError::NoMarker {
        reason: "the initial coin pose does not cover the outline's centre".into(),
    })?;
    let cost = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
    // Forward differences: the angle (rad) and the parallel scale by 1e-5, positions (m) by 1e-7.
    let jacobian = |params: &[f64], current: &[f64]| {
        let n = params.len();
        let mut jac = DMatrix::zeros(current.len(), n);
        for k in 0..n {
            let step = match (k, geometry.projection) {
                (0, _) | (3, Projection::Parallel) => 1e-5,
                _ => 1e-7,
            };
            let mut p = params.to_vec();
            p[k] += step;
            let Some(r) = residuals(&p) else { continue };
            for (row, (rk, r0)) in r.iter().zip(current).enumerate() {
                jac[(row, k)] = (rk - r0) / step;
            }
        }
        jac
    };
    // Gauss-Newton with step halving.
    for _ in 0..25 {
        let jac = jacobian(&params, &current);
        let rhs = DVector::from_column_slice(&current);
        let jt = jac.transpose();
        let Some(delta) = (&jt * &jac).lu().solve(&(-(&jt * rhs))) else {
            break;
        };
        let base_cost = cost(&current);
        let mut scale = 1.0;
        let mut improved = false;
        for _ in 0..12 {
            let trial: Vec<f64> = params
                .iter()
                .zip(delta.iter())
                .map(|(p, d)| p + scale * d)
                .collect();
            if let Some(r) = residuals(&trial)
                && cost(&r) < base_cost
            {
                params = trial;
                current = r;
                improved = true;
                break;
            }
            scale *= 0.5;
        }
        if !improved || delta.norm() * scale < 1e-10 {
            break;
        }
    }
    // The angle's uncertainty: s^2 (J^T J)^-1 at the solution, s^2 the residuals' variance.
    let dof = current.len().saturating_sub(params.len()).max(1) as f64;
    let variance = cost(&current) / dof;
    let theta_sigma = {
        let jac = jacobian(&params, &current);
        (jac.transpose() * &jac)
            .try_inverse()
            .map_or(f64::INFINITY, |inv| {
                (variance * inv[(0, 0)]).max(0.0).sqrt()
            })
    };
    // The sidecar says which way the C-arm turned; the magnitude is the marker's.
    let theta = sign * params[0].abs();
    let magnitude_deg = params[0].abs().to_degrees();
    if magnitude_deg > MAX_VIEW_DEG {
        return Err(ImagingError::Refused {
            item: "coin".into(),
            figure: format!(
                "seen at {magnitude_deg:.1} deg from face-on, beyond the {MAX_VIEW_DEG} deg the \
                 marker is read at"
            ),
        });
    }
    let relative = theta_sigma / params[0].abs().max(1e-9);
    if relative.is_nan() || relative > MAX_ANGLE_UNCERTAINTY {
        // Near face-on the outline barely changes with the angle (its minor axis goes as
        // cos(theta)); elsewhere a loose fit means the outline is not the coin's alone.
        let hint = if magnitude_deg < 20.0 {
            "a view this close to face-on does not fix its angle: turn the C-arm further".into()
        } else {
            format!(
                "the outline does not fix the angle (fit RMS {:.3} px: occluded, nearly edge-on, \
                 or not a clean ellipse)",
                (cost(&current) / current.len() as f64).sqrt()
            )
        };
        return Err(ImagingError::Refused {
            item: "coin".into(),
            figure: format!(
                "the view angle {magnitude_deg:.2} deg has a standard uncertainty of {:.3} deg \
                 ({:.2} %), more than {:.1} %: {hint}",
                theta_sigma.to_degrees(),
                100.0 * relative,
                100.0 * MAX_ANGLE_UNCERTAINTY
            ),
        });
    }
    let c = Vector3::new(params[1], params[2], depth_of(&params));
    let pose = pose_from(theta, &c, geometry.projection);
    let fit_rms_px = (cost(&current) / current.len() as f64).sqrt();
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
        arc_coverage,
        theta_sigma_deg: theta_sigma.to_degrees(),
    })
}
