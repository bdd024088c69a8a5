//! The arms' own weight as an equivalent load on the moving ring, so that the statics (which
//! take the arms as massless) can include it: by virtual work, the arm joints' generalized
//! gravity forces carried to the ring through each arm's ball.

use nalgebra::{Matrix3, Vector3};

use crate::error::KinematicsError;
use crate::ik::IkSolution;
use crate::jacobian::Vector6f;
use crate::model::{JointKind, RobotModel};

impl RobotModel {
    /// [`RobotModel::statics`] under `load` (force N, moment about the ring origin N·m, base
    /// frame) plus the arms' own weight under `gravity_m_per_s2` (base frame).
    pub fn statics_with_arm_weight(
        &self,
        ik: &IkSolution,
        load: &Vector6f,
        gravity_m_per_s2: &Vector3<f64>,
    ) -> Result<crate::statics::Statics, KinematicsError> {
        let arms = self.arm_weight_wrench(ik, gravity_m_per_s2)?;
        self.statics(ik, &(load + arms))
    }

    /// The wrench on the moving ring (force N, moment about the ring origin N·m, base frame)
    /// that does the same virtual work as gravity `gravity_m_per_s2` (base frame) on every arm
    /// link at `ik`: `statics(ik, load + this)` is then the statics with the arms' weight.
    ///
    /// For each arm, with q its swing, tilt and extend values and b its ball centre: the
    /// generalized gravity force is `Q_j = sum_k m_k g . dc_k/dq_j`, the ball moves as
    /// `db = J_arm dq` and, being fixed in the ring, as `db = dp + dw x (b - p_ring)`; so the
    /// arm loads the ring with `lambda = J_arm^-T Q` at b.
    pub fn arm_weight_wrench(
        &self,
        ik: &IkSolution,
        gravity_m_per_s2: &Vector3<f64>,
    ) -> Result<Vector6f, KinematicsError> {
        let p_ring = ik.base_from_ring.translation.vector;
        let mut wrench = Vector6f::zeros();
        for (i, arm) in self.arms.iter().enumerate() {
            let j = &ik.joints.arms[i];
            let specs = [&arm.swing, &arm.tilt, &arm.extend];
            let values = [j.swing_rad, j.tilt_rad, j.extend_m];
            // Each joint's origin and axis in the base frame, and each link's pose.
            let mut parent = nalgebra::Isometry3::identity();
            let mut joints = [(JointKind::Revolute, Vector3::zeros(), Vector3::zeros()); 3];
            let mut links = [nalgebra::Isometry3::identity(); 3];
            for (k, (spec, q)) in specs.iter().zip(values).enumerate() {
                let frame = parent * spec.parent_from_joint;
                joints[k] = (
                    spec.kind,
                    frame.translation.vector,
                    frame.rotation * spec.axis.into_inner(),
                );
                parent *= spec.parent_from_child(q);
                links[k] = parent;
            }
            let moves = |k_joint: usize, point: &Vector3<f64>| {
                let (kind, origin, axis) = joints[k_joint];
                match kind {
                    JointKind::Revolute => axis.cross(&(point - origin)),
                    JointKind::Prismatic => axis,
                }
            };
            let mut q_force = Vector3::zeros();
            for (k, (link, inertial)) in links.iter().zip(&arm.links.inertials).enumerate() {
                let c = (link * inertial.p_com_in_link).coords;
                let weight = gravity_m_per_s2 * inertial.mass_kg;
                for jn in 0..=k {
                    q_force[jn] += weight.dot(&moves(jn, &c));
                }
            }
            let b = (links[2] * arm.ball.rod_from_ball).translation.vector;
            let j_arm = Matrix3::from_columns(&[moves(0, &b), moves(1, &b), moves(2, &b)]);
            let lambda = j_arm.transpose().lu().solve(&q_force).ok_or_else(|| {
                KinematicsError::SingularSystem {
                    what: "an arm's weight (the arm's own Jacobian)",
                    inverse_condition: self.inverse_condition(ik),
                }
            })?;
            let moment = (b - p_ring).cross(&lambda);
            wrench += Vector6f::new(lambda.x, lambda.y, lambda.z, moment.x, moment.y, moment.z);
        }
        Ok(wrench)
    }
}
