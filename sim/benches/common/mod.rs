//! What the twin benchmarks share: the hold under a known wrench checked against the statics,
//! and the plan of a reduction from the true poses.
#![allow(dead_code)]

use std::sync::Arc;

use nalgebra::{Isometry3, Vector3, Vector6};
use robot_model::RobotModel;
use sim::{
    ActuatorTrajectory, Anatomy, AnatomySpec, CheckOptions, CheckWorkspace, Plan, PlanInput,
    PlanOptions, Twin, TwinOptions, check_plan,
};

/// The twin's worst actuator-effort error during a 2 s hold under a known ring wrench (gravity
/// and muscles off) against `robot_model` statics: (relative to each actuator's own statics
/// value, relative to the largest statics effort of its kind). Infinite when the twin stops.
pub fn hold_error(robot: &Arc<RobotModel>, spec: &AnatomySpec, options: TwinOptions) -> (f64, f64) {
    let mut spec = spec.clone();
    spec.muscles.total_pretension_n = 0.0;
    spec.muscles.total_stiffness_n_per_m = 0.0;
    spec.muscles.total_damping_n_s_per_m = 0.0;
    spec.gravity_in_base = Vector3::zeros();
    let Ok(anatomy) = Anatomy::new(&spec) else {
        return (f64::INFINITY, f64::INFINITY);
    };
    let mut pose = robot.base_from_ring_home;
    pose.translation.vector += Vector3::new(0.01, -0.02, 0.03);
    let Ok(mut twin) = Twin::start(robot.clone(), Arc::new(anatomy), &pose, options) else {
        return (f64::INFINITY, f64::INFINITY);
    };
    let load = (
        Vector3::new(30.0, -40.0, -450.0),
        Vector3::new(2.0, -3.0, 5.0),
    );
    twin.set_extra_load(Some(load));
    let Ok(ik) = robot.inverse_kinematics(&pose) else {
        return (f64::INFINITY, f64::INFINITY);
    };
    let q = ik.joints.actuated();
    for _ in 0..(2.0 / options.dt_s).round() as usize {
        if twin.step(&q, &[0.0; 6]).is_err() {
            return (f64::INFINITY, f64::INFINITY);
        }
    }
    let wrench = Vector6::new(load.0.x, load.0.y, load.0.z, load.1.x, load.1.y, load.1.z);
    let Ok(statics) = robot.statics(&ik, &wrench) else {
        return (f64::INFINITY, f64::INFINITY);
    };
    let statics = statics.actuator_efforts;
    let got = twin.state().actuator_efforts;
    let kind_max = |k: usize| {
        (k % 2..6)
            .step_by(2)
            .map(|j| statics[j].abs())
            .fold(0.0, f64::max)
    };
    let mut own: f64 = 0.0;
    let mut of_kind: f64 = 0.0;
    for k in 0..6 {
        let e = (got[k] - statics[k]).abs();
        own = own.max(e / statics[k].abs().max(1e-9));
        of_kind = of_kind.max(e / kind_max(k));
    }
    (own, of_kind)
}

/// The checked plan that brings the true distal fragment of `anatomy` to its intact pose (the
/// marker at the base), and its setpoints.
pub fn truth_plan(robot: &RobotModel, anatomy: &Anatomy) -> (Plan, ActuatorTrajectory) {
    let input = PlanInput {
        marker_from_proximal: anatomy.base_from_proximal,
        marker_from_distal: anatomy.base_from_proximal * anatomy.proximal_from_distal_start,
        base_from_marker: Isometry3::identity(),
        base_from_ring_start: robot.base_from_ring_home,
        proximal_from_distal_target: anatomy.proximal_from_distal_intact,
    };
    let plan = Plan::new(robot, &input, &PlanOptions::default()).expect("the plan");
    let report = check_plan(
        robot,
        anatomy,
        &plan,
        &CheckOptions::default(),
        &mut CheckWorkspace::default(),
    );
    assert!(report.passed(), "the bench plan passes its checks");
    let trajectory = ActuatorTrajectory::from_plan(&plan).expect("the setpoints");
    (plan, trajectory)
}
