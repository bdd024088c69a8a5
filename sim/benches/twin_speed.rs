//! Twin speed at its accuracy, for the default scenario (issues 16 and 30): for each formulation
//! of the arms (impulse joints, multibodies) at its own default solver settings, the real-time
//! factor on one core (their timed runs interleaved, so both see the same machine), the
//! hold-force error against the statics, the closure gap, and the agreement with MuJoCo on the
//! twin's own exported model. `tests/mujoco/bench.py` runs this first and then MuJoCo at its
//! largest step of the same accuracy, and prints the ratios.
//!
//! Run: `cargo bench -p sim --bench twin_speed`. Environment:
//! - `TWIN_SPEED_REPEATS` (default 5): timed runs, the median reported;
//! - `TWIN_SPEED_SUBSTEPS`, `TWIN_SPEED_PGS`, `TWIN_SPEED_STEP_MS`: other settings than the
//!   scenario's, to compare;
//! - `TWIN_SPEED_ARMS` (`impulse` or `multibody`; default both): one formulation only;
//! - `TWIN_SPEED_MUJOCO=0`: leave out the MuJoCo agreement (it needs `.venv` with mujoco).
//!
//! Writes `target/twin_speed/`: `twin_speed.json` (the figures, one entry per formulation), and
//! for MuJoCo `model.xml`, `model.json`, `trajectory.csv` and each formulation's series,
//! `twin_impulse.csv` and `twin_multibody.csv`.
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
use sim::{
    Anatomy, ArmFormulation, FemurShape, Twin, TwinModel, TwinObserver, TwinOptions, TwinState,
};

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

