//! Stage 6, check: two check views at the fragments' actual poses once the twin has run the
//! plan (as a surgeon takes a fluoroscopic check after each reduction), through the same
//! acquisition and imaging method as the first pair; the residual they show against the
//! target; and, beyond the tolerance, a correction planned from them (checked like any plan)
//! and run on the twin, then checked again, up to `plan.max_corrections`.
//!
//! A correction is a new run of the twin from where the last one ended: its ring at the last
//! ring pose, the distal fragment where the twin left it, both settled again (the pins' and
//! muscles' loads at the end of the last run are not carried over). A fault still in effect at
//! the end of a run is in effect from the correction's start (a stalled joint stays stalled,
//! an encoder keeps its offset with the drift so far, a loosened pin stays loose); a push that
//! has ended, and any fault over by then, is not.

use std::sync::Arc;

use nalgebra::Isometry3;
use serde::Serialize;
use sim::AlignmentError;
use sim::scenario::{FaultEntry, FaultKindChoice};

use crate::error::{Error, Result};
use crate::pipeline::consequence::FragmentFrames;
use crate::pipeline::prepare::Prepared;
use crate::pipeline::simulate::{Ended, Simulated};

/// One check: what its views showed, what was true, and what followed.
#[derive(Debug, Clone, Serialize)]
pub struct CheckShot {
    /// 1 after the plan, then one more after each correction.
    pub shot: usize,
    /// The residual the check views show: the distal fragment as measured against its target
    /// in the proximal fragment as measured (`None` when the views could not be read).
    pub measured: Option<AlignmentRecord>,
    /// The twin's actual residual against the intact bone.
    pub truth: AlignmentRecord,
    /// Whether the measured residual is within the tolerance (false when not measured).
    pub within_tolerance: bool,
    /// Why the check views could not be read, or the correction not run.
    pub problem: Option<String>,
    /// The correction planned from this check, if one was.
    pub correction: Option<CorrectionRecord>,
    /// When it was taken on the run's timeline, s (the first run's end, then each
    /// correction's end after it).
    pub time_s: f64,
    /// Its two views as detection saw them (for the recording).
    #[serde(skip)]
    pub views: Vec<imaging::Image16>,
}

/// An alignment error in the report's units.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct AlignmentRecord {
    /// Offset across the proximal axis, mm.
    pub translation_mm: f64,
    /// Angle between the axes, deg.
    pub angulation_deg: f64,
    /// Axial rotation, deg, signed.
    pub rotation_deg: f64,
    /// Along the proximal axis, mm (negative is shortening).
    pub length_mm: f64,
}

impl From<&AlignmentError> for AlignmentRecord {
    fn from(e: &AlignmentError) -> Self {
        Self {
            translation_mm: e.translation_m * 1e3,
            angulation_deg: e.angulation_rad.to_degrees(),
            rotation_deg: e.rotation_rad.to_degrees(),
            length_mm: e.length_m * 1e3,
        }
    }
}

/// A correction planned from a check.
#[derive(Debug, Clone, Serialize)]
pub struct CorrectionRecord {
    /// The plan's duration, s.
    pub duration_s: f64,
    /// Whether its pre-flight checks passed (a refused correction is not run).
    pub checks_passed: bool,
    /// Whether the twin ran it to its end (not stopped by the monitor or a failure).
    pub completed: bool,
}

/// The checks of a run and where they left it.
pub struct Checked {
    /// Every check, in order.
    pub shots: Vec<CheckShot>,
    /// Where the twin ended after the last correction run.
    pub end: Ended,
    /// X-ray exposures: the first pair and two per check.
    pub exposures: usize,
    /// Whether the last check confirmed the reduction within the tolerance.
    pub confirmed: bool,
    /// The corrections' recorded states, their times on the run's timeline (after the first
    /// run's end).
    pub correction_states: Vec<sim::TwinState>,
}

/// The faults of `entries` (compiled as `schedule` for a run that ended at `end_s`) still in
/// effect at its end, each from the next run's start at full effect.
fn carried_faults(
    entries: &[FaultEntry],
    schedule: &sim::FaultSchedule,
    end_s: f64,
) -> Vec<FaultEntry> {
    entries
        .iter()
        .zip(&schedule.faults)
        .filter(|(e, f)| {
            e.kind != FaultKindChoice::ExternalPush && f.start_s <= end_s && f.end_s > end_s
        })
        .map(|(e, f)| {
            let elapsed = end_s - f.start_s;
            let mut carried = e.clone();
            carried.at_s = Some(0.0);
            carried.in_step = None;
            carried.step_fraction = None;
            carried.duration_s = None;
            if carried.ramp_s.is_some() {
                carried.ramp_s = Some(0.0);
            }
            if let (Some(offset), Some(drift)) = (e.offset_mm, e.drift_mm_per_s) {
                carried.offset_mm = Some(offset + drift * elapsed);
            }
            if let (Some(offset), Some(drift)) = (e.offset_deg, e.drift_deg_per_s) {
                carried.offset_deg = Some(offset + drift * elapsed);
            }
            carried
        })
        .collect()
}

