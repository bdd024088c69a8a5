//! The inverse Jacobian (moving-ring twist -> actuated joint rates) and the conditioning measure.

use nalgebra::{Matrix6, Vector3, Vector6};

use crate::ik::IkSolution;
use crate::model::RobotModel;

/// A moving-ring twist or a ring wrench as one 6-vector: linear part first, then angular.
///
/// Twist: velocity of the ring's origin (m/s) and angular velocity (rad/s), base frame.
/// Wrench: force (N) and moment about the ring's origin (N·m), base frame.
pub type Vector6f = Vector6<f64>;

impl RobotModel {
    /// The 6 x 6 matrix `J` with `q_dot = J * twist`: actuated joint rates (actuator order:
    /// swing rad/s, extend m/s, per arm) from the moving ring's twist (velocity of its origin,
    /// angular velocity; base frame). Differentiates the closed-form inverse kinematics.
    pub fn jacobian(&self, ik: &IkSolution) -> Matrix6<f64> {
        let p_ring = ik.base_from_ring.translation.vector;
        let mut jac = Matrix6::zeros();
        for (i, g) in ik.arms.iter().enumerate() {
            let r = g.p_ball_in_base.coords - p_ring;
            let n = g.direction_in_base;
            let length = ik.joints.arms[i].length_m;
            // swing = atan2(n . w, n . a3); its rate is g_swing . (ball velocity), and
            // g_swing is already perpendicular to n, so the (I - n n^T) projection drops out.
            let along = n.dot(&g.arm_axis_in_base);
            let across = n.dot(&g.swing_normal_in_base);
            let g_swing = (g.swing_normal_in_base * along - g.arm_axis_in_base * across)
                / (length * (along * along + across * across));
            set_row(&mut jac, 2 * i, &g_swing, &r);
            set_row(&mut jac, 2 * i + 1, &n, &r);
        }
        jac
    }

    /// The Jacobian made dimensionless with the model's characteristic length `L`: angular
    /// rates are scaled to `L * omega` and swing rates to `L * swing_rate`.
    pub fn homogeneous_jacobian(&self, ik: &IkSolution) -> Matrix6<f64> {
        let length = self.characteristic_length_m;
        let mut jac = self.jacobian(ik);
        for id in crate::ActuatorId::ALL {
            let row = id.index();
            let row_scale = match id.kind {
                crate::ActuatorKind::Swing => length,
                crate::ActuatorKind::Extend => 1.0,
            };
            for col in 0..6 {
                let col_scale = if col >= 3 { 1.0 / length } else { 1.0 };
                jac[(row, col)] *= row_scale * col_scale;
            }
        }
        jac
    }

    /// Inverse condition number (smallest over largest singular value) of the homogeneous
    /// Jacobian: 1 is isotropic, 0 singular.
    pub fn inverse_condition(&self, ik: &IkSolution) -> f64 {
        let sv = self.homogeneous_jacobian(ik).singular_values();
        let max = sv.max();
        if max > 0.0 && max.is_finite() {
            sv.min() / max
        } else {
            0.0
        }
    }
}

/// Row for a joint whose rate is `g . v_ball`, with `v_ball = v + omega x r`:
/// `g . v + (r x g) . omega`.
fn set_row(jac: &mut Matrix6<f64>, row: usize, g: &Vector3<f64>, r: &Vector3<f64>) {
    let m = r.cross(g);
    for k in 0..3 {
        jac[(row, k)] = g[k];
        jac[(row, k + 3)] = m[k];
    }
}
