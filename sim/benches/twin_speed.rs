//! Twin speed at its accuracy, for the default scenario (issue 16): the real-time factor on one
//! core, the hold-force error against the statics, the closure gap, and the agreement with
//! MuJoCo on the twin's own exported model. `tests/mujoco/bench.py` runs this first and then
//! MuJoCo at its largest step of the same accuracy, and prints the ratio.
//!
//! Run: `cargo bench -p sim --bench twin_speed`. Environment:
//! - `TWIN_SPEED_REPEATS` (default 5): timed runs, the median reported;
//! - `TWIN_SPEED_SUBSTEPS`, `TWIN_SPEED_PGS`, `TWIN_SPEED_STEP_MS`: other settings than the
//!   scenario's, to compare;
//! - `TWIN_SPEED_ARMS` (`impulse` or `multibody`, default the scenario's): how the arms are
//!   modelled;
//! - `TWIN_SPEED_MUJOCO=0`: leave out the MuJoCo agreement (it needs `.venv` with mujoco).
//!
//! Writes `target/twin_speed/`: `twin_speed.json` (the figures), and for MuJoCo `model.xml`,
//! `model.json`, `trajectory.csv` and the twin's `twin.csv`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::print_stdout,
    missing_docs
)]

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use robot_model::RobotModel;
use sim::scenario::Scenario;
use sim::{Anatomy, FemurShape, Twin, TwinModel, TwinObserver, TwinOptions, TwinState};

/// Collects the twin's CSV series (every step).
struct Series(String);

impl TwinObserver for Series {
    fn on_state(&mut self, state: &TwinState) {
        sim::twin::twin_row(&mut self.0, state);
    }
}

