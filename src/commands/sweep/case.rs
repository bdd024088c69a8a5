//! One sweep case through the pipeline: its scenario, the fragment poses (true or imaged), the
//! plan and its checks, the quasi-static budget and the twin. A failure at any stage becomes the
//! case's reason; it never stops the sweep.

use robot_model::ACTUATOR_COUNT;
use sim::{AlignmentError, BudgetWorkspace, quasi_static_budget};

use super::spec::{Case, EstimateFrom, Sweep};
use crate::pipeline;

/// Peaks of one fidelity: per step, per actuator |effort| (swing N·m, extend N), and the muscle
/// total per step, N.
#[derive(Debug, Clone, PartialEq)]
pub struct StepPeaks {
    /// Per step: per actuator.
    pub efforts: Vec<[f64; ACTUATOR_COUNT]>,
    /// Per step: total muscle tension, N.
    pub muscle_n: Vec<f64>,
}

/// Where a case's final alignment error comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FinalFrom {
    /// The twin's last state.
    Twin,
    /// The plan's end pose applied to the true fragments (no dynamics).
    Plan,
    /// The twin's last state after the check shots and their corrections.
    Checked,
}

/// The check shots of a case: what they cost and what they found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckOutcome {
    /// Corrections run.
    pub corrections: usize,
    /// X-ray exposures, the first pair included.
    pub exposures: usize,
    /// Whether the last check confirmed the reduction within the tolerance.
    pub confirmed: bool,
    /// The twin's error before the first check.
    pub before: AlignmentError,
}

/// What one case gave.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseResult {
    /// The case.
    pub case: Case,
    /// Whether every check passed and the twin ended inside the tolerance.
    pub passed: bool,
    /// Why not (empty when passed).
    pub reason: String,
    /// Actuator ratings (N·m, N) of the case's robot.
    pub ratings: Option<[f64; ACTUATOR_COUNT]>,
    /// Quasi-static peaks per plan step.
    pub quasi_static: Option<StepPeaks>,
    /// Twin peaks per plan step and the hold.
    pub dynamic: Option<StepPeaks>,
    /// Final alignment error and its source.
    pub final_error: Option<(AlignmentError, FinalFrom)>,
    /// The check shots, where they were taken.
    pub checks: Option<CheckOutcome>,
    /// Imaging errors: proximal axis deg, proximal point mm, distal axis deg, distal point mm.
    pub imaging: Option<[f64; 4]>,
    /// Quasi-static poses evaluated.
    pub poses: usize,
    /// Simulated time, s.
    pub simulated_s: f64,
    /// Wall time of the quasi-static budget alone, s (not written to the table).
    pub budget_wall_s: f64,
}

/// The planned end pose applied to the true fragments: the error the plan leaves with a
/// perfect robot.
fn planned_error(prep: &pipeline::Prepared, plan: &sim::Plan) -> Option<AlignmentError> {
    plan.samples.last()?;
    Some(
        prep.anatomy
            .alignment_error(&pipeline::planned_end(prep, plan)),
    )
}

fn reason(e: &crate::error::Error) -> String {
    e.chain().replace('\n', " ")
}

/// Run one case; never panics on the case's values, never fails: a failure is the reason.
pub fn evaluate(sweep: &Sweep, case: &Case) -> CaseResult {
    let mut result = CaseResult {
        case: case.clone(),
        passed: false,
        reason: String::new(),
        ratings: None,
        quasi_static: None,
        dynamic: None,
        final_error: None,
        checks: None,
        imaging: None,
        poses: 0,
        simulated_s: 0.0,
        budget_wall_s: 0.0,
    };
    match run(sweep, &mut result) {
        Ok(()) => result.passed = result.reason.is_empty(),
        Err(why) => result.reason = why,
    }
    result
}

