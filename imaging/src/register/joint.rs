//! The joint refinement: both bodies and both views' poses together on the finest level, each
//! view held by its coin's prior. The coin's outline fixes a view's pose to its fit's
//! covariance; the bone, seen in both views as one rigid shape, fixes how the views lie to
//! each other (most where the coin is weakest: near face-on, where the C-arm's reported angle
//! is all that holds it).
//!
//! The cost is a negative log-likelihood in units of chi-squared: each gradient residual over
//! its part's standard deviation, weighted by the square root of the share of the part's
//! residuals that count as independent (`Region::independent_share`: the residuals at the
//! fixed-view solution run along the bone's edges, correlated over most of its length, and
//! taken as independent they would claim a view angle to a hundredth of a degree that the
//! cost, profiled, does not fix to one), plus `|a|^2`, with `a` each view's pose in the
//! whitened coordinates of its coin's covariance. The coin's outline enters through its fit's
//! covariance, which is that fit's own Gauss-Newton linearisation.
//!
//! Measured on the default scenario's views (`tests/registration.rs`): with view 1's coin read
//! 1 deg off and stated to 1 deg, the refinement leaves it 1.000 deg off (0.98 with the
//! residuals taken as independent), while `H^-1` (the normal matrix of image and prior rows)
//! claims 0.011 deg. The cost, profiled over the view's angle
//! with the fragments registered again at each, varies by 6e-4 in gradient correlation over
//! 3 deg and peaks 0.5 deg from the truth: between a CT mesh and the bone as imaged, the model
//! error, not the pixels' noise, bounds what the bone says of the views. So the refined views
//! move the fragments, but the propagation of each coin's uncertainty does not count the
//! bone's hold on the views (`Solved::with_views_moved`).

use nalgebra::{DMatrix, DVector, Isometry3};

use crate::geometry::view::ViewPose;
use crate::register::drr::drr;
use crate::register::lm;
use crate::register::solve::{
    Level, LevelReport, PER_BODY, RefinedView, RegistrationView, SolverOptions, body_displacements,
    central_differences, pixel_at_isocentre,
};
use crate::register::view_prior::ViewPrior;

/// The joint refinement's result.
pub(super) struct Joint {
    /// Each body's pose in the marker frame.
    pub marker_from_body: [Isometry3<f64>; 2],
    /// Each view's pose in the marker frame.
    pub view_poses: Vec<ViewPose>,
    /// Per view, its angle as read and as refined.
    pub refined_views: Vec<RefinedView>,
    /// How the stage went.
    pub report: LevelReport,
}

/// Where each view's whitened parameters start, after the bodies' twelve; and their total.
fn offsets_of(priors: &[ViewPrior]) -> (Vec<usize>, usize) {
    let mut offsets = Vec::new();
    let mut at = 2 * PER_BODY;
    for p in priors {
        offsets.push(at);
        at += p.len();
    }
    (offsets, at)
}

/// Per image residual, its standard deviation over the square root of the share of its part
/// (view and gradient axis) that counts as independent (`Region::independent_share`): the
/// scale of its noise.
fn noise_scale(level: &Level<'_>, r: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(r.len());
    let mut at = 0;
    for v in &level.views {
        let m = v.region.pixels.len();
        for _axis in 0..2 {
            let part = &r[at..at + m];
            let variance = lm::cost(part) / m.max(1) as f64;
            let share = v.region.independent_share(part).max(1e-300);
            out.extend(std::iter::repeat_n((variance / share).sqrt(), m));
            at += m;
        }
    }
    out
}

