//! Joint intensity-based 2D/3D registration of two rigid bodies in two views: Levenberg-
//! Marquardt on the gradient-correlation residuals of both views, over a resolution pyramid,
//! each body the other's background where they overlap in projection.
//!
//! Parameters: per body a rotation vector (rad) about its centre and a translation (m), both in
//! the marker frame, applied to its pose at the start. Jacobians are central differences of
//! half a pixel (forward differences of any size stall short of the minimum: see
//! `SolverOptions::difference_step`); only the moved body's DRR is recomputed. Convergence: a
//! step below a hundredth of a pixel, a relative decrease of the cost below 1e-4, or no damped
//! step that lowers it (`lm`). The covariance of the twelve parameters at the solution
//! is `s^2 (J^T J)^-1` with `s^2` the residual variance: first order, with the pixels taken as
//! independent. A last stage on the finest level frees the views' poses too, each held by its
//! coin's prior (`joint`).

use nalgebra::{
    DMatrix, DVector, Isometry3, Point3, SMatrix, Translation3, UnitQuaternion, Vector3,
};
use rayon::prelude::*;

use crate::geometry::view::{ViewGeometry, ViewPose};
use crate::image::attenuation::Attenuation;
use crate::register::drr::{RigidBody, coarse_geometry, drr, observed};
use crate::register::similarity::{Masked, Region, gradient_correlation};
use crate::register::view_prior::ViewPrior;
use crate::register::{joint, lm};

/// Parameters per body.
pub(super) const PER_BODY: usize = 6;

/// Twelve parameters: two bodies' rotation vectors (rad) and translations (m).
pub type Params = SMatrix<f64, 12, 1>;

/// One view as registration sees it.
#[derive(Debug, Clone)]
pub struct RegistrationView<'a> {
    /// Its geometry (full resolution, as corrected).
    pub geometry: &'a ViewGeometry,
    /// Its pose in the marker frame (from the coin).
    pub pose: ViewPose,
    /// Its attenuation image `-ln(I / I0)` and field.
    pub attenuation: &'a Attenuation,
    /// What the bodies' DRR cannot hold (the coin, the pins), full-resolution px.
    pub masked: Vec<Masked>,
    /// The pose's prior from the coin's fit, for the joint refinement; `None` holds the pose
    /// as given.
    pub prior: Option<ViewPrior>,
}

/// How the solver runs.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverOptions {
    /// Pyramid levels, coarse to fine: each a block size in pixels.
    pub levels: Vec<u32>,
    /// Levenberg-Marquardt iterations allowed per level.
    pub max_iterations: usize,
    /// Convergence: every parameter's step, as a displacement at the lever arm (m), below this
    /// fraction of the level's pixel at the isocentre.
    pub step_tolerance: f64,
    /// Convergence: an accepted step lowering the cost by less than this share of it.
    pub cost_tolerance: f64,
    /// The central differences' step, as a displacement at the lever arm, in the level's pixels
    /// at the isocentre: the cost's valley is about a pixel wide, so a step much smaller sees
    /// the DRR's sampling and a one-sided step of this size its curvature.
    pub difference_step: f64,
    /// The lever arm that turns a rotation into a displacement, m (the bone's half-length in
    /// view).
    pub lever_m: f64,
    /// Whether a last stage refines the views' poses with the bodies (where every view has a
    /// prior): the coin's outline and the bone in both views together (`joint`; off by
    /// default: measured, the bone says little of a view).
    pub refine_views: bool,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            levels: vec![8, 4],
            max_iterations: 40,
            step_tolerance: 0.01,
            cost_tolerance: 1e-4,
            difference_step: 0.5,
            lever_m: 0.05,
            refine_views: false,
        }
    }
}

impl SolverOptions {
    /// The loop's limits for parameters that move `displacement_per_unit` (m) each, on a level
    /// whose pixel at the isocentre is `pixel_m`.
    pub(super) fn limits<'a>(
        &self,
        displacement_per_unit: &'a [f64],
        pixel_m: f64,
    ) -> lm::Limits<'a> {
        lm::Limits {
            max_iterations: self.max_iterations,
            displacement_per_unit,
            step_m: self.step_tolerance * pixel_m,
            cost_share: self.cost_tolerance,
        }
    }
}

