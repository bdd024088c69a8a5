//! Inverse kinematics in closed form: moving-ring pose -> every joint value of the three arms.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::error::KinematicsError;
use crate::model::{ACTUATOR_COUNT, ARM_COUNT, ArmModel, RobotModel};

/// Smallest arm length, m, below which the arm's direction is undefined.
const MIN_ARM_LENGTH_M: f64 = 1e-9;

/// Joint values of one arm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ArmJoints {
    /// Swing (first revolute, actuated), rad.
    pub swing_rad: f64,
    /// Tilt (second revolute, passive), rad.
    pub tilt_rad: f64,
    /// Extension of the prismatic joint from its zero (the URDF joint value), m.
    pub extend_m: f64,
    /// Arm length, universal centre to ball centre, m (`extend_m` plus the length at zero).
    pub length_m: f64,
    /// Ball-joint rotation: `ball_rod_side_from_ball_ring_side`, identity at home.
    pub ball: UnitQuaternion<f64>,
    /// Angle between the rod's and the socket's cone axes, rad.
    pub cone_rad: f64,
}

/// Every joint value of the robot at one pose (part of the per-step state).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct JointState {
    /// Per arm, in model order.
    pub arms: [ArmJoints; ARM_COUNT],
}

impl JointState {
    /// The six actuated joint values in actuator order (swing rad, extend m, per arm).
    pub fn actuated(&self) -> [f64; ACTUATOR_COUNT] {
        let a = &self.arms;
        [
            a[0].swing_rad,
            a[0].extend_m,
            a[1].swing_rad,
            a[1].extend_m,
            a[2].swing_rad,
            a[2].extend_m,
        ]
    }
}

/// Geometry of one arm at a pose, in the base frame: what the Jacobian and statics need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmGeometry {
    /// Universal-joint centre, m.
    pub p_universal_in_base: Point3<f64>,
    /// Ball centre, m.
    pub p_ball_in_base: Point3<f64>,
    /// Unit direction from the universal centre to the ball centre.
    pub direction_in_base: Vector3<f64>,
    /// Swing axis (fixed in the base), unit.
    pub swing_axis_in_base: Vector3<f64>,
    /// Tilt axis as swung, unit.
    pub tilt_axis_in_base: Vector3<f64>,
    /// `swing_axis × arm axis at zero swing`, fixed in the base, unit.
    pub swing_normal_in_base: Vector3<f64>,
    /// Arm direction at zero swing and tilt, fixed in the base, unit.
    pub arm_axis_in_base: Vector3<f64>,
}

/// The result of inverse kinematics at one pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// The pose it was solved for, `base_from_ring`.
    pub base_from_ring: Isometry3<f64>,
    /// All joint values.
    pub joints: JointState,
    /// Arm geometry for the Jacobian and statics.
    pub arms: [ArmGeometry; ARM_COUNT],
}

impl RobotModel {
    /// Closed-form inverse kinematics: the joint values that put the moving ring at
    /// `base_from_ring`. Limits are not applied here (see [`RobotModel::limit_violations`]).
    pub fn inverse_kinematics(
        &self,
        base_from_ring: &Isometry3<f64>,
    ) -> Result<IkSolution, KinematicsError> {
        let finite = base_from_ring
            .translation
            .vector
            .iter()
            .all(|v| v.is_finite())
            && base_from_ring.rotation.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(KinematicsError::NonFinite {
                what: "moving-ring pose",
            });
        }
        let mut joints = [None; ARM_COUNT];
        let mut arms = [None; ARM_COUNT];
        for (index, arm) in self.arms.iter().enumerate() {
            let (j, g) = arm_ik(index + 1, arm, base_from_ring)?;
            joints[index] = Some(j);
            arms[index] = Some(g);
        }
        match (joints, arms) {
            ([Some(j0), Some(j1), Some(j2)], [Some(g0), Some(g1), Some(g2)]) => Ok(IkSolution {
                base_from_ring: *base_from_ring,
                joints: JointState { arms: [j0, j1, j2] },
                arms: [g0, g1, g2],
            }),
            _ => Err(KinematicsError::DegenerateArm {
                arm: 0,
                reason: "internal: an arm was not solved".into(),
            }),
        }
    }

    /// Poses of each arm's links (`base_from_cardan`, `base_from_cylinder`, `base_from_rod`)
    /// for the given joint values: for drawing and for building the physics twin.
    pub fn arm_link_poses(&self, joints: &JointState) -> [[Isometry3<f64>; 3]; ARM_COUNT] {
        std::array::from_fn(|i| {
            let arm = &self.arms[i];
            let j = &joints.arms[i];
            let base_from_cardan = arm.swing.parent_from_child(j.swing_rad);
            let base_from_cylinder = base_from_cardan * arm.tilt.parent_from_child(j.tilt_rad);
            let base_from_rod = base_from_cylinder * arm.extend.parent_from_child(j.extend_m);
            [base_from_cardan, base_from_cylinder, base_from_rod]
        })
    }
}

