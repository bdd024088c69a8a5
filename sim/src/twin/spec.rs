//! The scenario file's `[[fault]]` entries and `[safety]` section: what goes wrong during a run,
//! and the limits of the safety monitor that must stop the robot when it does. File units
//! (s, mm, deg, N) in the field names; [`crate::twin::fault`] and [`crate::twin::safety`] compile them to SI.

use robot_model::{ActuatorId, ActuatorKind};
use serde::{Deserialize, Serialize};

use crate::plan::planner::StepKind;

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FaultKindChoice {
    /// A joint locks where it is (a jammed gearbox or screw): `actuator`.
    ActuatorStall,
    /// A drive's force limit drops to `fraction` of its rating: `actuator`, `fraction`.
    ActuatorWeak,
    /// The controller believes a position off by `offset_mm`/`offset_deg`, growing by
    /// `drift_mm_per_s`/`drift_deg_per_s`: `actuator`.
    EncoderOffset,
    /// Muscle tone times `factor`, ramped over `ramp_s`.
    MuscleSpasm,
    /// The distal pins' stiffness drops to `fraction`, ramped over `ramp_s` (needs
    /// `pins.compliant = true`).
    PinLoosening,
    /// A force `force_n` (base frame) on the fragment or the ring (`on`) for `duration_s`.
    ExternalPush,
    /// The drives go limp; with `brakes = true` the holding brakes engage.
    PowerLoss,
}

impl FaultKindChoice {
    /// The name in scenario files and reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::ActuatorStall => "actuator_stall",
            Self::ActuatorWeak => "actuator_weak",
            Self::EncoderOffset => "encoder_offset",
            Self::MuscleSpasm => "muscle_spasm",
            Self::PinLoosening => "pin_loosening",
            Self::ExternalPush => "external_push",
            Self::PowerLoss => "power_loss",
        }
    }

    /// Every kind, in file order.
    pub const ALL: [Self; 7] = [
        Self::ActuatorStall,
        Self::ActuatorWeak,
        Self::EncoderOffset,
        Self::MuscleSpasm,
        Self::PinLoosening,
        Self::ExternalPush,
        Self::PowerLoss,
    ];

    /// The kind-specific fields this kind needs, and those it may have.
    fn fields(self) -> (&'static [&'static str], &'static [&'static str]) {
        match self {
            Self::ActuatorStall => (&["actuator"], &[]),
            Self::ActuatorWeak => (&["actuator", "fraction"], &[]),
            Self::EncoderOffset => (
                &["actuator"],
                &[
                    "offset_mm",
                    "offset_deg",
                    "drift_mm_per_s",
                    "drift_deg_per_s",
                ],
            ),
            Self::MuscleSpasm => (&["factor"], &["ramp_s"]),
            Self::PinLoosening => (&["fraction"], &["ramp_s"]),
            Self::ExternalPush => (&["force_n", "on", "duration_s"], &[]),
            Self::PowerLoss => (&["brakes"], &[]),
        }
    }
}

/// Where an external push acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PushTarget {
    /// The distal fragment (through the pins to the ring).
    Fragment,
    /// The moving ring.
    Ring,
}

/// An actuator by name: arm 1 to 3, swing or extend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
#[allow(missing_docs)]
pub enum ActuatorChoice {
    Arm1Swing,
    Arm1Extend,
    Arm2Swing,
    Arm2Extend,
    Arm3Swing,
    Arm3Extend,
}

impl ActuatorChoice {
    /// The actuator it names.
    pub fn id(self) -> ActuatorId {
        let (arm, kind) = match self {
            Self::Arm1Swing => (0, ActuatorKind::Swing),
            Self::Arm1Extend => (0, ActuatorKind::Extend),
            Self::Arm2Swing => (1, ActuatorKind::Swing),
            Self::Arm2Extend => (1, ActuatorKind::Extend),
            Self::Arm3Swing => (2, ActuatorKind::Swing),
            Self::Arm3Extend => (2, ActuatorKind::Extend),
        };
        ActuatorId { arm, kind }
    }

    /// The choice naming `id`.
    pub fn of(id: ActuatorId) -> Self {
        match (id.arm, id.kind) {
            (0, ActuatorKind::Swing) => Self::Arm1Swing,
            (0, ActuatorKind::Extend) => Self::Arm1Extend,
            (1, ActuatorKind::Swing) => Self::Arm2Swing,
            (1, ActuatorKind::Extend) => Self::Arm2Extend,
            (_, ActuatorKind::Swing) => Self::Arm3Swing,
            (_, ActuatorKind::Extend) => Self::Arm3Extend,
        }
    }
}

