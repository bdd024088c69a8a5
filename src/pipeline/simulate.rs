//! Stage 5, simulate: the twin along the plan and the hold, with the scenario's faults and
//! safety monitor compiled against the plan; its peaks, states and summary; the budget of a run
//! before it starts; and the judgment of where it ended against the tolerance.

use std::sync::Arc;

use nalgebra::Isometry3;
use sim::scenario::Scenario;
use sim::{ActuatorTrajectory, AlignmentError, Plan, TwinObserver, TwinOptions, TwinState};

use crate::error::{Error, Result, ResultExt};
use crate::pipeline::prepare::Prepared;

/// Per-step peaks over every twin step.
pub struct Peaks {
    /// Step end times, s (the last covers the hold).
    bounds: Vec<f64>,
    /// Per step: |effort| peaks per actuator.
    pub efforts: Vec<[f64; 6]>,
    /// Per step: peak total muscle tension, N.
    pub muscle_n: Vec<f64>,
    progress: Option<indicatif::ProgressBar>,
    /// Every tenth state (20 ms at the default step), for the recording.
    pub states: Vec<TwinState>,
    /// Every state as CSV rows (when asked for): time, ring pose, setpoints, efforts, muscles.
    pub csv: Option<String>,
    /// Faults, safety crossings, stops and resumes, as they happened.
    pub events: Vec<sim::TwinEvent>,
    /// The last state seen (kept in `states` at the end of the run).
    last: Option<TwinState>,
}

impl Peaks {
    fn new(plan: &Plan, progress: Option<indicatif::ProgressBar>) -> Self {
        let mut bounds: Vec<f64> = plan.steps.iter().map(|s| s.end_s).collect();
        bounds.push(f64::INFINITY);
        let n = bounds.len();
        Self {
            bounds,
            efforts: vec![[0.0; 6]; n],
            muscle_n: vec![0.0; n],
            progress,
            states: Vec::new(),
            csv: None,
            events: Vec::new(),
            last: None,
        }
    }
}

impl TwinObserver for Peaks {
    fn on_state(&mut self, state: &TwinState) {
        let k = self
            .bounds
            .iter()
            .position(|&b| state.time_s <= b)
            .unwrap_or(self.bounds.len() - 1);
        for (p, e) in self.efforts[k].iter_mut().zip(&state.actuator_efforts) {
            *p = p.max(e.abs());
        }
        self.muscle_n[k] = self.muscle_n[k].max(state.total_muscle_tension_n());
        if state.step.is_multiple_of(10) {
            self.states.push(state.clone());
            self.last = None;
        } else {
            self.last = Some(state.clone());
        }
        if let Some(csv) = &mut self.csv {
            sim::twin::twin_row(csv, state);
        }
    }

    fn on_event(&mut self, event: &sim::TwinEvent) {
        self.events.push(event.clone());
    }

    fn on_progress(&mut self, done: usize, total: usize) {
        if let Some(bar) = &self.progress {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        }
    }
}

/// Stage 5's output: where the run ended, its peaks and recorded states, the twin's summary
/// (faults and the safety record), and why it stopped early, if it did.
pub struct Simulated {
    /// Where the twin ended (at the stop, when it stopped).
    pub end: Ended,
    /// Peaks, recorded states, events, CSV.
    pub peaks: Peaks,
    /// The twin's summary.
    pub summary: sim::RunSummary,
    /// The twin stopped on a divergence or a joint limit (the run is complete up to there).
    pub failure: Option<Error>,
}

impl Simulated {
    /// Whether the safety monitor stopped the robot.
    pub fn safety_stopped(&self) -> bool {
        self.summary.safety.as_ref().is_some_and(|s| s.stopped)
    }

    /// Whether the robot was still stopped when the run ended (a stop the plan did not resume
    /// from).
    pub fn ended_stopped(&self) -> bool {
        self.summary.safety.as_ref().is_some_and(|s| {
            let last_trip = s.events.last().map_or(f64::NEG_INFINITY, |e| e.time_s);
            s.stopped && s.resumed_s.last().is_none_or(|&r| r < last_trip)
        })
    }
}

/// The faults and safety monitor of a scenario, compiled against its plan.
pub fn supervision(
    prep: &Prepared,
    plan: &Plan,
) -> Result<(sim::FaultSchedule, Option<sim::SafetyLimits>)> {
    let s = &prep.scenario;
    let faults = sim::FaultSchedule::compile(
        &s.faults,
        plan,
        plan.duration_s() + s.simulation.hold_s,
        prep.twin_options.pin_compliance.is_some(),
    )
    .map_err(|e| Error::bad_input(format!("scenario {}: {e}", e.field())))?;
    let safety = s.safety.enabled.then(|| sim::SafetyLimits::of(&s.safety));
    Ok((faults, safety))
}

