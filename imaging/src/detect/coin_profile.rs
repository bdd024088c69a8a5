//! The coin's pose fitted to its edge profiles, so that a scatter background and the detector's
//! blur do not bias the outline.
//!
//! Scatter adds a smooth intensity `S` under the coin and around it alike. The level half-way
//! between the coin's plateau and the background outside it is then still half-way in the
//! primary beam, but the contrast read from those two levels, `ln(outside / plateau)`, is too
//! low, and the outline model of [`crate::detect::marker`] uses that contrast to say which chord through
//! the coin the half level belongs to: at SPR 0.1 the angle came out 1.5 % low. Here the
//! transmission across the edge, along the outline's normal at every outline point, is
//! modelled as `S + P (1 + g x) [G * exp(-A(c))](x)`: `c` the chord through the coin of the
//! pose, `A(c) = mu c / (1 + b mu c)` the coin's attenuation (`b` the beam's hardening in the
//! metal, 0 for a single energy), `G` a Gaussian blur, and per profile a scatter level `S`,
//! a primary level `P` and its slope `g` with the thigh's thickness. Where the coin is tilted
//! its edge is a ramp several pixels wide whose curvature fixes `mu` whatever `S` and `P` are.
//! The pose, `mu`, `b` and the blur are fitted by Gauss-Newton on the transmission residuals, with
//! the per-profile linear levels solved inside each evaluation (variable projection). Written
//! here because it is one small separable least-squares problem over a model no crate has.

use rayon::prelude::*;

use crate::detect::ellipse::Ellipse;
use crate::detect::gauss_newton;
use crate::geometry::view::{ViewGeometry, ViewPose};
use crate::image::attenuation::Attenuation;
use crate::scene::bodies::Cylinder;

/// The largest view angle from face-on that the marker is read at, deg.
pub const MAX_VIEW_DEG: f64 = 80.0;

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
const HARDENING_STEP: f64 = 1e-4;
/// Chi-square's 99.9 % point for one degree of freedom: the score above which the profiles
/// show a hardening beam.
const HARDENING_SCORE: f64 = 10.83;
/// The hardening the fit may take: from a single energy (0; slightly below, so that noise about
/// 0 does not stop the fit at its bound) to a beam far harder-hit than any diagnostic one
/// (0.1 to 0.5 at 80 kVp: 0.47 in view 1 of `realistic_imaging.toml`, with scatter).
const HARDENING_RANGE: std::ops::RangeInclusive<f64> = -0.05..=2.0;

/// The coin's pose parameters (`[angle rad, x m, y m, depth m or scale]`, as in
/// [`crate::detect::marker`]) and how they become a view pose and a coin.
pub struct PoseModel<'a> {
    /// The view's geometry.
    pub geometry: &'a ViewGeometry,
    /// The view pose of a parameter vector.
    pub pose_of: &'a dyn Fn(&[f64]) -> ViewPose,
    /// The coin of a parameter vector (scaled in parallel projection).
    pub coin_of: &'a dyn Fn(&[f64]) -> Cylinder,
    /// Whether the fourth parameter is a scale (parallel) rather than a depth (m).
    pub fourth_is_scale: bool,
    /// A prior on the first parameter (the angle, rad): its value and standard uncertainty
    /// (the C-arm's reported angle), or `None`.
    pub angle_prior: Option<(f64, f64)>,
}