fn arm_ik(
    arm_number: usize,
    arm: &ArmModel,
    base_from_ring: &Isometry3<f64>,
) -> Result<(ArmJoints, ArmGeometry), KinematicsError> {
    let p_ball_in_base = base_from_ring * arm.p_ball_in_ring;
    let span = p_ball_in_base - arm.p_universal_in_base;
    let length = span.norm();
    if length < MIN_ARM_LENGTH_M {
        return Err(KinematicsError::DegenerateArm {
            arm: arm_number,
            reason: format!(
                "the ball centre coincides with the universal joint ({length:.3e} m apart)"
            ),
        });
    }
    let direction_in_base = span / length;
    let n = arm.base_from_universal.inverse() * direction_in_base;
    let sin_tilt = arm.tilt_sign * n.dot(&arm.swing_axis_in_universal);
    let along = n.dot(&arm.arm_axis_in_universal);
    let across = n.dot(&arm.swing_normal_in_universal);
    // cos(tilt) = hypot(along, across); at zero the swing angle is undefined.
    if along.hypot(across) < 1e-9 {
        return Err(KinematicsError::DegenerateArm {
            arm: arm_number,
            reason: "the arm lies along its swing axis (tilt of 90 deg): swing is undefined".into(),
        });
    }
    let tilt_rad = sin_tilt.clamp(-1.0, 1.0).asin();
    let swing_rad = across.atan2(along);
    let extend_m = length - arm.length_at_zero_extension_m;

    let base_from_cardan = arm.swing.parent_from_child(swing_rad);
    let base_from_cylinder = base_from_cardan * arm.tilt.parent_from_child(tilt_rad);
    let base_from_rod = base_from_cylinder * arm.extend.parent_from_child(extend_m);
    let rod_side = (base_from_rod * arm.ball.rod_from_ball).rotation;
    let ring_side = (base_from_ring * arm.ball.ring_from_ball).rotation;
    let ball = rod_side.inverse() * ring_side;
    let cone_rad = rod_side
        .transform_vector(&Vector3::z())
        .dot(&ring_side.transform_vector(&Vector3::z()))
        .clamp(-1.0, 1.0)
        .acos();
    let joints = ArmJoints {
        swing_rad,
        tilt_rad,
        extend_m,
        length_m: length,
        ball,
        cone_rad,
    };
    let geometry = ArmGeometry {
        p_universal_in_base: arm.p_universal_in_base,
        p_ball_in_base,
        direction_in_base,
        swing_axis_in_base: arm.base_from_universal * arm.swing_axis_in_universal,
        tilt_axis_in_base: base_from_cylinder.rotation * arm.tilt.axis.into_inner(),
        swing_normal_in_base: arm.base_from_universal * arm.swing_normal_in_universal,
        arm_axis_in_base: arm.base_from_universal * arm.arm_axis_in_universal,
    };
    Ok((joints, geometry))
}