/// Stage 5: drive the twin along the plan and hold, with the scenario's faults and safety
/// monitor. An error only when the twin cannot start; a run that stops part way is returned
/// with its failure, complete up to the stop.
pub fn simulate(prep: &Prepared, plan: &Plan, progress: bool, csv: bool) -> Result<Simulated> {
    let (faults, safety) = supervision(prep, plan)?;
    let model = sim::TwinModel::new(
        prep.robot.clone(),
        prep.anatomy.clone(),
        &prep.robot.base_from_ring_home,
        TwinOptions {
            record_every: 1,
            ..prep.twin_options
        },
    )
    .map_err(Error::bad_input)?
    .with_supervision(faults, safety)
    .with_sensors(
        sim::SensorModel::of(&prep.scenario.sensors),
        Some(sim::LoadPrediction {
            anatomy: prep.anatomy.clone(),
            base_from_proximal: plan.base_from_proximal,
            ring_from_distal: plan.ring_from_distal,
            pins: prep.twin_options.pin_compliance,
        }),
    );
    let mut twin = sim::Twin::new(Arc::new(model), &prep.robot.base_from_ring_home)
        // A twin that diverges while it settles is a simulation that stopped, with its
        // diagnosis.
        .map_err(|e| {
            Error::caused(
                crate::error::ErrorKind::Stopped,
                "the twin stopped while settling",
                e,
            )
        })?;
    let trajectory = ActuatorTrajectory::from_plan(plan).check_failed("the plan's setpoints")?;
    let bar = progress.then(|| {
        let bar = indicatif::ProgressBar::new(1);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "simulating {bar:40} {percent:>3}% {elapsed_precise} eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    });
    let mut peaks = Peaks::new(plan, bar);
    if csv {
        peaks.csv = Some(sim::twin::twin_header(&prep.robot));
    }
    let duration = plan.duration_s() + prep.scenario.simulation.hold_s;
    let failure = twin
        .run(&trajectory, duration, &mut peaks)
        .err()
        .map(|e| Error::caused(crate::error::ErrorKind::Stopped, "the twin stopped", e));
    if let Some(bar) = &peaks.progress {
        bar.finish_and_clear();
    }
    if let Some(last) = peaks.last.take() {
        peaks.states.push(last);
    }
    let summary = twin.summary();
    let end = summary
        .final_state
        .as_ref()
        .map(|s| Ended {
            error: s.alignment,
            proximal_from_distal: prep.anatomy.base_from_proximal.inverse() * s.base_from_distal,
        })
        .ok_or_else(|| Error::stopped("the twin ran no step"))?;
    Ok(Simulated {
        end,
        peaks,
        summary,
        failure,
    })
}

/// Where a simulation ended.
#[derive(Debug, Clone, Copy)]
pub struct Ended {
    /// The alignment error against the intact bone.
    pub error: AlignmentError,
    /// The true distal fragment's pose in the true proximal frame.
    pub proximal_from_distal: Isometry3<f64>,
}

/// Whether an alignment error is inside the scenario's tolerance.
pub fn within_tolerance(scenario: &Scenario, e: &AlignmentError) -> bool {
    let t = &scenario.tolerance;
    e.translation_m * 1e3 <= t.translation_mm
        && e.angulation_rad.to_degrees() <= t.angulation_deg
        && e.rotation_rad.to_degrees().abs() <= t.rotation_deg
        && (e.length_m * 1e3).abs() <= t.length_mm
}

/// The budget estimate of `simulations` runs of the twin on `plan`.
pub fn estimate_simulations(
    prep: &Prepared,
    plan: &sim::Plan,
    csv: bool,
    simulations: usize,
) -> crate::pipeline::budget::RunEstimate {
    let s = &prep.scenario;
    crate::pipeline::budget::RunEstimate::of(&crate::pipeline::budget::RunCounts {
        plan_duration_s: plan.duration_s(),
        sample_rate_hz: s.plan.sample_rate_hz,
        hold_s: s.simulation.hold_s,
        step_s: prep.twin_options.dt_s,
        substeps: prep.twin_options.substeps,
        simulations,
        muscles: prep.anatomy.muscles.muscles.len(),
        pixels_per_view: u64::from(s.carm.size_px[0]) * u64::from(s.carm.size_px[1]),
        csv,
    })
}