/// The profile fit's result.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileFit {
    /// The pose parameters.
    pub params: Vec<f64>,
    /// The coin's attenuation at the outline's centre in the primary beam (`mu * chord` for a
    /// single energy).
    pub contrast: f64,
    /// The blur that fits the profiles (detector and sampling together), Gaussian sigma, px.
    pub blur_px: f64,
    /// The beam's hardening in the coin, `b` in `a / (1 + b a)` (0: a single energy).
    pub hardening: f64,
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
        * crate::detect::coin_profile::MAX_VIEW_DEG.to_radians().sin()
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
    let profile_residuals = |p: &[f64]| -> Option<Vec<f64>> {
        let (mu, blur_px, hardening) = (p[4].exp(), p[5].exp(), p[6]);
        // The angle's magnitude between face-on and edge-on, a blur the profiles can show, and
        // a hardening a beam can have.
        if p[0].abs() >= std::f64::consts::FRAC_PI_2
            || !(MIN_BLUR_PX..=half_window_px / 2.0).contains(&blur_px)
            || !HARDENING_RANGE.contains(&hardening)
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
                let primary: Vec<f64> = chord
                    .iter()
                    .map(|&c| (-attenuation(mu, hardening, c)).exp())
                    .collect();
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
    // The reported angle enters as one more residual, `(angle - reported) s / sigma`, with `s`
    // the profiles' own noise: then `s^2 (J^T J)^-1` is the information of the profiles and of
    // the report added, the two readings fused by their uncertainties. `s` is not known before
    // the fit: it is taken from the residuals where the fit starts, and again where it ends.
    let noise = std::cell::Cell::new(0.0);
    let profile_rows = std::cell::Cell::new(0usize);
    let residuals = |p: &[f64]| -> Option<Vec<f64>> {
        let mut out = profile_residuals(p)?;
        profile_rows.set(out.len());
        if let Some((reported, sigma)) = model.angle_prior {
            out.push((p[0] - reported) * noise.get() / sigma);
        }
        Some(out)
    };
    let rows_noise = |current: &[f64], free: usize| {
        let rows = &current[..profile_rows.get().min(current.len())];
        (gauss_newton::cost(rows) / rows.len().saturating_sub(free).max(1) as f64).sqrt()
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
        HARDENING_STEP,
    ];
    // First with a single energy's attenuation (no hardening); then, only if the profiles ask
    // for it (the score statistic for freeing the hardening beyond chi-square's 99.9 % point,
    // one degree of freedom), with the hardening fitted too. A free hardening the profiles do
    // not need would only blur the angle (it trades against the pose where an occluded arc
    // leaves few profiles).
    let held = |p: &[f64]| {
        let mut q = p.to_vec();
        q.push(0.0);
        residuals(&q)
    };
    if model.angle_prior.is_some() {
        let mut at_start = params.clone();
        at_start.push(0.0);
        let rows = profile_residuals(&at_start)?;
        noise.set((gauss_newton::cost(&rows) / rows.len().max(1) as f64).sqrt());
    }
    let (mut params, mut current) =
        gauss_newton::minimise(params, MAX_ITERATIONS, &steps[..6], &held)?;
    if model.angle_prior.is_some() {
        noise.set(rows_noise(&current, 6));
        (params, current) = gauss_newton::minimise(params, MAX_ITERATIONS, &steps[..6], &held)?;
    }
    params.push(0.0);
    let (score, held_covariance) =
        gauss_newton::score_for_last(&params, &current, &steps, &residuals);
    // The residuals along a profile are correlated (the blur spreads each pixel's noise over
    // its neighbours), so they hold fewer independent samples than they number; the score is
    // deflated by the variance inflation their autocorrelation gives.
    let score = score / variance_inflation(&current[..profile_rows.get()], measured_samples);
    let covariance = if score > HARDENING_SCORE {
        (params, current) = gauss_newton::minimise(params, MAX_ITERATIONS, &steps, &residuals)?;
        gauss_newton::covariance(&params, &current, &steps, &residuals)
    } else {
        held_covariance
    };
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
        contrast: attenuation(params[4].exp(), params[6], chord),
        blur_px: params[5].exp(),
        hardening: params[6],
        rms: rows_noise(&current, 0),
        theta_sigma,
        pose_covariance,
        params: params[..4].to_vec(),
    })
}

/// The coin's attenuation along a chord `c` (m): `a = mu c` for a single energy. Under a
/// polychromatic beam the soft photons go in the first tenths of a millimetre of metal and the
/// attenuation grows slower than the chord: `a / (1 + b a)`, `b` >= 0 the beam's hardening in
/// the coin (0 for a single energy). At 80 kVp through 2.5 mm Al, cupronickel's attenuation
/// follows it within 0.2 (of 5.3) over chords of 0 to 3.5 mm, with a finite slope at the edge;
/// a power of the chord fits the curve closer (0.07) but its infinite slope at the edge
/// misplaced the outline at 75 to 80 deg (0.4 to 0.7 % against 0.08 to 0.11 % here).
fn attenuation(mu: f64, hardening: f64, chord: f64) -> f64 {
    let a = mu * chord;
    a / (1.0 + hardening * a)
}

/// How many times the variance of a mean of the residuals exceeds that of as many independent
/// ones: `1 + 2 sum_k rho_k` over the lags at which the pooled autocorrelation within profiles
/// (of `per_profile` residuals each) stays positive, up to a quarter of a profile.
fn variance_inflation(residuals: &[f64], per_profile: usize) -> f64 {
    let variance = gauss_newton::cost(residuals) / residuals.len().max(1) as f64;
    if variance <= 0.0 || per_profile < 4 {
        return 1.0;
    }
    let mut inflation = 1.0;
    for lag in 1..per_profile / 4 {
        let (mut sum, mut count) = (0.0, 0usize);
        for profile in residuals.chunks(per_profile) {
            for pair in profile.windows(lag + 1) {
                sum += pair[0] * pair[lag];
                count += 1;
            }
        }
        let rho = sum / count.max(1) as f64 / variance;
        if rho <= 0.0 {
            break;
        }
        inflation += 2.0 * rho;
    }
    inflation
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