/// What one level of the solver ended with.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LevelReport {
    /// Block size, px.
    pub factor: u32,
    /// Iterations taken.
    pub iterations: usize,
    /// Whether the step test was met (not the iteration limit).
    pub converged: bool,
    /// Gradient correlation at the end, -1 to 1.
    pub similarity: f64,
    /// Residuals compared.
    pub residuals: usize,
    /// Whether the views' poses were free at this stage (the joint refinement).
    pub views_free: bool,
}

/// The registration's result.
#[derive(Debug, Clone)]
pub struct Solved {
    /// Each body's pose in the marker frame.
    pub marker_from_body: [Isometry3<f64>; 2],
    /// The centres the rotations turn about, marker frame, m.
    pub centres: [Point3<f64>; 2],
    /// The parameters' covariance at the solution (rad^2, m^2).
    pub covariance: SMatrix<f64, 12, 12>,
    /// Per level, coarse to fine, then the joint refinement if it ran.
    pub levels: Vec<LevelReport>,
    /// Each view's pose in the marker frame: refined, or as given.
    pub view_poses: Vec<ViewPose>,
    /// Per view, how the joint refinement moved its angle (empty when it did not run).
    pub refined_views: Vec<RefinedView>,
    /// What the linearised propagation needs.
    linear: Linear,
}

/// One view's angle after the joint refinement.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RefinedView {
    /// The C-arm angle as the coin read it, deg (the sidecar's sign).
    pub coin_angle_deg: f64,
    /// The C-arm angle refined with the bone in both views, deg.
    pub angle_deg: f64,
    /// Its first-order standard uncertainty (the coin's prior and the bone together, the
    /// residuals weighted by their independent share), deg. Measured, far too confident: the
    /// model error between the CT mesh and the bone as imaged is not in it.
    pub angle_sigma_deg: f64,
    /// The coin's own standard uncertainty of the angle, deg.
    pub coin_angle_sigma_deg: f64,
}

/// What the linearised propagation needs: the fixed-view problem at its finest level's
/// solution.
#[derive(Debug, Clone)]
struct Linear {
    bodies: [RigidBody; 2],
    /// The bodies' poses where it is linearised.
    at: [Isometry3<f64>; 2],
    jacobian: DMatrix<f64>,
    normal_inverse: SMatrix<f64, 12, 12>,
    /// `J^T r` there (near zero: the solution).
    nominal_gradient: SMatrix<f64, 12, 1>,
    factor: u32,
}

/// `pose` moved by one body's six parameters about `centre`.
pub(super) fn moved(pose: &Isometry3<f64>, centre: &Point3<f64>, p: &[f64]) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(p[0], p[1], p[2]));
    let t = Vector3::new(p[3], p[4], p[5]);
    let shift = centre.coords + t - rotation * centre.coords;
    Isometry3::from_parts(Translation3::from(shift), rotation) * pose
}

/// One view at a pyramid level: its coarse geometry, its pose as given, the compared region
/// and the image's normalised gradients there.
#[derive(Clone)]
pub(super) struct LevelView {
    pub geometry: ViewGeometry,
    pub pose: ViewPose,
    pub region: Region,
    pub seen: Vec<f64>,
}

/// A view at a pyramid level.
pub(super) fn at_level(v: &RegistrationView<'_>, factor: u32) -> LevelView {
    let geometry = coarse_geometry(v.geometry, factor);
    let region = Region::new(
        geometry.width_px as usize,
        geometry.height_px as usize,
        factor,
        &v.attenuation.field,
        &v.masked,
    );
    let seen = region.normalised_gradients(&observed(v.attenuation, factor));
    LevelView {
        geometry,
        pose: v.pose,
        region,
        seen,
    }
}

/// One level's fixed data.
pub(super) struct Level<'a> {
    pub views: Vec<LevelView>,
    /// The bodies as meshed for this level.
    pub bodies: &'a [RigidBody; 2],
    pub start: [Isometry3<f64>; 2],
    pub centres: [Point3<f64>; 2],
}