/// The scenario as it stands after a run: the distal fragment where the twin left it
/// (`end`), the ring at `base_from_ring`, the faults still in effect (`faults`), and the
/// check's own noise (`shot` picks its seed, so no two exposures share their noise or the
/// C-arm's readout).
fn at_end(
    prep: &Prepared,
    (end, base_from_ring): (&Ended, &Isometry3<f64>),
    faults: Vec<FaultEntry>,
    shot: usize,
) -> Prepared {
    let mut anatomy = (*prep.anatomy).clone();
    anatomy.proximal_from_distal_start = end.proximal_from_distal;
    let mut robot = (*prep.robot).clone();
    robot.base_from_ring_home = *base_from_ring;
    let mut scenario = prep.scenario.clone();
    // A stride of seeds per exposure pair: each view uses seed + k and seed + 2 (the grid).
    scenario.carm.seed = scenario.carm.seed.wrapping_add(16 * shot as u64);
    scenario.faults = faults;
    Prepared {
        scenario,
        robot: Arc::new(robot),
        anatomy: Arc::new(anatomy),
        scenario_dir: prep.scenario_dir.clone(),
        ..prep.clone()
    }
}

/// The residual the check views show with the fragments' poses they give, or why they could
/// not be read; registration starts from `expected`, where the robot has put the fragments.
fn measure(
    here: &Prepared,
    expected: &FragmentFrames,
) -> std::result::Result<(AlignmentError, crate::pipeline::Estimated), String> {
    let acq = crate::pipeline::acquire(here).map_err(|e| e.chain())?;
    let est = crate::pipeline::estimate::estimate_from(here, &acq, Some(expected))
        .map_err(|e| e.chain())?;
    let measured = est.marker_from_proximal.inverse() * est.marker_from_distal;
    let error = AlignmentError::against(&measured, &here.proximal_from_distal_target);
    Ok((error, est))
}

/// Where a run left the ring: truly, and as the robot believes it (the forward kinematics of
/// its last setpoints, on which its servos have closed).
fn ring_poses(prep: &Prepared, run: &Simulated) -> Result<(Isometry3<f64>, Isometry3<f64>)> {
    let last = run
        .summary
        .final_state
        .as_ref()
        .ok_or_else(|| Error::stopped("the twin ran no step"))?;
    let believed = prep
        .robot
        .forward_kinematics(&last.setpoints, Some(&last.base_from_ring))
        .map_err(|e| {
            Error::check_failed(format!(
                "the ring's pose from the last setpoints (for a correction): {e}"
            ))
        })?;
    Ok((last.base_from_ring, believed.base_from_ring))
}

/// Why a scenario takes no check shots: it says so, or its views are read from files (the
/// twin cannot take the patient's check views; reading the first pair again would show the
/// fracture as it was).
pub fn skipped_because(prep: &Prepared) -> Option<&'static str> {
    let s = &prep.scenario;
    if !s.plan.check_shots {
        Some("plan.check_shots = false")
    } else if s.acquisition.source == sim::scenario::ViewSource::Files {
        Some(
            "the views are read from files (acquisition.source = \"files\"): the twin cannot take the patient's check views",
        )
    } else {
        None
    }
}

/// The time a run of `plan` on `prep` ends, s.
fn run_end_s(prep: &Prepared, plan: &sim::Plan) -> f64 {
    plan.duration_s() + prep.scenario.simulation.hold_s
}

