//! The quasi-static force budget against the physics twin: the two fidelities of a force-budget
//! sweep must give the same peaks, per step and actuator, within a stated tolerance.
//!
//! The stated tolerance: 0.2 % of the case's largest effort of the same kind (swing or extend),
//! per step and actuator. (Before the quasi-static model carried the arms' own weight, the swings
//! differed by 3 N m, the weight of an arm at its reach.)
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::sync::Arc;

use nalgebra::{Isometry3, Vector3};
use robot_model::{ACTUATOR_COUNT, RobotModel};
use sim::plan::ring_load_at;
use sim::{
    ActuatorTrajectory, Anatomy, AnatomySpec, BudgetWorkspace, MuscleState, Plan, PlanInput,
    PlanOptions, Twin, TwinObserver, TwinOptions, TwinState, quasi_static_budget,
};

fn plan_from_truth(robot: &RobotModel, anatomy: &Anatomy) -> Plan {
    let input = PlanInput {
        marker_from_proximal: anatomy.base_from_proximal,
        marker_from_distal: anatomy.base_from_proximal * anatomy.proximal_from_distal_start,
        base_from_marker: Isometry3::identity(),
        base_from_ring_start: robot.base_from_ring_home,
        proximal_from_distal_target: nalgebra::Isometry3::identity(),
    };
    Plan::new(robot, &input, &PlanOptions::default()).unwrap()
}

/// Per-step peaks of the twin, and a few states for point-wise comparisons.
struct StepPeaks {
    ends: Vec<f64>,
    peaks: Vec<[f64; ACTUATOR_COUNT]>,
    states: Vec<TwinState>,
}

impl TwinObserver for StepPeaks {
    fn on_state(&mut self, s: &TwinState) {
        let k = self
            .ends
            .iter()
            .position(|&e| s.time_s <= e)
            .unwrap_or(self.ends.len() - 1);
        for (p, e) in self.peaks[k].iter_mut().zip(s.actuator_efforts) {
            *p = p.max(e.abs());
        }
        if s.step.is_multiple_of(100) {
            self.states.push(s.clone());
        }
    }
}

fn run_twin(robot: &Arc<RobotModel>, anatomy: &Arc<Anatomy>, plan: &Plan) -> StepPeaks {
    let options = TwinOptions {
        record_every: 1,
        ..TwinOptions::default()
    };
    let mut twin = Twin::start(
        robot.clone(),
        anatomy.clone(),
        &robot.base_from_ring_home,
        options,
    )
    .unwrap();
    let mut peaks = StepPeaks {
        ends: plan.steps.iter().map(|s| s.end_s).collect(),
        peaks: vec![[0.0; ACTUATOR_COUNT]; plan.steps.len()],
        states: Vec::new(),
    };
    let trajectory = ActuatorTrajectory::from_plan(plan).unwrap();
    twin.run(&trajectory, plan.duration_s(), &mut peaks)
        .unwrap();
    peaks
}

fn largest_of_kind(peaks: &[[f64; ACTUATOR_COUNT]]) -> [f64; 2] {
    let mut out = [0.0f64; 2];
    for step in peaks {
        for (k, &p) in step.iter().enumerate() {
            out[k % 2] = out[k % 2].max(p);
        }
    }
    out
}

fn spec(tone: f64, overlap_mm: f64, shift_mm: f64, gravity: bool) -> AnatomySpec {
    let mut spec = AnatomySpec::default();
    spec.muscles.stiffness_scale = tone;
    spec.muscles.pretension_scale = tone;
    spec.fracture.overlap_m = overlap_mm * 1e-3;
    spec.fracture.translation_m[1] = shift_mm * 1e-3;
    if !gravity {
        spec.gravity_in_base = Vector3::zeros();
    }
    spec
}

