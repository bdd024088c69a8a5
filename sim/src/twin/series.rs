//! The twin's time series and the plan's setpoints as CSV: the formats `robossis run --csv`,
//! `robossis export trajectory` and the speed benchmark write for the MuJoCo cross-check.

use std::fmt::Write as _;

use robot_model::{JointKind, RobotModel};

use crate::plan::trajectory::ActuatorTrajectory;
use crate::twin::state::TwinState;

/// The header of the twin's time series: SI units in the column names (m, the ring's unit
/// quaternion, each actuator's setpoint in rad or m and effort in N·m or N, the muscles' total
/// tension in N, the worst ball-closure gap in m).
pub fn twin_header(robot: &RobotModel) -> String {
    let mut h = String::from("time_s,ring_x_m,ring_y_m,ring_z_m,ring_qw,ring_qx,ring_qy,ring_qz");
    for j in robot.actuators() {
        let _ = write!(h, ",{}_setpoint", j.name);
    }
    for j in robot.actuators() {
        let unit = if j.kind == JointKind::Revolute {
            "n_m"
        } else {
            "n"
        };
        let _ = write!(h, ",{}_effort_{unit}", j.name);
    }
    h.push_str(",muscle_total_n,loop_residual_m\n");
    h
}

/// One state as a row under [`twin_header`], appended to `out`.
pub fn twin_row(out: &mut String, state: &TwinState) {
    let p = state.base_from_ring.translation.vector;
    let q = state.base_from_ring.rotation.quaternion();
    let _ = write!(
        out,
        "{},{},{},{},{},{},{},{}",
        state.time_s, p.x, p.y, p.z, q.w, q.i, q.j, q.k
    );
    for v in state.setpoints.iter().chain(&state.actuator_efforts) {
        let _ = write!(out, ",{v}");
    }
    let _ = writeln!(
        out,
        ",{},{}",
        state.total_muscle_tension_n(),
        state.loop_residual_m
    );
}

/// The setpoints (rad or m) and rates (rad/s or m/s) of every twin step of `trajectory`, steps
/// 0 to `steps` of `dt_s` seconds: row k is the target of the step that ends at its time, at
/// the same instants as the twin's steps (`state.step * dt`).
pub fn trajectory_csv(
    robot: &RobotModel,
    trajectory: &ActuatorTrajectory,
    dt_s: f64,
    steps: usize,
) -> String {
    let actuators = robot.actuators();
    let mut csv = String::from("time_s");
    for j in &actuators {
        let _ = write!(csv, ",{}_setpoint", j.name);
    }
    for j in &actuators {
        let _ = write!(csv, ",{}_rate", j.name);
    }
    csv.push('\n');
    for k in 0..=steps {
        let t = k as f64 * dt_s;
        let (q, rates) = trajectory.at(t);
        let _ = write!(csv, "{t}");
        for v in q.iter().chain(&rates) {
            let _ = write!(csv, ",{v}");
        }
        csv.push('\n');
    }
    csv
}
