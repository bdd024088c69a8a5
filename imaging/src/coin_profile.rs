//! The coin's pose fitted to its edge profiles, so that a scatter background and the detector's
//! blur do not bias the outline.
//!
//! Scatter adds a smooth intensity `S` under the coin and around it alike. The level half-way
//! between the coin's plateau and the background outside it is then still half-way in the
//! primary beam, but the contrast read from those two levels, `ln(outside / plateau)`, is too
//! low, and the outline model of [`crate::marker`] uses that contrast to say which chord through
//! the coin the half level belongs to: at SPR 0.1 the angle came out 1.5 % low. Here the
//! transmission across the edge, along the outline's normal at every outline point, is
//! modelled as `S + P (1 + g x) [G * exp(-mu c)](x)`: `c` the chord through the coin of the
//! pose, `mu` the coin's attenuation, `G` a Gaussian blur, and per profile a scatter level `S`,
//! a primary level `P` and its slope `g` with the thigh's thickness. Where the coin is tilted
//! its edge is a ramp several pixels wide whose curvature fixes `mu` whatever `S` and `P` are.
//! The pose, `mu` and the blur are fitted by Gauss-Newton on the transmission residuals, with
//! the per-profile linear levels solved inside each evaluation (variable projection). Written
//! here because it is one small separable least-squares problem over a model no crate has.

use rayon::prelude::*;

use crate::attenuation::Attenuation;
use crate::ellipse::Ellipse;
use crate::gauss_newton;
use crate::geometry::{ViewGeometry, ViewPose};
use crate::scene::Cylinder;

/// Model sample spacing along a profile, px.
const FINE_STEP_PX: f64 = 0.25;
/// Measured samples per pixel of profile: one, so that the residuals are nearly independent.
const FINE_PER_SAMPLE: usize = 4;
/// Least half-length of the measured profile about the outline point, px.
const HALF_WINDOW_PX: f64 = 8.0;
/// Plain plateau or background kept beyond each end of the coin's widest ramp, px (some
/// three blur sigmas).
const RAMP_CONTEXT_PX: f64 = 3.0;
/// Model samples beyond each end of the measured profile, for the blur, px.
const MARGIN_PX: f64 = 3.0;
/// The least blur fitted, px: below it the model's 0.25 px sampling cannot show it.
const MIN_BLUR_PX: f64 = 0.1;
/// Most Gauss-Newton iterations: the fit starts from the outline's pose, near the solution.
const MAX_ITERATIONS: usize = 25;
/// Finite-difference steps: angle (rad), position (m) or parallel scale, ln mu, ln blur.
const ANGLE_STEP: f64 = 1e-5;
const POSITION_STEP: f64 = 1e-7;
const SCALE_STEP: f64 = 1e-5;
const LOG_STEP: f64 = 1e-4;

/// The coin's pose parameters (`[angle rad, x m, y m, depth m or scale]`, as in
/// [`crate::marker`]) and how they become a view pose and a coin.
pub struct PoseModel<'a> {
    /// The view's geometry.
    pub geometry: &'a ViewGeometry,
    /// The view pose of a parameter vector.
    pub pose_of: &'a dyn Fn(&[f64]) -> ViewPose,
    /// The coin of a parameter vector (scaled in parallel projection).
    pub coin_of: &'a dyn Fn(&[f64]) -> Cylinder,
    /// Whether the fourth parameter is a scale (parallel) rather than a depth (m).
    pub fourth_is_scale: bool,
}

/// The profile fit's result.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileFit {
    /// The pose parameters.
    pub params: Vec<f64>,
    /// The coin's attenuation at the outline's centre in the primary beam, `mu * chord`.
    pub contrast: f64,
    /// The blur that fits the profiles (detector and sampling together), Gaussian sigma, px.
    pub blur_px: f64,
    /// RMS transmission residual (transmission is 0 to 1).
    pub rms: f64,
    /// Standard uncertainty of the angle, rad.
    pub theta_sigma: f64,
    /// Covariance of the pose parameters (angle rad, position m, depth m or scale), from the
    /// residuals.
    pub pose_covariance: [[f64; 4]; 4],
}

/// One profile: where it runs and what was measured along it.
struct Profile {
    /// The outline point, px.
    origin: [f64; 2],
    /// The outward unit normal.
    normal: [f64; 2],
    /// Measured transmission, one per pixel of the window.
    measured: Vec<f64>,
}

/// The outward unit normal of `ellipse` at (near) the point `p`, px.
fn normal_at(ellipse: &Ellipse, p: [f64; 2]) -> [f64; 2] {
    let (s, c) = ellipse.angle_rad.sin_cos();
    let (dx, dy) = (p[0] - ellipse.centre_px[0], p[1] - ellipse.centre_px[1]);
    let (x, y) = (c * dx + s * dy, -s * dx + c * dy);
    let (a, b) = (0.5 * ellipse.major_px, 0.5 * ellipse.minor_px);
    let (nx, ny) = (x / (a * a), y / (b * b));
    let (gx, gy) = (c * nx - s * ny, s * nx + c * ny);
    let norm = gx.hypot(gy).max(1e-12);
    [gx / norm, gy / norm]
}

