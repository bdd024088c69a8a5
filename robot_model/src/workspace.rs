//! Workspace sampling: how far the moving ring can translate along and rotate about each base
//! axis from home while staying reachable, inside every limit and well-conditioned.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::model::RobotModel;

/// What counts as a usable pose, and how finely to search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WorkspaceOptions {
    /// A pose with a lower inverse condition number is not usable.
    pub min_inverse_condition: f64,
    /// March step for translations, m.
    pub translation_step_m: f64,
    /// March step for rotations, rad.
    pub rotation_step_rad: f64,
    /// Largest translation searched, m.
    pub max_translation_m: f64,
    /// Largest rotation searched, rad.
    pub max_rotation_rad: f64,
}

impl Default for WorkspaceOptions {
    fn default() -> Self {
        Self {
            min_inverse_condition: 0.01,
            translation_step_m: 1e-3,
            rotation_step_rad: 0.5_f64.to_radians(),
            max_translation_m: 0.5,
            max_rotation_rad: std::f64::consts::PI,
        }
    }
}

/// Extents of the workspace from home, along one axis: `[negative, positive]` (the first is
/// at most zero). Translations in m, rotations in rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WorkspaceExtents {
    /// Translation of the moving ring along base x, y, z, m.
    pub translation_m: [[f64; 2]; 3],
    /// Rotation of the moving ring about base x, y, z through its home origin, rad.
    pub rotation_rad: [[f64; 2]; 3],
}

impl RobotModel {
    /// Whether `base_from_ring` is reachable, inside every joint limit, and conditioned at
    /// least as well as `min_inverse_condition`.
    pub fn is_usable_pose(
        &self,
        base_from_ring: &Isometry3<f64>,
        min_inverse_condition: f64,
    ) -> bool {
        match self.inverse_kinematics(base_from_ring) {
            Ok(ik) => {
                self.within_limits(&ik.joints)
                    && self.inverse_condition(&ik) >= min_inverse_condition
            }
            Err(_) => false,
        }
    }

    /// Workspace extents from home along and about each base axis. Each extent is the first
    /// usable-to-unusable crossing found by marching outward, refined by bisection to 1e-9 of
    /// the step.
    pub fn workspace_extents(&self, options: &WorkspaceOptions) -> WorkspaceExtents {
        let home = self.base_from_ring_home;
        let translate = |axis: usize, s: f64| {
            let mut offset = Vector3::zeros();
            offset[axis] = s;
            Isometry3::from_parts(
                Translation3::from(home.translation.vector + offset),
                home.rotation,
            )
        };
        let rotate = |axis: usize, s: f64| {
            let mut rotation_vector = Vector3::zeros();
            rotation_vector[axis] = s;
            Isometry3::from_parts(
                home.translation,
                UnitQuaternion::from_scaled_axis(rotation_vector) * home.rotation,
            )
        };
        let extent = |pose_at: &dyn Fn(f64) -> Isometry3<f64>, step: f64, max: f64, sign: f64| {
            let usable =
                |s: f64| self.is_usable_pose(&pose_at(sign * s), options.min_inverse_condition);
            if !usable(0.0) {
                return 0.0;
            }
            let mut inside = 0.0;
            while inside + step <= max && usable(inside + step) {
                inside += step;
            }
            if inside + step > max {
                return sign * inside;
            }
            let mut outside = inside + step;
            while outside - inside > 1e-9 * step {
                let mid = 0.5 * (inside + outside);
                if usable(mid) {
                    inside = mid;
                } else {
                    outside = mid;
                }
            }
            sign * inside
        };
        let mut out = WorkspaceExtents {
            translation_m: [[0.0; 2]; 3],
            rotation_rad: [[0.0; 2]; 3],
        };
        for axis in 0..3 {
            for (k, sign) in [-1.0, 1.0].into_iter().enumerate() {
                out.translation_m[axis][k] = extent(
                    &|s| translate(axis, s),
                    options.translation_step_m,
                    options.max_translation_m,
                    sign,
                );
                out.rotation_rad[axis][k] = extent(
                    &|s| rotate(axis, s),
                    options.rotation_step_rad,
                    options.max_rotation_rad,
                    sign,
                );
            }
        }
        out
    }
}