fn env_number<T: std::str::FromStr>(name: &str) -> Option<T> {
    std::env::var(name).ok().map(|v| {
        v.parse()
            .unwrap_or_else(|_| panic!("{name} = {v:?} is not a number"))
    })
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out: PathBuf = root.join("target/twin_speed");
    std::fs::create_dir_all(&out).unwrap();
    let text = std::fs::read_to_string(root.join("scenarios/default.toml")).unwrap();
    let scenario: Scenario = toml::from_str(&text).unwrap();
    let spec = scenario.anatomy_spec(FemurShape::gait2392().unwrap());
    let anatomy = Arc::new(Anatomy::new(&spec).unwrap());
    let robot = Arc::new(RobotModel::robossis().unwrap());
    let s = &scenario.simulation;
    let arms = match std::env::var("TWIN_SPEED_ARMS").as_deref() {
        Ok("multibody") => sim::ArmFormulation::Multibody,
        Ok("impulse") => sim::ArmFormulation::Impulse,
        Ok(other) => panic!("TWIN_SPEED_ARMS = {other:?}: impulse or multibody"),
        Err(_) => scenario.simulation.arms,
    };
    let options = TwinOptions {
        arms,
        dt_s: env_number::<f64>("TWIN_SPEED_STEP_MS").unwrap_or(s.step_ms) * 1e-3,
        substeps: env_number("TWIN_SPEED_SUBSTEPS").unwrap_or_else(|| {
            s.substeps
                .unwrap_or_else(|| arms.substeps(scenario.pins.compliant))
        }),
        pgs_iterations: env_number("TWIN_SPEED_PGS")
            .unwrap_or_else(|| s.pgs_iterations.unwrap_or_else(|| arms.pgs_iterations())),
        record_every: 1,
        ..TwinOptions::default()
    };
    let repeats: usize = env_number("TWIN_SPEED_REPEATS").unwrap_or(5);
    let (plan, trajectory) = common::truth_plan(&robot, &anatomy);
    let duration = plan.duration_s() + s.hold_s;
    println!(
        "twin speed: default scenario (gait2392 femur, default muscles), plan {:.1} s + hold {:.1} s; \
         {:?} arms, {} ms steps x {} substeps ({:.0} us), {} Gauss-Seidel passes; one core, median of {repeats}",
        plan.duration_s(),
        s.hold_s,
        options.arms,
        options.dt_s * 1e3,
        options.substeps,
        options.dt_s / options.substeps as f64 * 1e6,
        options.pgs_iterations
    );

    // Speed: the run proper (the settling hold before t = 0 is timed apart), no observer work.
    let model = Arc::new(
        TwinModel::new(
            robot.clone(),
            anatomy.clone(),
            &robot.base_from_ring_home,
            options,
        )
        .unwrap(),
    );
    let mut factors = Vec::new();
    let mut settle_walls = Vec::new();
    let mut gap: f64 = 0.0;
    for _ in 0..repeats {
        let start = Instant::now();
        let mut twin = Twin::new(model.clone(), &robot.base_from_ring_home).unwrap();
        settle_walls.push(start.elapsed().as_secs_f64());
        let start = Instant::now();
        let summary = twin.run(&trajectory, duration, &mut ()).unwrap();
        factors.push(duration / start.elapsed().as_secs_f64());
        gap = gap.max(summary.worst_loop_residual_m);
    }
    factors.sort_by(f64::total_cmp);
    settle_walls.sort_by(f64::total_cmp);
    let factor = factors[factors.len() / 2];
    let steps = (duration / options.dt_s).round();
    let substep_us = 1e6 / (factor / options.dt_s * options.substeps as f64);
    println!(
        "real-time factor {factor:.2} (min {:.2}, max {:.2}): {:.0} steps/s, {substep_us:.2} us per substep; \
         settling {:.2} s of wall",
        factors[0],
        factors[factors.len() - 1],
        steps / duration * factor,
        settle_walls[settle_walls.len() / 2]
    );
    let (own, of_kind) = common::hold_error(&robot, &spec, options);
    println!(
        "hold-force error against the statics: {:.4} % of the largest effort of each kind \
         (target 0.1 %), {:.4} % of each actuator's own",
        of_kind * 100.0,
        own * 100.0
    );
    println!("worst closure gap: {:.5} mm (target 0.01)", gap * 1e3);

    // The files for MuJoCo: the exported model, the setpoints, the twin's series.
    let (xml, sidecar) = sim::export::to_mjcf(&model, sim::export::MUJOCO_SUBSTEPS).unwrap();
    std::fs::write(out.join("model.xml"), xml).unwrap();
    std::fs::write(
        out.join("model.json"),
        serde_json::to_vec_pretty(&sidecar).unwrap(),
    )
    .unwrap();
    let steps = steps as usize;
    std::fs::write(
        out.join("trajectory.csv"),
        sim::twin::trajectory_csv(&robot, &trajectory, options.dt_s, steps),
    )
    .unwrap();
    let mut twin = Twin::new(model.clone(), &robot.base_from_ring_home).unwrap();
    let mut series = Series(sim::twin::twin_header(&robot));
    twin.run(&trajectory, duration, &mut series).unwrap();
    std::fs::write(out.join("twin.csv"), &series.0).unwrap();
    let figures = serde_json::json!({
        "real_time_factor": factor,
        "real_time_factors": factors,
        "steps_per_s": steps as f64 / duration * factor,
        "substep_us": substep_us,
        "hold_error_of_kind": of_kind,
        "hold_error_own": own,
        "closure_gap_m": gap,
        "dt_s": options.dt_s,
        "substeps": options.substeps,
        "pgs_iterations": options.pgs_iterations,
        "duration_s": duration,
    });
    std::fs::write(
        out.join("twin_speed.json"),
        serde_json::to_vec_pretty(&figures).unwrap(),
    )
    .unwrap();

    let python = root.join(".venv/bin/python");
    if std::env::var("TWIN_SPEED_MUJOCO").is_ok_and(|v| v == "0") {
        println!("MuJoCo agreement: left out (TWIN_SPEED_MUJOCO=0)");
    } else if !python.exists() {
        println!(
            "MuJoCo agreement: left out, no {} (bash scripts/test.sh makes it)",
            python.display()
        );
    } else {
        let done = std::process::Command::new(&python)
            .arg(root.join("tests/mujoco/bench.py"))
            .arg("--agreement")
            .arg(&out)
            .status()
            .unwrap();
        assert!(done.success(), "the MuJoCo agreement failed");
    }
    println!("figures: {}", out.join("twin_speed.json").display());
}