/// `[[fault]]`: one fault, its start, duration and parameters. Give the start as `at_s`, or as
/// `in_step` with `step_fraction`. Only the fields of its `kind` are allowed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FaultEntry {
    /// What goes wrong.
    pub kind: FaultKindChoice,
    /// Start, s after the plan starts (t = 0).
    pub at_s: Option<f64>,
    /// Start in this plan step, `step_fraction` of the way through it.
    pub in_step: Option<StepKind>,
    /// 0 to 1 (default 0.5), with `in_step`.
    pub step_fraction: Option<f64>,
    /// How long the fault lasts, s (default: to the end of the run; required for a push).
    pub duration_s: Option<f64>,
    /// The faulty actuator (stall, weak, encoder offset).
    pub actuator: Option<ActuatorChoice>,
    /// Weak: the force limit left, of the rating; pin loosening: the stiffness left (0 to 1).
    pub fraction: Option<f64>,
    /// Encoder offset of an extend actuator, mm.
    pub offset_mm: Option<f64>,
    /// Encoder offset of a swing actuator, deg.
    pub offset_deg: Option<f64>,
    /// Encoder drift of an extend actuator, mm/s.
    pub drift_mm_per_s: Option<f64>,
    /// Encoder drift of a swing actuator, deg/s.
    pub drift_deg_per_s: Option<f64>,
    /// Muscle spasm: tone times this.
    pub factor: Option<f64>,
    /// Spasm or loosening: ramp time to full effect (and back at the end), s (default 0).
    pub ramp_s: Option<f64>,
    /// Push force, base frame, N.
    pub force_n: Option<[f64; 3]>,
    /// What the push acts on.
    pub on: Option<PushTarget>,
    /// Power loss: whether the holding brakes engage.
    pub brakes: Option<bool>,
}

/// A `[[fault]]` entry that is inconsistent: a field its kind does not take, or one it needs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("fault[{index}] ({kind}): {problem}")]
pub struct FaultEntryError {
    /// Which entry, 0-based in file order.
    pub index: usize,
    /// Its kind.
    pub kind: &'static str,
    /// The field at fault (for the line), `fault[k].field`.
    pub field: String,
    /// What is wrong and what is allowed.
    pub problem: String,
}

/// The timing fields every kind takes.
const TIMING: [&str; 4] = ["at_s", "in_step", "step_fraction", "duration_s"];

impl FaultEntry {
    /// An entry of `kind` starting at `at_s` with none of its other fields set.
    pub fn new(kind: FaultKindChoice, at_s: f64) -> Self {
        Self {
            kind,
            at_s: Some(at_s),
            in_step: None,
            step_fraction: None,
            duration_s: None,
            actuator: None,
            fraction: None,
            offset_mm: None,
            offset_deg: None,
            drift_mm_per_s: None,
            drift_deg_per_s: None,
            factor: None,
            ramp_s: None,
            force_n: None,
            on: None,
            brakes: None,
        }
    }

    /// The kind-specific fields that are set, by name.
    fn set_fields(&self) -> Vec<&'static str> {
        let mut out = Vec::new();
        let mut set = |name: &'static str, is: bool| {
            if is {
                out.push(name);
            }
        };
        set("actuator", self.actuator.is_some());
        set("fraction", self.fraction.is_some());
        set("offset_mm", self.offset_mm.is_some());
        set("offset_deg", self.offset_deg.is_some());
        set("drift_mm_per_s", self.drift_mm_per_s.is_some());
        set("drift_deg_per_s", self.drift_deg_per_s.is_some());
        set("factor", self.factor.is_some());
        set("ramp_s", self.ramp_s.is_some());
        set("force_n", self.force_n.is_some());
        set("on", self.on.is_some());
        set("brakes", self.brakes.is_some());
        set("duration_s", self.duration_s.is_some());
        out
    }

    /// Check that the entry has what its kind needs and nothing it does not take.
    pub fn check(&self, index: usize) -> Result<(), FaultEntryError> {
        let kind = self.kind.name();
        let fail = |field: &str, problem: String| FaultEntryError {
            index,
            kind,
            field: format!("fault[{index}].{field}"),
            problem,
        };
        let (needed, optional) = self.kind.fields();
        let allowed: Vec<&str> = TIMING
            .iter()
            .chain(needed)
            .chain(optional)
            .copied()
            .collect();
        let set = self.set_fields();
        for field in &set {
            if !allowed.contains(field) {
                return Err(fail(
                    field,
                    format!(
                        "`{field}` does not apply to {kind}; it takes {}",
                        allowed.join(", ")
                    ),
                ));
            }
        }
        for field in needed {
            if !set.contains(field) {
                return Err(fail(
                    "kind",
                    format!("{kind} needs `{field}`; it takes {}", allowed.join(", ")),
                ));
            }
        }
        match (self.at_s, self.in_step) {
            (Some(_), Some(_)) => {
                return Err(fail(
                    "in_step",
                    "give the start as `at_s` or as `in_step` (with `step_fraction`), not both"
                        .into(),
                ));
            }
            (None, None) => {
                return Err(fail(
                    "kind",
                    "the fault needs a start: `at_s` (s after the plan starts) or `in_step` \
                     (distract, angulate, translate, rotate, approach) with `step_fraction`"
                        .into(),
                ));
            }
            _ => {}
        }
        if self.step_fraction.is_some() && self.in_step.is_none() {
            return Err(fail(
                "step_fraction",
                "`step_fraction` goes with `in_step`".into(),
            ));
        }
        if self.kind == FaultKindChoice::EncoderOffset
            && let Some(id) = self.actuator.map(ActuatorChoice::id)
        {
            let (own, other) = match id.kind {
                ActuatorKind::Swing => (
                    ["offset_deg", "drift_deg_per_s"],
                    ["offset_mm", "drift_mm_per_s"],
                ),
                ActuatorKind::Extend => (
                    ["offset_mm", "drift_mm_per_s"],
                    ["offset_deg", "drift_deg_per_s"],
                ),
            };
            if let Some(field) = other.iter().find(|f| set.contains(f)) {
                return Err(fail(
                    field,
                    format!(
                        "`{field}` is in the wrong unit for a {} actuator; use {}",
                        match id.kind {
                            ActuatorKind::Swing => "swing",
                            ActuatorKind::Extend => "extend",
                        },
                        own.join(" or ")
                    ),
                ));
            }
            if !own.iter().any(|f| set.contains(f)) {
                return Err(fail(
                    "kind",
                    format!("an encoder offset needs {}", own.join(" or ")),
                ));
            }
        }
        Ok(())
    }
}