impl Level<'_> {
    /// The bodies' poses at the first twelve of `p`.
    pub fn poses(&self, p: &[f64]) -> [Isometry3<f64>; 2] {
        [0, 1].map(|b| {
            moved(
                &self.start[b],
                &self.centres[b],
                &p[b * PER_BODY..(b + 1) * PER_BODY],
            )
        })
    }

    /// Each view's DRR of each body, the views at `view_poses`.
    pub fn drrs(&self, poses: &[Isometry3<f64>; 2], view_poses: &[ViewPose]) -> Vec<[Vec<f64>; 2]> {
        self.views
            .iter()
            .zip(view_poses)
            .map(|(v, pose)| [0, 1].map(|b| drr(&self.bodies[b], &poses[b], &v.geometry, pose)))
            .collect()
    }

    /// The views' poses as given.
    pub fn given_poses(&self) -> Vec<ViewPose> {
        self.views.iter().map(|v| v.pose).collect()
    }

    /// The gradient-difference residuals of every view.
    pub fn residuals(&self, drrs: &[[Vec<f64>; 2]]) -> Vec<f64> {
        let mut out = Vec::new();
        for (v, d) in self.views.iter().zip(drrs) {
            let sum: Vec<f64> = d[0].iter().zip(&d[1]).map(|(a, b)| a + b).collect();
            let g = v.region.normalised_gradients(&sum);
            out.extend(g.iter().zip(&v.seen).map(|(a, b)| a - b));
        }
        out
    }

    /// The mean gradient correlation over the views.
    pub fn similarity(&self, drrs: &[[Vec<f64>; 2]]) -> f64 {
        let mut total = 0.0;
        for (v, d) in self.views.iter().zip(drrs) {
            let sum: Vec<f64> = d[0].iter().zip(&d[1]).map(|(a, b)| a + b).collect();
            total += gradient_correlation(&v.region.normalised_gradients(&sum), &v.seen);
        }
        total / self.views.len() as f64
    }

    /// The residuals with body `b` at `pose` and the other as in `base` (the views at
    /// `view_poses`): only the moved body's DRRs are recomputed.
    pub fn residuals_with_body(
        &self,
        b: usize,
        pose: &Isometry3<f64>,
        base: &[[Vec<f64>; 2]],
        view_poses: &[ViewPose],
    ) -> Vec<f64> {
        let drrs: Vec<[Vec<f64>; 2]> = self
            .views
            .iter()
            .zip(base)
            .zip(view_poses)
            .map(|((v, d), view)| {
                let mine = drr(&self.bodies[b], pose, &v.geometry, view);
                if b == 0 {
                    [mine, d[1].clone()]
                } else {
                    [d[0].clone(), mine]
                }
            })
            .collect();
        self.residuals(&drrs)
    }
}

/// Central differences of `at(k, h)` (the residuals with parameter `k` moved by `h`) for the
/// `steps.len()` parameters, in parallel: the Jacobian's columns.
pub(super) fn central_differences(
    rows: usize,
    steps: &[f64],
    at: impl Fn(usize, f64) -> Vec<f64> + Sync,
) -> DMatrix<f64> {
    let columns: Vec<Vec<f64>> = (0..steps.len())
        .into_par_iter()
        .map(|k| {
            let plus = at(k, steps[k]);
            let minus = at(k, -steps[k]);
            plus.iter()
                .zip(&minus)
                .map(|(a, z)| (a - z) / (2.0 * steps[k]))
                .collect()
        })
        .collect();
    let mut jac = DMatrix::zeros(rows, steps.len());
    for (k, column) in columns.iter().enumerate() {
        jac.set_column(k, &DVector::from_column_slice(column));
    }
    jac
}

/// The level's pixel at the isocentre, m.
pub(super) fn pixel_at_isocentre(geometry: &ViewGeometry, factor: u32) -> f64 {
    geometry.pitch_m() * f64::from(factor) / geometry.magnification()
}

/// Per body parameter, the displacement a unit of it makes (m): rotations at the lever arm.
pub(super) fn body_displacements(lever_m: f64) -> Vec<f64> {
    (0..12)
        .map(|k| if k % PER_BODY < 3 { lever_m } else { 1.0 })
        .collect()
}

