//! Twin settings table (issue: physics twin benchmark). For each step size and substep count:
//! - real-time factor on one core driving the default plan, held to 60 s, under the default
//!   muscles and gravity (median of repeated runs);
//! - the worst ball-closure residual during that run;
//! - the actuator-effort error against `robot_model` statics during a 2 s hold under a known
//!   wrench (gravity and muscles off): the worst error relative to each actuator's own statics
//!   value, and relative to the largest statics effort of its kind;
//! - the same error while moving: along the first 12 s of the plan (the distraction, at up to
//!   5 mm/s) under the default muscles without damping or gravity, each recorded state against
//!   the statics at the twin's own pose, relative to the largest effort of its kind.
//!
//! Run: `cargo bench -p sim --bench twin_settings` (set `TWIN_BENCH_QUICK=1` for one repeat).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::print_stdout,
    missing_docs
)]

mod common;

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Vector3;
use robot_model::RobotModel;
use sim::plan::ring_load_at;
use sim::{
    ActuatorTrajectory, Anatomy, AnatomySpec, MuscleState, Plan, Twin, TwinObserver, TwinOptions,
    TwinState,
};

struct MovingError<'a> {
    robot: &'a RobotModel,
    anatomy: &'a Anatomy,
    muscles: MuscleState,
    largest: [f64; 2],
    worst: [f64; 6],
    efforts: Vec<([f64; 6], [f64; 6])>,
}

impl TwinObserver for MovingError<'_> {
    fn on_state(&mut self, state: &TwinState) {
        let load = ring_load_at(
            self.robot,
            self.anatomy,
            &self.anatomy.base_from_proximal,
            &(self.anatomy.base_from_proximal.inverse() * state.base_from_distal),
            None,
            &state.base_from_ring,
            &mut self.muscles,
        );
        let ik = self
            .robot
            .inverse_kinematics(&state.base_from_ring)
            .unwrap();
        let statics = self.robot.statics(&ik, &load).unwrap().actuator_efforts;
        for (k, effort) in statics.iter().enumerate() {
            self.largest[k % 2] = self.largest[k % 2].max(effort.abs());
        }
        self.efforts.push((statics, state.actuator_efforts));
    }
}

fn moving_error(robot: &Arc<RobotModel>, plan: &Plan, options: TwinOptions) -> f64 {
    let mut spec = AnatomySpec::default();
    spec.muscles.total_damping_n_s_per_m = 0.0;
    spec.gravity_in_base = Vector3::zeros();
    let anatomy = Arc::new(Anatomy::new(&spec).unwrap());
    let mut twin = Twin::start(
        robot.clone(),
        anatomy.clone(),
        &robot.base_from_ring_home,
        options,
    )
    .unwrap();
    let mut observer = MovingError {
        robot,
        anatomy: &anatomy,
        muscles: MuscleState::default(),
        largest: [0.0; 2],
        worst: [0.0; 6],
        efforts: Vec::new(),
    };
    let trajectory = ActuatorTrajectory::from_plan(plan).unwrap();
    if twin.run(&trajectory, 12.0, &mut observer).is_err() {
        return f64::INFINITY;
    }
    for (statics, got) in &observer.efforts {
        for k in 0..6 {
            let e = (got[k] - statics[k]).abs() / observer.largest[k % 2];
            observer.worst[k] = observer.worst[k].max(e);
        }
    }
    observer.worst.iter().copied().fold(0.0, f64::max)
}

fn main() {
    let quick = std::env::var("TWIN_BENCH_QUICK").is_ok();
    let repeats = if quick { 1 } else { 3 };
    let robot = Arc::new(RobotModel::robossis().unwrap());
    let anatomy = Arc::new(Anatomy::new(&AnatomySpec::default()).unwrap());
    let (plan, trajectory) = common::truth_plan(&robot, &anatomy);
    let duration = 60.0;
    println!(
        "default plan {:.1} s, driven and held to {duration} s; one core; median of {repeats}",
        plan.duration_s()
    );
    println!(
        "| dt (ms) | substeps | real-time factor | worst closure gap (mm) | hold error, own value | hold error, of kind max | moving error, of kind max |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    let mut grid: Vec<(f64, usize)> = [0.5, 1.0, 2.0, 5.0]
        .iter()
        .flat_map(|&dt| [4, 8, 16, 32].map(|n| (dt, n)))
        .collect();
    let default = TwinOptions::default();
    grid.push((default.dt_s * 1e3, default.substeps));
    for (dt_ms, substeps) in grid {
        {
            let options = TwinOptions {
                dt_s: dt_ms * 1e-3,
                substeps,
                ..TwinOptions::default()
            };
            let (own, of_kind) = common::hold_error(&robot, &AnatomySpec::default(), options);
            let moving = moving_error(&robot, &plan, options);
            let mut factors = Vec::new();
            let mut gap: f64 = 0.0;
            let mut failure = None;
            for _ in 0..repeats {
                let mut twin = Twin::start(
                    robot.clone(),
                    anatomy.clone(),
                    &robot.base_from_ring_home,
                    options,
                )
                .unwrap();
                let start = Instant::now();
                match twin.run(&trajectory, duration, &mut ()) {
                    Ok(summary) => {
                        factors.push(duration / start.elapsed().as_secs_f64());
                        gap = gap.max(summary.worst_loop_residual_m);
                    }
                    Err(e) => {
                        failure = Some(e.to_string());
                        break;
                    }
                }
            }
            factors.sort_by(f64::total_cmp);
            match failure {
                Some(e) => println!(
                    "| {dt_ms} | {substeps} | failed: {e} | | {:.2} % | {:.2} % | {:.3} % |",
                    own * 100.0,
                    of_kind * 100.0,
                    moving * 100.0
                ),
                None => println!(
                    "| {dt_ms} | {substeps} | {:.1} | {:.4} | {:.2} % | {:.2} % | {:.3} % |",
                    factors[factors.len() / 2],
                    gap * 1e3,
                    own * 100.0,
                    of_kind * 100.0,
                    moving * 100.0
                ),
            }
        }
    }
}