/// IEC 60204-1 stop categories.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum StopCategory {
    /// Category 0: power off the drives and apply the brakes at once (an uncontrolled stop).
    #[serde(rename = "category_0")]
    Category0,
    /// Category 1: a controlled stop along the path, then power off and brakes.
    #[serde(rename = "category_1")]
    Category1,
    /// Category 2: a controlled stop along the path, then hold under power.
    #[serde(rename = "category_2")]
    Category2,
}

/// `[safety]`: the safety monitor's limits and how it stops the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySection {
    /// Watch the run (default true).
    pub enabled: bool,
    /// Stop when an actuator's effort passes this fraction of its rating (default 0.95).
    pub effort_fraction: f64,
    /// Stop when an extend actuator is this far from its setpoint, mm (default 0.5: half the
    /// default alignment tolerance, past which the path can no longer deliver it).
    pub tracking_error_mm: f64,
    /// Stop when a swing actuator is this far from its setpoint, deg (default 0.5, likewise).
    pub tracking_error_deg: f64,
    /// Stop when an actuator moves faster than this fraction of its rated speed (default 1.5).
    pub velocity_fraction: f64,
    /// The force the bone must never carry, N (default 600; see the README).
    pub bone_force_n: f64,
    /// Stop when the force on the bone passes this fraction of `bone_force_n` (default 0.9), so
    /// that the stop can end before the limit itself is reached (as `effort_fraction` does for
    /// the ratings).
    pub bone_force_fraction: f64,
    /// The margin a plan's quasi-static pull on the bone and its efforts keep under the trip
    /// levels (`bone_force_fraction` of `bone_force_n`, `effort_fraction` of the ratings) in the
    /// pre-flight checks, a fraction of the load (default 0: from the same poses the twin's
    /// dynamic pull is the quasi-static one, 519.2 against 519.8 N on the default; what the
    /// imaging's pose error adds is not derived, see the README). A plan that needs more is
    /// refused before it runs.
    pub preflight_margin_fraction: f64,
    /// How the robot stops (default category_1).
    pub stop_category: StopCategory,
    /// Length of a controlled stop, ms (default 20).
    pub stop_ramp_ms: f64,
    /// Time the holding brakes take from the power cut to their full holding effort, ms
    /// (default 10; their friction rises linearly over it).
    pub brake_engage_ms: f64,
    /// A brake holds this times its actuator's rating and slips above it (default 1: the
    /// brakes sit on the motors, so what they hold goes through the drives' transmissions,
    /// and a brake that held more would load a drive past its rating).
    pub brake_holding_ratio: f64,
    /// Resume the plan once every fault has cleared and the limits hold again (default false).
    pub resume_after_clear: bool,
    /// How long the limits must hold before resuming, s (default 0.5).
    pub resume_delay_s: f64,
    /// How long the simulation goes on after a stop that is not resumed, s (default 1).
    pub run_after_stop_s: f64,
}

impl Default for SafetySection {
    fn default() -> Self {
        Self {
            enabled: true,
            effort_fraction: 0.95,
            tracking_error_mm: 0.5,
            tracking_error_deg: 0.5,
            velocity_fraction: 1.5,
            bone_force_n: 600.0,
            bone_force_fraction: 0.9,
            preflight_margin_fraction: 0.0,
            stop_category: StopCategory::Category1,
            stop_ramp_ms: 20.0,
            brake_engage_ms: 10.0,
            brake_holding_ratio: 1.0,
            resume_after_clear: false,
            resume_delay_s: 0.5,
            run_after_stop_s: 1.0,
        }
    }
}