/// Refine the bodies (at `level.start`, the fixed-view solution) and the views (at their
/// priors) together on `level` (of block `factor`).
pub(super) fn refine(
    level: &Level<'_>,
    priors: &[ViewPrior],
    factor: u32,
    views: &[RegistrationView<'_>],
    options: &SolverOptions,
) -> Joint {
    let weights = {
        let drrs = level.drrs(&level.poses(&[0.0; 12]), &level.given_poses());
        noise_scale(level, &level.residuals(&drrs))
            .into_iter()
            .map(|scale| if scale > 0.0 { 1.0 / scale } else { 0.0 })
            .collect::<Vec<f64>>()
    };
    let weighted =
        |r: Vec<f64>| -> Vec<f64> { r.iter().zip(&weights).map(|(a, w)| a * w).collect() };
    let (offsets, n) = offsets_of(priors);
    let free = n - 2 * PER_BODY;
    let view_poses = |q: &[f64]| -> Vec<ViewPose> {
        priors
            .iter()
            .zip(&offsets)
            .map(|(p, &o)| p.pose(&q[o..o + p.len()]))
            .collect()
    };
    let with_prior = |r: Vec<f64>, q: &[f64]| {
        let mut r = weighted(r);
        r.extend(&q[2 * PER_BODY..]);
        r
    };
    let residuals = |q: &DVector<f64>| {
        let poses = view_poses(q.as_slice());
        let drrs = level.drrs(&level.poses(q.as_slice()), &poses);
        lm::Evaluated {
            r: with_prior(level.residuals(&drrs), q.as_slice()),
            state: (drrs, poses),
        }
    };
    let pixel = views
        .iter()
        .map(|v| pixel_at_isocentre(v.geometry, factor))
        .fold(0.0, f64::max);
    let mut displacement = body_displacements(options.lever_m);
    for p in priors {
        displacement.extend(p.displacement_per_unit(options.lever_m));
    }
    let steps: Vec<f64> = displacement
        .iter()
        .map(|d| options.difference_step * pixel / d.max(1e-300))
        .collect();
    let view_of = |k: usize| offsets.iter().rposition(|&o| o <= k).unwrap_or(0);
    type State = (Vec<[Vec<f64>; 2]>, Vec<ViewPose>);
    let jacobian = |q: &DVector<f64>, at: &lm::Evaluated<State>| {
        let (drrs, poses) = &at.state;
        let rows = at.r.len() - free;
        let bodies_at = level.poses(q.as_slice());
        let image = central_differences(rows, &steps, |k, h| {
            let mut moved = q.clone();
            moved[k] += h;
            if k < 2 * PER_BODY {
                let b = k / PER_BODY;
                return weighted(level.residuals_with_body(
                    b,
                    &level.poses(moved.as_slice())[b],
                    drrs,
                    poses,
                ));
            }
            let v = view_of(k);
            let o = offsets[v];
            let pose = priors[v].pose(&moved.as_slice()[o..o + priors[v].len()]);
            let mut d = drrs.clone();
            d[v] = [0, 1].map(|b| {
                drr(
                    &level.bodies[b],
                    &bodies_at[b],
                    &level.views[v].geometry,
                    &pose,
                )
            });
            weighted(level.residuals(&d))
        });
        let mut full = DMatrix::zeros(rows + free, n);
        full.view_mut((0, 0), (rows, n)).copy_from(&image);
        for j in 0..free {
            full[(rows + j, 2 * PER_BODY + j)] = 1.0;
        }
        full
    };
    let out = lm::minimise(
        DVector::zeros(n),
        residuals,
        jacobian,
        &options.limits(&displacement, pixel),
    );
    let q = out.p.as_slice();
    let rows = out.at.r.len() - free;
    let (drrs, poses) = &out.at.state;
    let report = LevelReport {
        factor,
        iterations: out.iterations,
        converged: out.converged,
        similarity: level.similarity(drrs),
        residuals: rows,
        views_free: true,
    };
    let normal = out.jacobian.transpose() * &out.jacobian;
    let h_inverse = normal
        .clone()
        .try_inverse()
        .unwrap_or_else(|| DMatrix::repeat(n, n, f64::INFINITY));
    let refined_views = priors
        .iter()
        .zip(&offsets)
        .map(|(p, &o)| {
            let g = p.angle_per_unit();
            let block = h_inverse.view((o, o), (p.len(), p.len()));
            let g = DVector::from_vec(g);
            RefinedView {
                coin_angle_deg: p.angle_rad(&vec![0.0; p.len()]).to_degrees(),
                angle_deg: p.angle_rad(&q[o..o + p.len()]).to_degrees(),
                angle_sigma_deg: (g.transpose() * block * &g)[(0, 0)]
                    .max(0.0)
                    .sqrt()
                    .to_degrees(),
                coin_angle_sigma_deg: g.norm().to_degrees(),
            }
        })
        .collect();
    Joint {
        marker_from_body: level.poses(q),
        view_poses: poses.clone(),
        refined_views,
        report,
    }
}
