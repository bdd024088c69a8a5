//! Joint intensity-based 2D/3D registration of two rigid bodies in two views: Levenberg-
//! Marquardt on the gradient-correlation residuals of both views, over a resolution pyramid,
//! each body the other's background where they overlap in projection.
//!
//! Parameters: per body a rotation vector (rad) about its centre and a translation (m), both in
//! the marker frame, applied to its pose at the start. Jacobians are central differences of
//! half a pixel (forward differences of any size stall short of the minimum: see
//! `SolverOptions::difference_step`); only the moved body's DRR is recomputed. Convergence: a
//! step below a hundredth of a pixel, a relative decrease of the cost below 1e-4, or no damped
//! step that lowers it. The covariance of the twelve parameters at the solution
//! is `s^2 (J^T J)^-1` with `s^2` the residual variance: first order, with the pixels taken as
//! independent (written here because the residual-vector form, the cached per-body DRRs and the
//! covariance are the whole of the solver; a general crate would take the residuals only as a
//! closure and give back none of the rest).

use nalgebra::{
    DMatrix, DVector, Isometry3, Point3, SMatrix, Translation3, UnitQuaternion, Vector3,
};
use rayon::prelude::*;

use crate::geometry::view::{ViewGeometry, ViewPose};
use crate::image::attenuation::Attenuation;
use crate::register::drr::{RigidBody, coarse_geometry, drr, observed};
use crate::register::similarity::{Masked, Region, gradient_correlation};

/// Parameters per body.
const PER_BODY: usize = 6;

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
    /// Per level, coarse to fine.
    pub levels: Vec<LevelReport>,
    /// The finest level's Jacobian and normal-matrix inverse, for linearised propagation.
    linear: Linear,
}

#[derive(Debug, Clone)]
struct Linear {
    bodies: [RigidBody; 2],
    jacobian: DMatrix<f64>,
    normal_inverse: SMatrix<f64, 12, 12>,
    factor: u32,
}

/// `pose` moved by one body's six parameters about `centre`.
fn moved(pose: &Isometry3<f64>, centre: &Point3<f64>, p: &[f64]) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(p[0], p[1], p[2]));
    let t = Vector3::new(p[3], p[4], p[5]);
    let shift = centre.coords + t - rotation * centre.coords;
    Isometry3::from_parts(Translation3::from(shift), rotation) * pose
}

/// A view at a pyramid level: its coarse geometry, its pose, the compared region and the
/// image's normalised gradients there.
fn at_level(v: &RegistrationView<'_>, factor: u32) -> (ViewGeometry, ViewPose, Region, Vec<f64>) {
    let g = coarse_geometry(v.geometry, factor);
    let region = Region::new(
        g.width_px as usize,
        g.height_px as usize,
        factor,
        &v.attenuation.field,
        &v.masked,
    );
    let seen = region.normalised_gradients(&observed(v.attenuation, factor));
    (g, v.pose, region, seen)
}

/// One level's fixed data.
struct Level<'a> {
    views: Vec<(ViewGeometry, ViewPose, Region, Vec<f64>)>,
    /// The bodies as meshed for this level.
    bodies: &'a [RigidBody; 2],
    start: [Isometry3<f64>; 2],
    centres: [Point3<f64>; 2],
}