fn run(sweep: &Sweep, r: &mut CaseResult) -> Result<(), String> {
    let scenario = sweep.scenario(&r.case)?;
    let prep = pipeline::prepare(scenario, sweep.base_dir.as_deref()).map_err(|e| reason(&e))?;
    r.ratings = Some(prep.robot.actuators().map(|j| j.effort_rating));
    let mut refusal = None;
    let (prep, proximal, distal) = match sweep.file.estimate_from {
        EstimateFrom::Truth => {
            let (proximal, distal) = pipeline::true_poses(&prep);
            (prep, proximal, distal)
        }
        EstimateFrom::Imaging => {
            let acq = pipeline::acquire(&prep).map_err(|e| reason(&e))?;
            let pipeline::Sized { prep, acq, est, .. } =
                pipeline::estimate_sized(prep, acq).map_err(|e| reason(&e))?;
            let [(a, b), (c, d)] = pipeline::axis_errors(&acq, &est);
            r.imaging = Some([a, b, c, d]);
            refusal = est.alignment_uncertainty.refusal();
            (prep, est.marker_from_proximal, est.marker_from_distal)
        }
    };
    let (plan, checks) = pipeline::plan(&prep, &proximal, &distal).map_err(|e| reason(&e))?;
    r.final_error = planned_error(&prep, &plan).map(|e| (e, FinalFrom::Plan));
    if sweep.file.fidelity.quasi_static() {
        let start = std::time::Instant::now();
        let budget = quasi_static_budget(
            &prep.robot,
            &prep.anatomy,
            &plan,
            &mut BudgetWorkspace::default(),
        )
        .map_err(|e| format!("quasi-static: {e}"))?;
        r.budget_wall_s = start.elapsed().as_secs_f64();
        r.poses = budget.samples;
        r.quasi_static = Some(StepPeaks {
            efforts: budget.peak_efforts,
            muscle_n: budget.peak_muscle_n,
        });
    }
    if let Some(first) = checks.violations.first() {
        r.reason = format!("plan refused: {first}");
        return Ok(());
    }
    let mut simulated = None;
    if sweep.file.fidelity.dynamic() {
        // A case beyond the memory budget is refused (the sweep's time was checked as a whole).
        crate::pipeline::simulate::estimate_simulations(&prep, &plan, false, 1)
            .check("this case", true)
            .map_err(|e| reason(&e))?;
        r.simulated_s = plan.duration_s() + prep.scenario.simulation.hold_s;
        let run = pipeline::simulate(&prep, &plan, false, false).map_err(|e| reason(&e))?;
        if let Some(e) = &run.failure {
            return Err(reason(e));
        }
        r.dynamic = Some(StepPeaks {
            efforts: run.peaks.efforts.clone(),
            muscle_n: run.peaks.muscle_n.clone(),
        });
        r.final_error = Some((run.end.error, FinalFrom::Twin));
        if let Some(stop) = run.summary.safety.as_ref().and_then(|s| s.events.first()) {
            r.reason = format!(
                "safety stop at {:.3} s: {} of {} over its limit",
                stop.time_s,
                stop.trigger.name(),
                stop.subject
            );
            return Ok(());
        }
        simulated = Some(run);
    }
    // Refused by consequence: the twin rehearsed the plan all the same (as `run` does); the
    // robot would not have run it.
    if let Some(refusal) = &refusal {
        r.reason = format!("refused by consequence: {refusal}");
        return Ok(());
    }
    // The check shots and corrections, as `run` takes them, from the frames the plan was made
    // from (views from the images only: a plan from the truth has nothing to check).
    if let (EstimateFrom::Imaging, Some(simulated)) = (sweep.file.estimate_from, &simulated)
        && let Some(checked) = pipeline::check(&prep, (&plan, &(proximal, distal)), simulated)
            .map_err(|e| reason(&e))?
    {
        r.checks = Some(CheckOutcome {
            corrections: checked
                .shots
                .iter()
                .filter(|s| s.correction.as_ref().is_some_and(|c| c.completed))
                .count(),
            exposures: checked.exposures,
            confirmed: checked.confirmed,
            before: simulated.end.error,
        });
        r.final_error = Some((checked.end.error, FinalFrom::Checked));
        if !checked.confirmed {
            let last = checked.shots.last();
            r.reason = format!(
                "the check shots did not confirm the reduction: {}",
                last.and_then(|s| s.problem.clone()).unwrap_or_else(|| {
                    "the last check measured it beyond the tolerance".to_string()
                })
            );
            return Ok(());
        }
    }
    if let Some((e, from)) = r.final_error
        && !pipeline::within_tolerance(&prep.scenario, &e)
    {
        let from = match from {
            FinalFrom::Twin => "the twin",
            FinalFrom::Plan => "the plan",
            FinalFrom::Checked => "the twin after the check shots",
        };
        r.reason = format!(
            "final error from {from} beyond tolerance: translation {:.3} mm, angulation {:.3} deg, rotation {:.3} deg, length {:.3} mm",
            e.translation_m * 1e3,
            e.angulation_rad.to_degrees(),
            e.rotation_rad.to_degrees(),
            e.length_m * 1e3
        );
    }
    Ok(())
}
