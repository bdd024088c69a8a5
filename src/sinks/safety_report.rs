//! The report's `faults` and `safety` parts and their lines in the run summary: what was
//! injected, what the monitor saw, how fast it stopped the robot and what the robot did after.

use serde_json::{Value, json};

use crate::error::Error;
use crate::pipeline::{Prepared, Simulated};

/// The state at the stop in report units.
fn state_json(state: &sim::TwinState) -> Value {
    let p = state.base_from_ring.translation.vector * 1e3;
    json!({
        "time_s": state.time_s,
        "ring_position_mm": [p.x, p.y, p.z],
        "setpoints": state.setpoints,
        "actuator_efforts": state.actuator_efforts,
        "bone_force_n": state.bone_force_n,
        "muscle_total_n": state.total_muscle_tension_n(),
        "alignment_error": crate::sinks::report::error_json(&state.alignment),
    })
}

/// The report's `safety`: whether the monitor was on and stopped the robot, its limits, each
/// crossing, the stop's timing, the state there and the efforts after it.
pub fn safety_json(prep: &Prepared, simulated: &Simulated) -> Value {
    let summary = &simulated.summary;
    let Some(record) = &summary.safety else {
        return json!({ "enabled": false, "stopped": false, "events": [] });
    };
    let first_crossing = record.events.iter().map(|e| e.time_s).reduce(f64::min);
    let first_fault = summary.faults.iter().map(|f| f.time_s).reduce(f64::min);
    let time_to_stop = first_crossing
        .zip(record.stop_completed_s)
        .map(|(c, s)| s - c);
    let peaks: serde_json::Map<String, Value> = record
        .peak_ratio
        .iter()
        .map(|(t, r)| (t.name().to_string(), json!(r)))
        .collect();
    json!({
        "enabled": true,
        "stopped": record.stopped,
        "limits": prep.scenario.safety,
        "sensors": prep.scenario.sensors,
        "peak_pin_load_departure_n": record.pin_load_departure_n,
        "events": record.events,
        "first_crossing_s": first_crossing,
        "stop_completed_s": record.stop_completed_s,
        "held_at_stop": record.held_at_stop,
        "time_to_stop_s": time_to_stop,
        "fault_to_stop_s": first_fault.zip(record.stop_completed_s).map(|(f, s)| s - f),
        "resumed_s": record.resumed_s,
        "peak_effort_ratio_during_stop": record.peak_effort_ratio_during_stop,
        "peak_effort_ratio_after_stop": record.peak_effort_ratio_after_stop,
        "peak_after_stop_actuator": record.peak_after_stop_actuator,
        "slip_after_stop": slip_json(prep, &record.slip_after_stop),
        "peak_ratio_to_limit_while_watching": peaks,
        "peak_bone_force_n": summary.peak_bone_force_n,
        "state_at_stop": summary.state_at_stop.as_ref().map(state_json),
    })
}

/// How far each drive moved after the stop ended, by name, in mm or deg.
fn slip_json(prep: &Prepared, slip: &[f64; robot_model::ACTUATOR_COUNT]) -> Value {
    let mut out = serde_json::Map::new();
    for ((spec, id), &value) in prep
        .robot
        .actuators()
        .iter()
        .zip(robot_model::ActuatorId::ALL)
        .zip(slip)
    {
        let (unit, shown) = match id.kind {
            robot_model::ActuatorKind::Swing => ("deg", value.to_degrees()),
            robot_model::ActuatorKind::Extend => ("mm", value * 1e3),
        };
        out.insert(format!("{}_{unit}", spec.name), json!(shown));
    }
    Value::Object(out)
}

/// The run's failure when the monitor stopped it (exit 1, also when the plan resumed after),
/// naming the first crossing.
pub fn stop_failure(simulated: &Simulated) -> Option<Error> {
    let record = simulated.summary.safety.as_ref()?;
    let first = record.events.first()?;
    if !record.stopped {
        return None;
    }
    let (value, limit, unit) = first.in_display_units();
    Some(Error::stopped(format!(
        "the safety monitor stopped the robot at {:.3} s: {} of {} was {value:.3} {unit}, over its limit {limit:.3} {unit} ({})",
        first.time_s,
        first.trigger.name(),
        first.subject,
        first.trigger.meaning(),
    )))
}

/// Lines for the run summary: the faults and the stop.
pub fn summary_lines(report: &Value) -> Vec<String> {
    let mut out = Vec::new();
    for f in report["faults"].as_array().into_iter().flatten() {
        out.push(format!(
            "fault at {:.3} s: {} on {}",
            f["time_s"].as_f64().unwrap_or(f64::NAN),
            f["kind"].as_str().unwrap_or("?"),
            f["subject"].as_str().unwrap_or("?")
        ));
    }
    let safety = &report["safety"];
    if safety["stopped"].as_bool() == Some(true) {
        let first = &safety["events"][0];
        out.push(format!(
            "safety stop: {} of {} over its limit at {:.3} s; stopped {:.1} ms later; after the stop the largest effort was {:.1} % of its rating ({})",
            first["trigger"].as_str().unwrap_or("?"),
            first["subject"].as_str().unwrap_or("?"),
            first["time_s"].as_f64().unwrap_or(f64::NAN),
            safety["time_to_stop_s"].as_f64().unwrap_or(f64::NAN) * 1e3,
            safety["peak_effort_ratio_after_stop"].as_f64().unwrap_or(f64::NAN) * 100.0,
            safety["peak_after_stop_actuator"].as_str().unwrap_or("none"),
        ));
    }
    out
}
