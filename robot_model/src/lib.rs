//! The Robossis 3-RRPS robot: URDF loading into an immutable [`RobotModel`], closed-form inverse
//! kinematics, Newton forward kinematics, the Jacobian and conditioning, statics, joint limits
//! and workspace extents.
//!
//! Frames and units (DESIGN §4): SI throughout (m, rad, N, N·m). The base frame is the fixed
//! ring's: origin at its centre, z along the femur pointing distally, x towards the rings'
//! open side. Poses are `base_from_ring` (the moving ring's frame in the base frame).

mod actuator;
mod arm_weight;
mod error;
mod fk;
mod ik;
mod jacobian;
mod limits;
mod load;
mod model;
mod overrides;
mod statics;
mod workspace;

pub use actuator::{ActuatorId, ActuatorKind};
pub use error::{KinematicsError, ModelError};
pub use fk::{FkOptions, apply_twist};
pub use ik::{ArmGeometry, ArmJoints, IkSolution, JointState};
pub use jacobian::Vector6f;
pub use limits::LimitViolation;
pub use model::{
    ACTUATOR_COUNT, ARM_COUNT, ArmLinks, ArmModel, BallClosure, Inertial, JointKind, JointSpec,
    RobotModel, Visual, VisualShape,
};
pub use overrides::RobotOverrides;
pub use statics::{ArmReactions, Statics};
pub use workspace::{WorkspaceExtents, WorkspaceOptions};

/// The shipped Robossis URDF, compiled into the library so that no file is needed at run time.
pub const ROBOSSIS_URDF: &str = include_str!("../../urdf/robossis.urdf");

impl RobotModel {
    /// The shipped default robot (`urdf/robossis.urdf`).
    pub fn robossis() -> Result<Self, ModelError> {
        Self::from_urdf_str(ROBOSSIS_URDF)
    }
}