#[test]
fn quasi_static_peaks_agree_with_the_twin_on_the_reference_set() {
    let robot = Arc::new(RobotModel::robossis().unwrap());
    // Default; high tone; relaxed; a large displacement; and the default without gravity.
    let cases = [
        ("default", spec(1.0, 20.0, 28.0, true)),
        ("tone x2", spec(2.0, 20.0, 28.0, true)),
        ("tone x0.25", spec(0.25, 20.0, 28.0, true)),
        ("overlap 35 mm, shift 40 mm", spec(1.0, 35.0, 40.0, true)),
        ("default, no gravity", spec(1.0, 20.0, 28.0, false)),
    ];
    let mut report = Vec::new();
    let mut failures = Vec::new();
    for (name, spec) in cases {
        let anatomy = Arc::new(Anatomy::new(&spec).unwrap());
        let plan = plan_from_truth(&robot, &anatomy);
        let qs =
            quasi_static_budget(&robot, &anatomy, &plan, &mut BudgetWorkspace::default()).unwrap();
        let dynamic = run_twin(&robot, &anatomy, &plan);
        let largest = largest_of_kind(&qs.peak_efforts);
        let mut worst = [0.0f64; 2];
        for (step, (q, d)) in qs.peak_efforts.iter().zip(&dynamic.peaks).enumerate() {
            for k in 0..ACTUATOR_COUNT {
                let kind = k % 2;
                let allowed = 0.002 * largest[kind];
                let diff = (q[k] - d[k]).abs();
                worst[kind] = worst[kind].max(diff);
                if diff > allowed {
                    failures.push(format!(
                        "{name}: step {}, actuator {k}: quasi-static {:.2}, twin {:.2} (allowed {allowed:.2})",
                        plan.steps[step].kind.name(),
                        q[k],
                        d[k]
                    ));
                }
            }
        }
        report.push(format!(
            "{name}: worst swing {:.2} N m, worst extend {:.2} N (largest {:.1} N m, {:.1} N)",
            worst[0], worst[1], largest[0], largest[1]
        ));
    }
    eprintln!("{}", report.join("\n"));
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The twin once applied the muscles' pull about the distal fracture end but computed the lever
/// to the centre of mass in the fragment's frame, while the body carrying the fragment is the
/// moving ring: the extends then carried some 45 N of spurious moment at the default tone.
/// State by state (no gravity, no muscle damping), the twin's efforts must match the statics of
/// the twin's own pose within 0.1 % of the largest effort of their kind. This also pins the
/// second bug that test found: servo targets held over a whole step ramped each servo's force
/// down within the step, so that the last substep's impulse read 1 % low at 5 mm/s.
#[test]
fn regression_muscle_pull_is_applied_about_the_ring_body_not_the_fragment_origin() {
    let robot = Arc::new(RobotModel::robossis().unwrap());
    let mut spec = spec(1.0, 20.0, 28.0, false);
    spec.muscles.total_damping_n_s_per_m = 0.0;
    let anatomy = Arc::new(Anatomy::new(&spec).unwrap());
    let plan = plan_from_truth(&robot, &anatomy);
    let dynamic = run_twin(&robot, &anatomy, &plan);
    let largest = largest_of_kind(&dynamic.peaks);
    let mut muscles = MuscleState::default();
    let mut worst = 0.0f64;
    for state in &dynamic.states {
        let load = ring_load_at(
            &robot,
            &anatomy,
            &anatomy.base_from_proximal,
            &(anatomy.base_from_proximal.inverse() * state.base_from_distal),
            None,
            &state.base_from_ring,
            &mut muscles,
        );
        let ik = robot.inverse_kinematics(&state.base_from_ring).unwrap();
        let statics = robot.statics(&ik, &load).unwrap();
        for a in 0..ACTUATOR_COUNT {
            let diff = (statics.actuator_efforts[a] - state.actuator_efforts[a]).abs();
            worst = worst.max(diff / largest[a % 2]);
            assert!(
                diff <= 1e-3 * largest[a % 2],
                "t = {:.2} s, actuator {a}: statics {:.2}, twin {:.2}",
                state.time_s,
                statics.actuator_efforts[a],
                state.actuator_efforts[a]
            );
        }
    }
    assert!(
        dynamic.states.len() > 20,
        "only {} states compared",
        dynamic.states.len()
    );
    eprintln!(
        "worst difference: {:.3} % of the largest effort of its kind",
        100.0 * worst
    );
}