/// Fit the pose, the coin's attenuation and the blur to the transmission profiles across the
/// outline `points` (px) of `ellipse`, from the pose `start` and the contrast `contrast` read
/// at the outline's centre. `None` when no profile lies in the field or the fit leaves the
/// model's domain (the coin no longer under the profiles).
pub fn fit_profiles(
    att: &Attenuation,
    model: &PoseModel<'_>,
    ellipse: &Ellipse,
    points: &[[f64; 2]],
    start: &[f64],
    contrast: f64,
) -> Option<ProfileFit> {
    // The window holds the coin's edge ramp at its widest (the coin seen at MAX_VIEW_DEG: its
    // thickness across the view, magnified, in pixels), with plain levels either side; at
    // least HALF_WINDOW_PX.
    let geometry = model.geometry;
    let widest_ramp_px = geometry.marker.thickness_mm
        * crate::marker::MAX_VIEW_DEG.to_radians().sin()
        * geometry.magnification()
        / geometry.pixel_pitch_mm;
    let half_window_px = HALF_WINDOW_PX
        .max(0.5 * widest_ramp_px + RAMP_CONTEXT_PX)
        .ceil();
    let measured_samples = (2.0 * half_window_px) as usize + 1;
    let profiles: Vec<Profile> = points
        .iter()
        .filter_map(|&origin| {
            let normal = normal_at(ellipse, origin);
            let reach = half_window_px + MARGIN_PX;
            let inside = |t: f64| {
                att.field
                    .contains(origin[0] + t * normal[0], origin[1] + t * normal[1], 1.0)
            };
            if !(inside(-reach) && inside(reach)) {
                return None;
            }
            let measured = (0..measured_samples)
                .map(|n| {
                    let t = n as f64 - half_window_px;
                    att.sample_transmission(origin[0] + t * normal[0], origin[1] + t * normal[1])
                })
                .collect();
            Some(Profile {
                origin,
                normal,
                measured,
            })
        })
        .collect();
    if profiles.is_empty() {
        return None;
    }
    let margin = (MARGIN_PX / FINE_STEP_PX) as usize;
    let fine_samples = (measured_samples - 1) * FINE_PER_SAMPLE + 1 + 2 * margin;
    let centre = ellipse.centre_px;
    type Chords = Option<([f64; 4], Vec<Vec<f64>>)>;
    let chord_cache: std::cell::RefCell<Chords> = std::cell::RefCell::new(None);
    let residuals = |p: &[f64]| -> Option<Vec<f64>> {
        let (mu, blur_px) = (p[4].exp(), p[5].exp());
        // The angle's magnitude between face-on and edge-on, and a blur the profiles can show.
        if p[0].abs() >= std::f64::consts::FRAC_PI_2
            || !(MIN_BLUR_PX..=half_window_px / 2.0).contains(&blur_px)
        {
            return None;
        }
        // The chords depend on the pose alone: the contrast's and the blur's Jacobian columns
        // (taken first, see `gauss_newton::jacobian`) reuse the last pose's.
        let key = [p[0], p[1], p[2], p[3]];
        if chord_cache.borrow().as_ref().is_none_or(|(k, _)| *k != key) {
            let pose = (model.pose_of)(p);
            let coin = (model.coin_of)(p);
            let chords: Vec<Vec<f64>> = profiles
                .par_iter()
                .map(|profile| {
                    (0..fine_samples)
                        .map(|n| {
                            let t = (n as f64 - margin as f64) * FINE_STEP_PX - half_window_px;
                            let (o, d) = pose.ray(
                                model.geometry,
                                profile.origin[0] + t * profile.normal[0],
                                profile.origin[1] + t * profile.normal[1],
                            );
                            coin.chord_outer(&o, &d)
                        })
                        .collect()
                })
                .collect();
            *chord_cache.borrow_mut() = Some((key, chords));
        }
        let cache = chord_cache.borrow();
        let chords = &cache.as_ref()?.1;
        let kernel = gaussian_kernel(blur_px / FINE_STEP_PX);
        // Profile by profile in parallel; the residuals keep the profiles' order.
        let per_profile: Vec<(bool, Vec<f64>)> = profiles
            .par_iter()
            .zip(chords)
            .map(|(profile, chord)| {
                let primary: Vec<f64> = chord.iter().map(|c| (-mu * c).exp()).collect();
                let mut blurred = vec![0.0; fine_samples];
                convolve(&primary, &kernel, &mut blurred);
                let at_samples: Vec<f64> = (0..measured_samples)
                    .map(|n| blurred[margin + n * FINE_PER_SAMPLE])
                    .collect();
                let mut out = Vec::with_capacity(measured_samples);
                linear_fit_residuals(&at_samples, &profile.measured, &mut out);
                (at_samples.iter().any(|&v| v < 1.0), out)
            })
            .collect();
        let covered = per_profile.iter().any(|(c, _)| *c);
        let out: Vec<f64> = per_profile.into_iter().flat_map(|(_, r)| r).collect();
        covered.then_some(out)
    };
    let centre_chord = {
        let (o, d) = (model.pose_of)(start).ray(model.geometry, centre[0], centre[1]);
        (model.coin_of)(start).chord_outer(&o, &d)
    };
    if centre_chord <= 0.0 || contrast <= 0.0 {
        return None;
    }
    let mut params = start.to_vec();
    params.push((contrast / centre_chord).ln());
    // The blur starts at one pixel, the spread of pixel integration and interpolation together.
    params.push(0.0);
    let fourth_step = if model.fourth_is_scale {
        SCALE_STEP
    } else {
        POSITION_STEP
    };
    let steps = [
        ANGLE_STEP,
        POSITION_STEP,
        POSITION_STEP,
        fourth_step,
        LOG_STEP,
        LOG_STEP,
    ];
    let (params, current) = gauss_newton::minimise(params, MAX_ITERATIONS, &steps, &residuals)?;
    let covariance = gauss_newton::covariance(&params, &current, &steps, &residuals);
    let theta_sigma = covariance
        .as_ref()
        .map_or(f64::INFINITY, |c| c[(0, 0)].max(0.0).sqrt());
    // The pose block (the first four parameters), zero when singular (then `theta_sigma` is
    // infinite and the coin is refused).
    let mut pose_covariance = [[0.0; 4]; 4];
    if let Some(c) = &covariance {
        for (i, row) in pose_covariance.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = c[(i, j)];
            }
        }
    }
    let chord = {
        let (o, d) = (model.pose_of)(&params).ray(model.geometry, centre[0], centre[1]);
        (model.coin_of)(&params).chord_outer(&o, &d)
    };
    Some(ProfileFit {
        contrast: params[4].exp() * chord,
        blur_px: params[5].exp(),
        rms: (gauss_newton::cost(&current) / current.len().max(1) as f64).sqrt(),
        theta_sigma,
        pose_covariance,
        params: params[..4].to_vec(),
    })
}