/// Check the run of `plan` (made from the fragments' frames `estimated`, marker frame) that
/// ended at `simulated`, and correct while the checks show it beyond the tolerance and
/// corrections are left. Each check's registration starts where the last plan put the
/// fragments: the proximal one where it was estimated, the distal one at its target against
/// it (a reduced fracture shows the bone as one shape, which the edge method cannot start
/// from). A check confirms the reduction when its residual is within the tolerance and its own
/// views' uncertainty does not refuse it by its consequence; a check so refused neither
/// confirms nor corrects. `None` when the scenario takes no check shots or the run was left
/// stopped (it is reported as stopped).
pub fn check(
    prep: &Prepared,
    (plan, estimated): (&sim::Plan, &FragmentFrames),
    simulated: &Simulated,
) -> Result<Option<Checked>> {
    let s = &prep.scenario;
    if skipped_because(prep).is_some() || simulated.failure.is_some() || simulated.ended_stopped() {
        return Ok(None);
    }
    let (mut ring, mut believed) = ring_poses(prep, simulated)?;
    let mut end = simulated.end;
    let mut now_s = simulated
        .summary
        .final_state
        .as_ref()
        .map_or(run_end_s(prep, plan), |f| f.time_s);
    let mut correction_states = Vec::new();
    let expected_from = |frames: &FragmentFrames| -> FragmentFrames {
        (frames.0, frames.0 * prep.proximal_from_distal_target)
    };
    let mut expected = expected_from(estimated);
    let (schedule, _) = crate::pipeline::simulate::supervision(prep, plan)?;
    let mut faults = carried_faults(&s.faults, &schedule, run_end_s(prep, plan));
    let mut shots = Vec::new();
    let mut confirmed = false;
    for shot in 1..=(s.plan.max_corrections as usize + 1) {
        let here = at_end(prep, (&end, &ring), faults.clone(), shot);
        // A check whose own views do not fix the alignment within the tolerance says nothing.
        let measured = measure(&here, &expected).and_then(|(e, est)| {
            match est.alignment_uncertainty.refusal() {
                Some(refusal) => Err(format!("refused by its consequence: {refusal}")),
                None => Ok((e, est)),
            }
        });
        let within = measured
            .as_ref()
            .is_ok_and(|(e, _)| crate::pipeline::within_tolerance(s, e));
        let mut record = CheckShot {
            shot,
            measured: measured
                .as_ref()
                .ok()
                .map(|(e, _)| AlignmentRecord::from(e)),
            truth: AlignmentRecord::from(&end.error),
            within_tolerance: within,
            problem: measured.as_ref().err().cloned(),
            correction: None,
            time_s: now_s,
            views: measured
                .as_ref()
                .map(|(_, est)| est.views.images.clone())
                .unwrap_or_default(),
        };
        if within {
            confirmed = true;
            shots.push(record);
            break;
        }
        let est = match measured {
            Ok((_, est)) if shot <= s.plan.max_corrections as usize => est,
            _ => {
                shots.push(record);
                break;
            }
        };
        expected = expected_from(&(est.marker_from_proximal, est.marker_from_distal));
        // A correction from what the check views show, from where the robot believes its
        // ring is.
        let (plan, checks) = crate::pipeline::plan::plan_from(
            &here,
            &believed,
            &est.marker_from_proximal,
            &est.marker_from_distal,
        )?;
        let mut correction = CorrectionRecord {
            duration_s: plan.duration_s(),
            checks_passed: checks.passed(),
            completed: false,
        };
        if !checks.passed() {
            let list: Vec<String> = checks.violations.iter().map(ToString::to_string).collect();
            record.problem = Some(format!("the correction was refused: {}", list.join("; ")));
            record.correction = Some(correction);
            shots.push(record);
            break;
        }
        let run = crate::pipeline::simulate(&here, &plan, false, false)?;
        correction_states.extend(run.peaks.states.iter().map(|state| {
            let mut state = state.clone();
            state.time_s += now_s;
            state
        }));
        now_s += run
            .summary
            .final_state
            .as_ref()
            .map_or(run_end_s(&here, &plan), |f| f.time_s);
        let (schedule, _) = crate::pipeline::simulate::supervision(&here, &plan)?;
        faults = carried_faults(&here.scenario.faults, &schedule, run_end_s(&here, &plan));
        correction.completed = run.failure.is_none() && !run.ended_stopped();
        record.correction = Some(correction.clone());
        if !correction.completed {
            record.problem = Some(match &run.failure {
                Some(e) => format!("the correction stopped: {}", e.chain()),
                None => "the safety monitor stopped the correction".to_string(),
            });
            end = run.end;
            shots.push(record);
            break;
        }
        shots.push(record);
        (ring, believed) = ring_poses(&here, &run)?;
        end = run.end;
    }
    let exposures = 2 + 2 * shots.len();
    Ok(Some(Checked {
        shots,
        end,
        exposures,
        confirmed,
        correction_states,
    }))
}