/// One formulation's settings and measured figures.
struct Measured {
    options: TwinOptions,
    factors: Vec<f64>,
    settle_walls: Vec<f64>,
    gap_m: f64,
    /// Steps the last run took at its transient substeps.
    transient_steps: usize,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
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
    let formulations = match std::env::var("TWIN_SPEED_ARMS").as_deref() {
        Ok("multibody") => vec![ArmFormulation::Multibody],
        Ok("impulse") => vec![ArmFormulation::Impulse],
        Ok(other) => panic!("TWIN_SPEED_ARMS = {other:?}: impulse or multibody"),
        Err(_) => vec![ArmFormulation::Impulse, ArmFormulation::Multibody],
    };
    let repeats: usize = env_number("TWIN_SPEED_REPEATS").unwrap_or(5);
    let (plan, trajectory) = common::truth_plan(&robot, &anatomy);
    let duration = plan.duration_s() + s.hold_s;
    println!(
        "twin speed: default scenario (gait2392 femur, default muscles), plan {:.1} s + hold {:.1} s; \
         one core, median of {repeats}, the formulations' runs interleaved",
        plan.duration_s(),
        s.hold_s,
    );
    let mut measured: Vec<Measured> = formulations
        .iter()
        .map(|&arms| Measured {
            options: TwinOptions {
                transient_substeps: env_number("TWIN_SPEED_TRANSIENT_SUBSTEPS")
                    .unwrap_or_else(|| arms.transient_substeps(scenario.pins.compliant)),
                arms,
                dt_s: env_number::<f64>("TWIN_SPEED_STEP_MS").unwrap_or(s.step_ms) * 1e-3,
                substeps: env_number("TWIN_SPEED_SUBSTEPS")
                    .unwrap_or_else(|| arms.substeps(scenario.pins.compliant)),
                pgs_iterations: env_number("TWIN_SPEED_PGS")
                    .unwrap_or_else(|| arms.pgs_iterations()),
                record_every: 1,
                ..TwinOptions::default()
            },
            factors: Vec::new(),
            settle_walls: Vec::new(),
            gap_m: 0.0,
            transient_steps: 0,
        })
        .collect();
    let models: Vec<Arc<TwinModel>> = measured
        .iter()
        .map(|m| {
            Arc::new(
                TwinModel::new(
                    robot.clone(),
                    anatomy.clone(),
                    &robot.base_from_ring_home,
                    m.options,
                )
                .unwrap(),
            )
        })
        .collect();
    // Speed: the run proper (the settling hold before t = 0 is timed apart), no observer work.
    for _ in 0..repeats {
        for (m, model) in measured.iter_mut().zip(&models) {
            let start = Instant::now();
            let mut twin = Twin::new(model.clone(), &robot.base_from_ring_home).unwrap();
            m.settle_walls.push(start.elapsed().as_secs_f64());
            let start = Instant::now();
            let summary = twin.run(&trajectory, duration, &mut ()).unwrap();
            m.factors.push(duration / start.elapsed().as_secs_f64());
            m.gap_m = m.gap_m.max(summary.worst_loop_residual_m);
            m.transient_steps = summary.transient_steps;
        }
    }
    let steps = (duration / measured[0].options.dt_s).round() as usize;
    // The files for MuJoCo: the exported model (MuJoCo's own step, not the twin's), the
    // setpoints, each formulation's series.
    let (xml, sidecar) = sim::export::to_mjcf(&models[0], sim::export::MUJOCO_SUBSTEPS).unwrap();
    std::fs::write(out.join("model.xml"), xml).unwrap();
    std::fs::write(
        out.join("model.json"),
        serde_json::to_vec_pretty(&sidecar).unwrap(),
    )
    .unwrap();
    std::fs::write(
        out.join("trajectory.csv"),
        sim::twin::trajectory_csv(&robot, &trajectory, measured[0].options.dt_s, steps),
    )
    .unwrap();
    let mut entries = Vec::new();
    for (m, model) in measured.iter_mut().zip(&models) {
        let o = m.options;
        let factor = median(&mut m.factors);
        let substep_us = 1e6 / (factor / o.dt_s * o.substeps as f64);
        let name = match o.arms {
            ArmFormulation::Impulse => "impulse",
            ArmFormulation::Multibody => "multibody",
        };
        println!(
            "\n{name} arms, {} ms steps x {} substeps ({:.0} us), {} Gauss-Seidel passes:",
            o.dt_s * 1e3,
            o.substeps,
            o.dt_s / o.substeps as f64 * 1e6,
            o.pgs_iterations
        );
        println!(
            "  real-time factor {factor:.2} (min {:.2}, max {:.2}): {:.0} steps/s, {substep_us:.2} us per substep; \
             settling {:.2} s of wall",
            m.factors[0],
            m.factors[m.factors.len() - 1],
            steps as f64 / duration * factor,
            median(&mut m.settle_walls)
        );
        let (own, of_kind) = common::hold_error(&robot, &spec, o);
        println!(
            "  hold-force error against the statics: {:.4} % of the largest effort of each kind \
             (target 0.1 %), {:.4} % of each actuator's own",
            of_kind * 100.0,
            own * 100.0
        );
        println!("  worst closure gap: {:.5} mm (target 0.01)", m.gap_m * 1e3);
        println!(
            "  steps in a transient, at {} substeps: {} of {steps}",
            o.transient_substeps, m.transient_steps
        );
        let mut twin = Twin::new(model.clone(), &robot.base_from_ring_home).unwrap();
        let mut series = Series(sim::twin::twin_header(&robot));
        twin.run(&trajectory, duration, &mut series).unwrap();
        let csv = format!("twin_{name}.csv");
        std::fs::write(out.join(&csv), &series.0).unwrap();
        entries.push(serde_json::json!({
            "arms": name,
            "series": csv,
            "real_time_factor": factor,
            "real_time_factors": m.factors,
            "steps_per_s": steps as f64 / duration * factor,
            "substep_us": substep_us,
            "hold_error_of_kind": of_kind,
            "hold_error_own": own,
            "closure_gap_m": m.gap_m,
            "transient_steps": m.transient_steps,
            "transient_substeps": o.transient_substeps,
            "dt_s": o.dt_s,
            "substeps": o.substeps,
            "pgs_iterations": o.pgs_iterations,
            "duration_s": duration,
        }));
    }
    if let [a, b] = &entries[..] {
        println!(
            "\nmultibody / impulse, same run: {:.2} times as fast",
            b["real_time_factor"].as_f64().unwrap() / a["real_time_factor"].as_f64().unwrap()
        );
    }
    std::fs::write(
        out.join("twin_speed.json"),
        serde_json::to_vec_pretty(&serde_json::json!({ "twins": entries })).unwrap(),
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