impl Level<'_> {
    fn poses(&self, p: &Params) -> [Isometry3<f64>; 2] {
        [0, 1].map(|b| {
            moved(
                &self.start[b],
                &self.centres[b],
                &p.as_slice()[b * PER_BODY..(b + 1) * PER_BODY],
            )
        })
    }

    /// Each view's DRR of each body.
    fn drrs(&self, poses: &[Isometry3<f64>; 2]) -> Vec<[Vec<f64>; 2]> {
        self.views
            .iter()
            .map(|(g, pose, _, _)| [0, 1].map(|b| drr(&self.bodies[b], &poses[b], g, pose)))
            .collect()
    }

    fn residuals(&self, drrs: &[[Vec<f64>; 2]]) -> Vec<f64> {
        let mut out = Vec::new();
        for ((_, _, region, seen), d) in self.views.iter().zip(drrs) {
            let sum: Vec<f64> = d[0].iter().zip(&d[1]).map(|(a, b)| a + b).collect();
            let g = region.normalised_gradients(&sum);
            out.extend(g.iter().zip(seen).map(|(a, b)| a - b));
        }
        out
    }

    fn similarity(&self, drrs: &[[Vec<f64>; 2]]) -> f64 {
        let mut total = 0.0;
        for ((_, _, region, seen), d) in self.views.iter().zip(drrs) {
            let sum: Vec<f64> = d[0].iter().zip(&d[1]).map(|(a, b)| a + b).collect();
            total += gradient_correlation(&region.normalised_gradients(&sum), seen);
        }
        total / self.views.len() as f64
    }

    /// The central-difference Jacobian at `p` (where the DRRs are `base`), each body's
    /// columns from its own DRR alone, the columns in parallel.
    fn jacobian(
        &self,
        p: &Params,
        base: &[[Vec<f64>; 2]],
        r0: &[f64],
        steps: &Params,
    ) -> DMatrix<f64> {
        let mut jac = DMatrix::zeros(r0.len(), 12);
        let at = |k: usize, h: f64| {
            let b = k / PER_BODY;
            let mut q = *p;
            q[k] += h;
            let pose = self.poses(&q)[b];
            let drrs: Vec<[Vec<f64>; 2]> = self
                .views
                .iter()
                .zip(base)
                .map(|((g, view, _, _), d)| {
                    let mine = drr(&self.bodies[b], &pose, g, view);
                    if b == 0 {
                        [mine, d[1].clone()]
                    } else {
                        [d[0].clone(), mine]
                    }
                })
                .collect();
            self.residuals(&drrs)
        };
        let columns: Vec<Vec<f64>> = (0..12)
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
        for (k, column) in columns.iter().enumerate() {
            jac.set_column(k, &DVector::from_column_slice(column));
        }
        jac
    }
}