/// A normalised Gaussian of standard deviation `sigma` samples, truncated at 3 sigma.
fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let half = (3.0 * sigma).ceil().max(1.0) as isize;
    let mut kernel: Vec<f64> = (-half..=half)
        .map(|k| (-0.5 * (k as f64 / sigma.max(1e-6)).powi(2)).exp())
        .collect();
    let total: f64 = kernel.iter().sum();
    kernel.iter_mut().for_each(|v| *v /= total);
    kernel
}

/// `out = signal * kernel`, the signal held at its end values beyond its ends.
fn convolve(signal: &[f64], kernel: &[f64], out: &mut [f64]) {
    let half = (kernel.len() / 2) as isize;
    let last = signal.len() as isize - 1;
    for (n, o) in out.iter_mut().enumerate() {
        *o = kernel
            .iter()
            .enumerate()
            .map(|(k, w)| w * signal[(n as isize + k as isize - half).clamp(0, last) as usize])
            .sum();
    }
}

/// Append the residuals of the least-squares fit `measured ~ a + (b + c x) model` (x the
/// sample's offset from the window's centre, px) to `out`: the scatter is constant over the
/// window and the primary behind the coin slopes with the thigh's thickness. Where the model
/// is flat (the profile misses the coin) only `a` is fitted.
fn linear_fit_residuals(model: &[f64], measured: &[f64], out: &mut Vec<f64>) {
    let middle = 0.5 * (model.len() as f64 - 1.0);
    let basis = |n: usize, m: f64| nalgebra::Vector3::new(1.0, m, (n as f64 - middle) * m);
    let mut normal = nalgebra::Matrix3::<f64>::zeros();
    let mut rhs = nalgebra::Vector3::<f64>::zeros();
    for (n, (m, y)) in model.iter().zip(measured).enumerate() {
        let b = basis(n, *m);
        normal += b * b.transpose();
        rhs += b * *y;
    }
    let spread = model.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - model.iter().copied().fold(f64::INFINITY, f64::min);
    let coefficients = if spread > 1e-9 {
        normal.cholesky().map(|c| c.solve(&rhs))
    } else {
        None
    };
    match coefficients {
        Some(k) => out.extend(
            model
                .iter()
                .zip(measured)
                .enumerate()
                .map(|(n, (m, y))| y - basis(n, *m).dot(&k)),
        ),
        None => {
            let mean = measured.iter().sum::<f64>() / measured.len().max(1) as f64;
            out.extend(measured.iter().map(|y| y - mean));
        }
    }
}
