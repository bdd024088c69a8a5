//! Shared fixtures of the twin's tests: the built-in robot and an anatomy without loads.
#![allow(dead_code, clippy::unwrap_used)]

use std::sync::Arc;

use nalgebra::Vector3;
use robot_model::RobotModel;
use sim::{Anatomy, AnatomySpec};

/// The built-in Robossis robot.
pub fn robot() -> Arc<RobotModel> {
    Arc::new(RobotModel::robossis().unwrap())
}

/// No muscles, no gravity: the only loads are the ones a test puts on.
pub fn relaxed_weightless() -> Arc<Anatomy> {
    let mut spec = AnatomySpec::default();
    spec.muscles.total_pretension_n = 0.0;
    spec.muscles.total_stiffness_n_per_m = 0.0;
    spec.muscles.total_damping_n_s_per_m = 0.0;
    spec.gravity_in_base = Vector3::zeros();
    Arc::new(Anatomy::new(&spec).unwrap())
}

/// The actuated joints' values at the robot's home pose.
pub fn home_setpoints() -> [f64; 6] {
    let robot = robot();
    robot
        .inverse_kinematics(&robot.base_from_ring_home)
        .unwrap()
        .joints
        .actuated()
}

/// The twin's options for each formulation of the arms, each at its own default solver
/// settings: impulse joints, then multibodies.
pub fn each_formulation() -> [sim::TwinOptions; 2] {
    [sim::ArmFormulation::Impulse, sim::ArmFormulation::Multibody]
        .map(|arms| sim::TwinOptions::of_arms(arms, false))
}