/// Register both bodies in both views from their poses `start` (marker frame), turning each
/// about `centres`; `bodies` holds the bodies meshed for each of `options.levels` (a mesh much
/// finer than a level's pixel adds triangles, not information). With
/// `options.refine_views` and a prior on every view, a last stage on the finest level frees
/// the views' poses too (`joint`). `None` when a level has no pixel to compare or no bodies.
pub fn solve(
    views: &[RegistrationView<'_>],
    bodies: &[[RigidBody; 2]],
    start: [Isometry3<f64>; 2],
    centres: [Point3<f64>; 2],
    options: &SolverOptions,
) -> Option<Solved> {
    let mut p = DVector::zeros(12);
    let mut reports = Vec::new();
    let mut finest = None;
    if bodies.len() != options.levels.len() {
        return None;
    }
    let displacement = body_displacements(options.lever_m);
    for (&factor, all) in options.levels.iter().zip(bodies) {
        // Only what can shade the detectors while each body moves up to a tenth of its lever
        // arm from where this level starts (a level's moves are millimetres; see `seen_in`).
        let shown: Vec<(&ViewGeometry, &ViewPose)> =
            views.iter().map(|v| (v.geometry, &v.pose)).collect();
        let here = [0, 1].map(|b| {
            moved(
                &start[b],
                &centres[b],
                &p.as_slice()[b * PER_BODY..(b + 1) * PER_BODY],
            )
        });
        let culled = [0, 1].map(|b| all[b].seen_in(&here[b], &shown, 0.1 * options.lever_m));
        let level = Level {
            views: views.iter().map(|v| at_level(v, factor)).collect(),
            bodies: &culled,
            start,
            centres,
        };
        if level.views.iter().any(|v| v.region.pixels.is_empty()) {
            return None;
        }
        let pixel = views
            .iter()
            .map(|v| pixel_at_isocentre(v.geometry, factor))
            .fold(0.0, f64::max);
        let steps: Vec<f64> = displacement
            .iter()
            .map(|d| options.difference_step * pixel / d)
            .collect();
        let given = level.given_poses();
        let residuals = |q: &DVector<f64>| {
            let drrs = level.drrs(&level.poses(q.as_slice()), &given);
            lm::Evaluated {
                r: level.residuals(&drrs),
                state: drrs,
            }
        };
        let jacobian = |q: &DVector<f64>, at: &lm::Evaluated<Vec<[Vec<f64>; 2]>>| {
            central_differences(at.r.len(), &steps, |k, h| {
                let mut moved = q.clone();
                moved[k] += h;
                let b = k / PER_BODY;
                level.residuals_with_body(b, &level.poses(moved.as_slice())[b], &at.state, &given)
            })
        };
        let out = lm::minimise(
            p.clone(),
            residuals,
            jacobian,
            &options.limits(&displacement, pixel),
        );
        p = out.p.clone();
        reports.push(LevelReport {
            factor,
            iterations: out.iterations,
            converged: out.converged,
            similarity: level.similarity(&out.at.state),
            residuals: out.at.r.len(),
            views_free: false,
        });
        finest = Some((culled.clone(), out, factor));
    }
    let (culled, out, factor) = finest?;
    let poses = [0, 1].map(|b| {
        moved(
            &start[b],
            &centres[b],
            &p.as_slice()[b * PER_BODY..(b + 1) * PER_BODY],
        )
    });
    let level = Level {
        views: views.iter().map(|v| at_level(v, factor)).collect(),
        bodies: &culled,
        start: poses,
        centres,
    };
    let jt = out.jacobian.transpose();
    let normal = SMatrix::<f64, 12, 12>::from_iterator((&jt * &out.jacobian).iter().copied());
    let normal_inverse = normal
        .try_inverse()
        .unwrap_or_else(|| SMatrix::repeat(f64::INFINITY));
    // First order with the pixels taken as independent. The residuals are mostly model error
    // correlated along the bone's edges; a sandwich with their lag-one correlations
    // (`Region::independent_share`) gives the default scenario a 3.5 deg 95 % bound on an
    // alignment that ends 0.19 deg off (and within 0.3 deg from every start of
    // `tests/registration.rs`): no better calibrated. Left as it is, measured in the README.
    let dof = (out.at.r.len() as f64 - 12.0).max(1.0);
    let covariance = normal_inverse * (lm::cost(&out.at.r) / dof);
    let nominal_gradient = SMatrix::<f64, 12, 1>::from_iterator(
        (&jt * DVector::from_column_slice(&out.at.r))
            .iter()
            .copied(),
    );
    let linear = Linear {
        bodies: culled.clone(),
        at: poses,
        jacobian: out.jacobian,
        normal_inverse,
        nominal_gradient,
        factor,
    };
    let priors: Option<Vec<ViewPrior>> = views.iter().map(|v| v.prior.clone()).collect();
    let (marker_from_body, view_poses, refined_views) = match (options.refine_views, priors) {
        (true, Some(priors)) => {
            let joint = joint::refine(&level, &priors, factor, views, options);
            reports.push(joint.report);
            (
                joint.marker_from_body,
                joint.view_poses,
                joint.refined_views,
            )
        }
        _ => (poses, views.iter().map(|v| v.pose).collect(), Vec::new()),
    };
    Some(Solved {
        marker_from_body,
        centres,
        covariance,
        levels: reports,
        view_poses,
        refined_views,
        linear,
    })
}

impl Solved {
    /// The bodies' poses with the views' coins read otherwise (`views` carry the moved
    /// readings), to first order: the Gauss-Newton step of the fixed-view problem that the
    /// moved views' residuals call for, less the nominal views' own. The joint refinement's
    /// hold of the bone on the views is not counted here: its first-order curvature claims far
    /// more than the cost, profiled over a view's angle, shows (`joint`).
    pub fn with_views_moved(&self, views: &[RegistrationView<'_>]) -> [Isometry3<f64>; 2] {
        let nowhere = Isometry3::<f64>::from_parts(
            Translation3::new(f64::NAN, f64::NAN, f64::NAN),
            UnitQuaternion::identity(),
        );
        let l = &self.linear;
        let mut r = Vec::new();
        for v in views {
            let lv = at_level(v, l.factor);
            let sum = {
                let a = drr(&l.bodies[0], &l.at[0], &lv.geometry, &v.pose);
                let b = drr(&l.bodies[1], &l.at[1], &lv.geometry, &v.pose);
                a.iter().zip(&b).map(|(x, y)| x + y).collect::<Vec<f64>>()
            };
            let mine = lv.region.normalised_gradients(&sum);
            r.extend(mine.iter().zip(&lv.seen).map(|(a, b)| a - b));
        }
        if r.len() != l.jacobian.nrows() {
            // The moved views compare other pixels: no first-order answer.
            return [nowhere; 2];
        }
        let g = l.jacobian.transpose() * DVector::from_column_slice(&r);
        let g = SMatrix::<f64, 12, 1>::from_iterator(g.iter().copied());
        self.moved_by(&(-(l.normal_inverse * (g - l.nominal_gradient))))
    }

    /// The bodies' poses moved by a parameter vector (rad, m) about their centres.
    pub fn moved_by(&self, delta: &Params) -> [Isometry3<f64>; 2] {
        [0, 1].map(|b| {
            moved(
                &self.marker_from_body[b],
                &self.centres[b],
                &delta.as_slice()[b * PER_BODY..(b + 1) * PER_BODY],
            )
        })
    }
}

/// The rotation of each body about its own axis (`axes`: a point and a unit direction each,
/// marker frame) that best matches the views at pyramid level `factor`, searched on `steps`
/// even angles and then a fifth of a step either side of the best, for one body at a time (the
/// other held at its best so far): a start for
/// [`solve`] when nothing else gives the rotation about the axis (a mesh in a CT's frame).
/// The angles, rad, or `None` when the level has no pixel to compare.
pub fn search_twist(
    views: &[RegistrationView<'_>],
    bodies: &[RigidBody; 2],
    start: [Isometry3<f64>; 2],
    axes: [(Point3<f64>, Vector3<f64>); 2],
    factor: u32,
    steps: usize,
) -> Option<[f64; 2]> {
    let levels: Vec<LevelView> = views.iter().map(|v| at_level(v, factor)).collect();
    if levels.iter().any(|v| v.region.pixels.is_empty()) {
        return None;
    }
    let turned = |b: usize, angle: f64| {
        let (point, axis) = axes[b];
        let rotation = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
        let shift = point.coords - rotation * point.coords;
        Isometry3::from_parts(Translation3::from(shift), rotation) * start[b]
    };
    let similarity = |poses: &[Isometry3<f64>; 2]| {
        let level = Level {
            views: levels.clone(),
            bodies,
            start: *poses,
            centres: [Point3::origin(); 2],
        };
        level.similarity(&level.drrs(poses, &level.given_poses()))
    };
    let mut best = [0.0; 2];
    let step = std::f64::consts::TAU / steps as f64;
    for b in 0..2 {
        // Every `step` round the axis, then a fifth of it either side of the best.
        let coarse: Vec<f64> = (0..steps).map(|k| step * k as f64).collect();
        for angles in [coarse, Vec::new()] {
            let angles = if angles.is_empty() {
                (-4..=4)
                    .map(|k| best[b] + step * f64::from(k) / 5.0)
                    .collect()
            } else {
                angles
            };
            let scores: Vec<(f64, f64)> = angles
                .into_par_iter()
                .map(|angle| {
                    let mut poses = [turned(0, best[0]), turned(1, best[1])];
                    poses[b] = turned(b, angle);
                    (angle, similarity(&poses))
                })
                .collect();
            best[b] = scores
                .iter()
                .max_by(|a, c| a.1.total_cmp(&c.1))
                .map_or(best[b], |s| s.0);
        }
    }
    Some(best)
}
