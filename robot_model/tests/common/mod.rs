//! Helpers shared by the robot_model integration tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use robot_model::RobotModel;

/// The shipped robot.
pub fn model() -> RobotModel {
    RobotModel::robossis().expect("the shipped URDF compiles")
}

/// Home moved by a translation (m) and a rotation vector (rad) about the ring's origin.
pub fn pose_from_home(model: &RobotModel, t: [f64; 3], r: [f64; 3]) -> Isometry3<f64> {
    let home = model.base_from_ring_home;
    Isometry3::from_parts(
        Translation3::from(home.translation.vector + Vector3::from(t)),
        UnitQuaternion::from_scaled_axis(Vector3::from(r)) * home.rotation,
    )
}

/// Translation (m) and rotation (rad) between two poses.
pub fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.translation.vector.norm(), d.rotation.angle())
}