fn cost(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// The level's pixel at the isocentre, m.
fn pixel_at_isocentre(geometry: &ViewGeometry, factor: u32) -> f64 {
    geometry.pitch_m() * f64::from(factor) / geometry.magnification()
}

/// Register both bodies in both views from their poses `start` (marker frame), turning each
/// about `centres`; `bodies` holds the bodies meshed for each of `options.levels` (a mesh much
/// finer than a level's pixel adds triangles, not information). `None` when a level has no
/// pixel to compare or no bodies.
pub fn solve(
    views: &[RegistrationView<'_>],
    bodies: &[[RigidBody; 2]],
    start: [Isometry3<f64>; 2],
    centres: [Point3<f64>; 2],
    options: &SolverOptions,
) -> Option<Solved> {
    let mut p = Params::zeros();
    let mut reports = Vec::new();
    let mut linear = None;
    if bodies.len() != options.levels.len() {
        return None;
    }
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
        let bodies = &culled;
        let level = Level {
            views: views.iter().map(|v| at_level(v, factor)).collect(),
            bodies,
            start,
            centres,
        };
        if level.views.iter().any(|v| v.2.pixels.is_empty()) {
            return None;
        }
        let pixel = views
            .iter()
            .map(|v| pixel_at_isocentre(v.geometry, factor))
            .fold(0.0, f64::max);
        let fs = options.difference_step;
        let steps = Params::from_fn(|k, _| {
            if k % PER_BODY < 3 {
                fs * pixel / options.lever_m
            } else {
                fs * pixel
            }
        });
        let mut drrs = level.drrs(&level.poses(&p));
        let mut r = level.residuals(&drrs);
        let mut lambda = None;
        let (mut iterations, mut converged) = (0, false);
        let mut jac = level.jacobian(&p, &drrs, &r, &steps);
        while iterations < options.max_iterations {
            iterations += 1;
            let jt = jac.transpose();
            let normal = SMatrix::<f64, 12, 12>::from_iterator((&jt * &jac).iter().copied());
            let gradient = SMatrix::<f64, 12, 1>::from_iterator(
                (&jt * DVector::from_column_slice(&r)).iter().copied(),
            );
            let diagonal = normal.diagonal().map(|v| v.max(1e-300));
            let mut lam = lambda.unwrap_or(1e-3);
            let base = cost(&r);
            let mut accepted = None;
            for _ in 0..12 {
                let damped = normal + SMatrix::<f64, 12, 12>::from_diagonal(&(diagonal * lam));
                let Some(delta) = damped.cholesky().map(|c| c.solve(&(-gradient))) else {
                    lam *= 10.0;
                    continue;
                };
                let q = p + delta;
                let d = level.drrs(&level.poses(&q));
                let rq = level.residuals(&d);
                if cost(&rq) < base {
                    accepted = Some((q, d, rq, delta));
                    lam = (lam / 3.0).max(1e-9);
                    break;
                }
                lam *= 4.0;
            }
            lambda = Some(lam);
            let Some((q, d, rq, delta)) = accepted else {
                converged = true; // no step lowers the cost: a minimum at this level
                break;
            };
            p = q;
            drrs = d;
            r = rq;
            let largest = (0..12)
                .map(|k| {
                    if k % PER_BODY < 3 {
                        delta[k].abs() * options.lever_m
                    } else {
                        delta[k].abs()
                    }
                })
                .fold(0.0, f64::max);
            jac = level.jacobian(&p, &drrs, &r, &steps);
            if largest < options.step_tolerance * pixel
                || base - cost(&r) < options.cost_tolerance * base
            {
                converged = true;
                break;
            }
        }
        reports.push(LevelReport {
            factor,
            iterations,
            converged,
            similarity: level.similarity(&drrs),
            residuals: r.len(),
        });
        let jt = jac.transpose();
        let normal = SMatrix::<f64, 12, 12>::from_iterator((&jt * &jac).iter().copied());
        let normal_inverse = normal
            .try_inverse()
            .unwrap_or_else(|| SMatrix::repeat(f64::INFINITY));
        let dof = (r.len() as f64 - 12.0).max(1.0);
        let s2 = cost(&r) / dof;
        linear = Some((
            Linear {
                bodies: bodies.clone(),
                jacobian: jac,
                normal_inverse,
                factor,
            },
            normal_inverse * s2,
        ));
    }
    let (linear, covariance) = linear?;
    let level_poses = [0, 1].map(|b| {
        moved(
            &start[b],
            &centres[b],
            &p.as_slice()[b * PER_BODY..(b + 1) * PER_BODY],
        )
    });
    Some(Solved {
        marker_from_body: level_poses,
        centres,
        covariance,
        levels: reports,
        linear,
    })
}

impl Solved {
    /// The bodies' poses with the views moved (their poses as `views` now give them), to first
    /// order: one Gauss-Newton step from the solution with its Jacobian.
    pub fn with_views_moved(&self, views: &[RegistrationView<'_>]) -> [Isometry3<f64>; 2] {
        let factor = self.linear.factor;
        let bodies = &self.linear.bodies;
        let mut r = Vec::new();
        for v in views {
            let (g, _, region, seen) = at_level(v, factor);
            let sum = {
                let a = drr(&bodies[0], &self.marker_from_body[0], &g, &v.pose);
                let b = drr(&bodies[1], &self.marker_from_body[1], &g, &v.pose);
                a.iter().zip(&b).map(|(x, y)| x + y).collect::<Vec<f64>>()
            };
            let mine = region.normalised_gradients(&sum);
            r.extend(mine.iter().zip(&seen).map(|(a, b)| a - b));
        }
        if r.len() != self.linear.jacobian.nrows() {
            // The moved views compare other pixels: no first-order answer.
            let nowhere = Isometry3::<f64>::from_parts(
                Translation3::new(f64::NAN, f64::NAN, f64::NAN),
                UnitQuaternion::identity(),
            );
            return [nowhere; 2];
        }
        let g = self.linear.jacobian.transpose() * DVector::from_column_slice(&r);
        let g = SMatrix::<f64, 12, 1>::from_iterator(g.iter().copied());
        let delta = -(self.linear.normal_inverse * g);
        [0, 1].map(|b| {
            moved(
                &self.marker_from_body[b],
                &self.centres[b],
                &delta.as_slice()[b * PER_BODY..(b + 1) * PER_BODY],
            )
        })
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
    let levels: Vec<(ViewGeometry, ViewPose, Region, Vec<f64>)> =
        views.iter().map(|v| at_level(v, factor)).collect();
    if levels.iter().any(|v| v.2.pixels.is_empty()) {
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
        level.similarity(&level.drrs(poses))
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
