//! What happens during a run besides its states: faults starting and ending, safety limits
//! crossed, stops ending and plans resuming, each with a level and a line of text for logs.

use robot_model::ActuatorId;

use crate::twin::safety::SafetyEvent;
use crate::twin::spec::{FaultKindChoice, StopCategory};

/// One event of a run.
#[derive(Debug, Clone, PartialEq)]
pub enum TwinEvent {
    /// A fault started (or ended).
    Fault {
        /// s.
        time_s: f64,
        /// Its kind.
        kind: FaultKindChoice,
        /// What it acts on.
        subject: String,
        /// The actuator it acts on, if one.
        actuator: Option<ActuatorId>,
        /// Started, else ended.
        started: bool,
    },
    /// A safety limit was crossed and the monitor tripped a stop.
    Safety(SafetyEvent),
    /// A stop ended: brakes engaged, or holding.
    Stopped {
        /// s.
        time_s: f64,
        /// How it stopped.
        category: StopCategory,
    },
    /// The plan resumed after a cleared fault.
    Resumed {
        /// s.
        time_s: f64,
    },
}

/// How serious an event is, for logs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventLevel {
    /// Normal operation.
    Info,
    /// Something is wrong.
    Warn,
    /// A safety stop.
    Error,
}

impl TwinEvent {
    /// When it happened, s.
    pub fn time_s(&self) -> f64 {
        match self {
            TwinEvent::Fault { time_s, .. }
            | TwinEvent::Stopped { time_s, .. }
            | TwinEvent::Resumed { time_s } => *time_s,
            TwinEvent::Safety(e) => e.time_s,
        }
    }

    /// How serious it is.
    pub fn level(&self) -> EventLevel {
        match self {
            TwinEvent::Fault { started: true, .. } => EventLevel::Warn,
            TwinEvent::Safety(_) | TwinEvent::Stopped { .. } => EventLevel::Error,
            _ => EventLevel::Info,
        }
    }

    /// One line of text.
    pub fn message(&self) -> String {
        match self {
            TwinEvent::Fault {
                kind,
                subject,
                started,
                ..
            } => format!(
                "fault {} {}: {subject}",
                kind.name(),
                if *started { "starts" } else { "ends" }
            ),
            TwinEvent::Safety(e) => {
                let (value, limit, unit) = e.in_display_units();
                format!(
                    "safety stop: {} of {} is {value:.3} {unit}, over its limit {limit:.3} {unit}",
                    e.trigger.name(),
                    e.subject,
                )
            }
            TwinEvent::Stopped { category, .. } => format!(
                "stopped ({})",
                match category {
                    StopCategory::Category0 => "category 0: power off, brakes",
                    StopCategory::Category1 => "category 1: controlled stop, then brakes",
                    StopCategory::Category2 => "category 2: controlled stop, holding",
                }
            ),
            TwinEvent::Resumed { .. } => "plan resumed after the fault cleared".into(),
        }
    }
}
