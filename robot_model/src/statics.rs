//! Statics: the actuator efforts and joint reactions that hold a wrench on the moving ring.
//!
//! The arms are taken as massless. Each arm meets the ring at a ball joint, so it pushes on the
//! ring with a pure force; the passive tilt joint carries no moment about its axis, so that
//! force lies in the plane of the arm direction `n` and the tilt axis `t`:
//! `F = f n + g t`. Ring equilibrium gives six equations in the six unknowns `(f, g)`; the
//! actuator force is `f` and the swing torque `length * (n x F) . swing_axis`.

use nalgebra::{Matrix6, Vector3};
use serde::Serialize;

use crate::error::KinematicsError;
use crate::ik::IkSolution;
use crate::jacobian::Vector6f;
use crate::model::{ACTUATOR_COUNT, ARM_COUNT, RobotModel};

/// Forces in one arm's joints, base frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ArmReactions {
    /// Force the arm's ball joint exerts on the moving ring, N.
    pub ball_force_n: Vector3<f64>,
    /// Force the fixed ring exerts on the arm through the universal joint, N.
    pub universal_force_n: Vector3<f64>,
    /// Moment about the universal centre the fixed ring exerts on the arm, N·m
    /// (the swing torque along the swing axis plus the cross-piece's constraint moment).
    pub universal_moment_nm: Vector3<f64>,
    /// Constraint part of that moment, along `swing_axis x tilt_axis`, N·m.
    pub universal_constraint_moment_nm: f64,
}

/// Actuator efforts and joint reactions at one pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Statics {
    /// Actuator order: swing torque N·m (positive drives the swing angle up), extend force N
    /// (positive pushes the ring away), per arm.
    pub actuator_efforts: [f64; ACTUATOR_COUNT],
    /// Per arm.
    pub arms: [ArmReactions; ARM_COUNT],
}

impl RobotModel {
    /// The actuator efforts and joint reactions that hold the moving ring still against an
    /// external wrench `load` (force N and moment N·m about the ring's origin, base frame) acting
    /// on it, such as the muscles' pull. In equilibrium `J^T * efforts + load = 0`.
    pub fn statics(&self, ik: &IkSolution, load: &Vector6f) -> Result<Statics, KinematicsError> {
        let p_ring = ik.base_from_ring.translation.vector;
        let mut basis = Matrix6::zeros();
        for (i, g) in ik.arms.iter().enumerate() {
            let r = g.p_ball_in_base.coords - p_ring;
            for (k, u) in [g.direction_in_base, g.tilt_axis_in_base]
                .iter()
                .enumerate()
            {
                let m = r.cross(u);
                for row in 0..3 {
                    basis[(row, 2 * i + k)] = u[row];
                    basis[(row + 3, 2 * i + k)] = m[row];
                }
            }
        }
        let singular = || KinematicsError::SingularSystem {
            what: "the statics",
            inverse_condition: self.inverse_condition(ik),
        };
        let unknowns = basis.lu().solve(&(-load)).ok_or_else(singular)?;
        if unknowns.iter().any(|v| !v.is_finite()) {
            return Err(singular());
        }
        let mut actuator_efforts = [0.0; ACTUATOR_COUNT];
        let arms = std::array::from_fn(|i| {
            let g = &ik.arms[i];
            let n = g.direction_in_base;
            let force = n * unknowns[2 * i] + g.tilt_axis_in_base * unknowns[2 * i + 1];
            let moment = (n * ik.joints.arms[i].length_m).cross(&force);
            let swing_torque = moment.dot(&g.swing_axis_in_base);
            let cross_axis = g.swing_axis_in_base.cross(&g.tilt_axis_in_base);
            actuator_efforts[2 * i] = swing_torque;
            actuator_efforts[2 * i + 1] = unknowns[2 * i];
            ArmReactions {
                ball_force_n: force,
                universal_force_n: force,
                universal_moment_nm: moment,
                universal_constraint_moment_nm: moment.dot(&cross_axis),
            }
        });
        Ok(Statics {
            actuator_efforts,
            arms,
        })
    }
}
