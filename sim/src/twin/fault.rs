//! Injected faults: the scenario's `[[fault]]` entries compiled to SI with their start and end
//! times, and how each acts on what the controller senses and on the plant's inputs. The
//! schedule is part of the shared model; what a run has seen of it is in [`FaultState`].

use nalgebra::Vector3;
use robot_model::{ACTUATOR_COUNT, ActuatorId, ActuatorKind, RobotModel};
use serde::Serialize;

use crate::plan::planner::Plan;
use crate::twin::control::Sensed;
use crate::twin::input::{Drive, PlantInput};
use crate::twin::spec::{FaultEntry, FaultKindChoice, PushTarget};

/// What a fault does, in SI.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FaultEffect {
    /// The joint locks where it is.
    ActuatorStall {
        /// Which.
        actuator: ActuatorId,
    },
    /// The drive's force limit drops to `fraction` of its rating.
    ActuatorWeak {
        /// Which.
        actuator: ActuatorId,
        /// 0 to 1.
        fraction: f64,
    },
    /// The encoder reads `offset + drift (t - start)` more than the joint's true value.
    EncoderOffset {
        /// Which.
        actuator: ActuatorId,
        /// rad or m.
        offset: f64,
        /// rad/s or m/s.
        drift_per_s: f64,
    },
    /// Muscle tone times `factor`, ramped in (and out) over `ramp_s`.
    MuscleSpasm {
        /// Tone multiplier.
        factor: f64,
        /// s.
        ramp_s: f64,
    },
    /// The pins' stiffness drops to `fraction`, ramped in over `ramp_s`.
    PinLoosening {
        /// 0 to 1.
        fraction: f64,
        /// s.
        ramp_s: f64,
    },
    /// A force on the fragment or the ring.
    ExternalPush {
        /// Base frame, N.
        force_n: Vector3<f64>,
        /// What it acts on.
        on: PushTarget,
    },
    /// Every drive limp; the brakes engage when `brakes`.
    PowerLoss {
        /// Whether the holding brakes engage.
        brakes: bool,
    },
}

impl FaultEffect {
    /// The kind's name.
    pub fn kind(&self) -> FaultKindChoice {
        match self {
            Self::ActuatorStall { .. } => FaultKindChoice::ActuatorStall,
            Self::ActuatorWeak { .. } => FaultKindChoice::ActuatorWeak,
            Self::EncoderOffset { .. } => FaultKindChoice::EncoderOffset,
            Self::MuscleSpasm { .. } => FaultKindChoice::MuscleSpasm,
            Self::PinLoosening { .. } => FaultKindChoice::PinLoosening,
            Self::ExternalPush { .. } => FaultKindChoice::ExternalPush,
            Self::PowerLoss { .. } => FaultKindChoice::PowerLoss,
        }
    }

    /// The actuator it acts on, if one.
    pub fn actuator(&self) -> Option<ActuatorId> {
        match *self {
            Self::ActuatorStall { actuator }
            | Self::ActuatorWeak { actuator, .. }
            | Self::EncoderOffset { actuator, .. } => Some(actuator),
            _ => None,
        }
    }

    /// What it acts on, named as in the report: an actuator's joint, the muscles, the pins, the
    /// fragment or ring, or every drive.
    pub fn subject(&self, robot: &RobotModel) -> String {
        match self {
            _ if self.actuator().is_some() => self
                .actuator()
                .map(|id| robot.actuator(id).name.clone())
                .unwrap_or_default(),
            Self::MuscleSpasm { .. } => "muscles".into(),
            Self::PinLoosening { .. } => "distal pins".into(),
            Self::ExternalPush {
                on: PushTarget::Fragment,
                ..
            } => "distal fragment".into(),
            Self::ExternalPush { .. } => "moving ring".into(),
            _ => "all drives".into(),
        }
    }
}

/// One fault with its time window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Fault {
    /// What it does.
    pub effect: FaultEffect,
    /// When it starts, s after the plan starts.
    pub start_s: f64,
    /// When it ends, s (infinite: never).
    pub end_s: f64,
}

impl Fault {
    /// How far in it is at `t`: 0 before and after, else the ramp's share (1 without a ramp).
    fn level(&self, t: f64, ramp_s: f64) -> f64 {
        if t < self.start_s || t >= self.end_s {
            return 0.0;
        }
        if ramp_s <= 0.0 {
            return 1.0;
        }
        let rise = (t - self.start_s) / ramp_s;
        let fall = (self.end_s - t) / ramp_s;
        rise.min(fall).clamp(0.0, 1.0)
    }

    /// Whether it acts at `t`.
    pub fn active(&self, t: f64) -> bool {
        (self.start_s..self.end_s).contains(&t)
    }
}

/// Why a fault entry cannot be compiled.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultError {
    /// Inconsistent fields.
    #[error(transparent)]
    Entry(#[from] crate::twin::spec::FaultEntryError),
    /// A pin fault without compliant pins.
    #[error(
        "fault[{index}] (pin_loosening): the pins are rigid; set `pins.compliant = true` to let them give way"
    )]
    RigidPins {
        /// Which entry.
        index: usize,
    },
    /// The start is after the run ends.
    #[error(
        "fault[{index}] ({kind}): it starts at {start_s:.3} s, after the run ends at {end_s:.3} s; \
         allowed is 0 to {end_s:.3} s"
    )]
    AfterTheRun {
        /// Which entry.
        index: usize,
        /// Its kind.
        kind: &'static str,
        /// s.
        start_s: f64,
        /// s.
        end_s: f64,
    },
}

impl FaultError {
    /// The field of the entry to point at (`fault[k].field`).
    pub fn field(&self) -> String {
        match self {
            Self::Entry(e) => e.field.clone(),
            Self::RigidPins { index } => format!("fault[{index}].kind"),
            Self::AfterTheRun { index, .. } => format!("fault[{index}].at_s"),
        }
    }
}

/// The faults of a run, in file order (immutable, shared).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct FaultSchedule {
    /// Every fault.
    pub faults: Vec<Fault>,
}

impl FaultSchedule {
    /// Compile `entries` against `plan` (step starts) for a run of `run_s` seconds, with the
    /// pins compliant or not.
    pub fn compile(
        entries: &[FaultEntry],
        plan: &Plan,
        run_s: f64,
        compliant_pins: bool,
    ) -> Result<Self, FaultError> {
        let mut faults = Vec::with_capacity(entries.len());
        for (index, e) in entries.iter().enumerate() {
            e.check(index)?;
            let start_s = match (e.at_s, e.in_step) {
                (Some(t), _) => t,
                (None, Some(kind)) => {
                    let fraction = e.step_fraction.unwrap_or(0.5);
                    plan.steps
                        .iter()
                        .find(|s| s.kind == kind)
                        .map_or(0.0, |s| s.start_s + fraction * (s.end_s - s.start_s))
                }
                (None, None) => 0.0,
            };
            if start_s > run_s {
                return Err(FaultError::AfterTheRun {
                    index,
                    kind: e.kind.name(),
                    start_s,
                    end_s: run_s,
                });
            }
            let actuator = e.actuator.map(|a| a.id());
            let need = |a: Option<ActuatorId>| a.unwrap_or(ActuatorId::ALL[0]);
            let effect = match e.kind {
                FaultKindChoice::ActuatorStall => FaultEffect::ActuatorStall {
                    actuator: need(actuator),
                },
                FaultKindChoice::ActuatorWeak => FaultEffect::ActuatorWeak {
                    actuator: need(actuator),
                    fraction: e.fraction.unwrap_or(1.0),
                },
                FaultKindChoice::EncoderOffset => {
                    let id = need(actuator);
                    let (offset, drift) = match id.kind {
                        ActuatorKind::Swing => (
                            e.offset_deg.unwrap_or(0.0).to_radians(),
                            e.drift_deg_per_s.unwrap_or(0.0).to_radians(),
                        ),
                        ActuatorKind::Extend => (
                            e.offset_mm.unwrap_or(0.0) * 1e-3,
                            e.drift_mm_per_s.unwrap_or(0.0) * 1e-3,
                        ),
                    };
                    FaultEffect::EncoderOffset {
                        actuator: id,
                        offset,
                        drift_per_s: drift,
                    }
                }
                FaultKindChoice::MuscleSpasm => FaultEffect::MuscleSpasm {
                    factor: e.factor.unwrap_or(1.0),
                    ramp_s: e.ramp_s.unwrap_or(0.0),
                },
                FaultKindChoice::PinLoosening => {
                    if !compliant_pins {
                        return Err(FaultError::RigidPins { index });
                    }
                    FaultEffect::PinLoosening {
                        fraction: e.fraction.unwrap_or(1.0),
                        ramp_s: e.ramp_s.unwrap_or(0.0),
                    }
                }
                FaultKindChoice::ExternalPush => FaultEffect::ExternalPush {
                    force_n: Vector3::from(e.force_n.unwrap_or_default()),
                    on: e.on.unwrap_or(PushTarget::Fragment),
                },
                FaultKindChoice::PowerLoss => FaultEffect::PowerLoss {
                    brakes: e.brakes.unwrap_or(true),
                },
            };
            faults.push(Fault {
                effect,
                start_s,
                end_s: e.duration_s.map_or(f64::INFINITY, |d| start_s + d),
            });
        }
        Ok(Self { faults })
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// The encoder error of each actuator at `t`, rad or m, and its rate.
    fn encoder_errors(&self, t: f64) -> ([f64; ACTUATOR_COUNT], [f64; ACTUATOR_COUNT]) {
        let mut offset = [0.0; ACTUATOR_COUNT];
        let mut rate = [0.0; ACTUATOR_COUNT];
        for f in &self.faults {
            if let FaultEffect::EncoderOffset {
                actuator,
                offset: o,
                drift_per_s,
            } = f.effect
                && f.active(t)
            {
                offset[actuator.index()] += o + drift_per_s * (t - f.start_s);
                rate[actuator.index()] += drift_per_s;
            }
        }
        (offset, rate)
    }

    /// What the encoders report at `t` for true joint values `positions`.
    pub fn sense(&self, t: f64, positions: &[f64; ACTUATOR_COUNT]) -> [f64; ACTUATOR_COUNT] {
        let (offset, _) = self.encoder_errors(t);
        std::array::from_fn(|k| positions[k] + offset[k])
    }

    /// Whether every fault has ended by `t` (none lasts for ever, and none is still on).
    pub fn all_cleared(&self, t: f64) -> bool {
        self.faults.iter().all(|f| f.end_s <= t)
    }

    /// Turn the controller's drive commands (encoder coordinates) for the step from `t0` to
    /// `t1` into the plant's input: the encoders' errors taken out of the targets, then each
    /// active fault's effect on the drives, loads, tone and pins.
    ///
    /// `joint_side` gives, for drives with a joint-side encoder, how far their two encoders
    /// may disagree (rad or m): a drive whose motor encoder is further off than that closes
    /// on its joint-side encoder instead (a dual-loop drive checks them against each other
    /// at its own rate), so the error never reaches its servo.
    pub fn actuate(
        &self,
        robot: &RobotModel,
        t0: f64,
        t1: f64,
        brake_spec: &crate::twin::brakes::Brakes,
        joint_side: Option<[f64; ACTUATOR_COUNT]>,
        drives: [Drive; ACTUATOR_COUNT],
    ) -> PlantInput {
        let mut input = PlantInput::idle();
        let (mut e0, mut rate) = self.encoder_errors(t0);
        let (mut e1, _) = self.encoder_errors(t1);
        if let Some(bound) = joint_side {
            for k in 0..ACTUATOR_COUNT {
                if e0[k].abs() > bound[k] || e1[k].abs() > bound[k] {
                    (e0[k], e1[k], rate[k]) = (0.0, 0.0, 0.0);
                }
            }
        }
        input.drives = std::array::from_fn(|k| match drives[k] {
            Drive::Servo {
                target_start,
                target_end,
                rate: r,
                stiffness,
                damping,
                max_effort,
            } => Drive::Servo {
                // The servo closes on the encoder: k (target - (q + e)) = k ((target - e) - q).
                target_start: target_start - e0[k],
                target_end: target_end - e1[k],
                rate: r - rate[k],
                stiffness,
                damping,
                max_effort,
            },
            other => other,
        });
        for f in &self.faults {
            if !f.active(t1) {
                continue;
            }
            match f.effect {
                FaultEffect::ActuatorStall { actuator } => {
                    input.drives[actuator.index()] = Drive::Jammed;
                }
                FaultEffect::ActuatorWeak { actuator, fraction } => {
                    if let Drive::Servo { max_effort, .. } = &mut input.drives[actuator.index()] {
                        *max_effort =
                            max_effort.min(fraction * robot.actuator(actuator).effort_rating);
                    }
                }
                FaultEffect::EncoderOffset { .. } => {}
                FaultEffect::MuscleSpasm { factor, ramp_s } => {
                    input.muscle_tone *= 1.0 + (factor - 1.0) * f.level(t1, ramp_s);
                }
                FaultEffect::PinLoosening { fraction, ramp_s } => {
                    input.pin_stiffness_scale *= 1.0 - (1.0 - fraction) * f.level(t1, ramp_s);
                }
                FaultEffect::ExternalPush { force_n, on } => {
                    let w = match on {
                        PushTarget::Fragment => &mut input.fragment_wrench,
                        PushTarget::Ring => &mut input.ring_wrench,
                    };
                    w.force_n += force_n;
                }
                FaultEffect::PowerLoss { brakes } => {
                    for (k, drive) in input.drives.iter_mut().enumerate() {
                        if *drive == Drive::Jammed {
                            continue;
                        }
                        *drive = if brakes {
                            // The brakes engage from the power cut.
                            Drive::Brake {
                                holding_effort: brake_spec.holding(
                                    robot.actuator(ActuatorId::ALL[k]).effort_rating,
                                    t1 - f.start_s,
                                ),
                            }
                        } else {
                            Drive::Limp
                        };
                    }
                }
            }
        }
        input
    }

    /// The extra wrench on the fragment at `t` (what a pin force sensor also carries), N.
    pub fn fragment_push_n(&self, t: f64) -> Vector3<f64> {
        self.faults
            .iter()
            .filter(|f| f.active(t))
            .filter_map(|f| match f.effect {
                FaultEffect::ExternalPush {
                    force_n,
                    on: PushTarget::Fragment,
                } => Some(force_n),
                _ => None,
            })
            .sum()
    }
}

/// One fault as the report lists it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultRecord {
    /// When it started, s.
    pub time_s: f64,
    /// When it ended, s (`None`: it lasted to the end of the run).
    pub end_s: Option<f64>,
    /// Its kind.
    pub kind: FaultKindChoice,
    /// What it acted on.
    pub subject: String,
}

/// What a run has seen of its faults.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultState {
    /// Per fault: whether it has started.
    started: Vec<bool>,
    /// Per fault: whether it has ended.
    ended: Vec<bool>,
}

/// A fault starting or ending at a step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultChange {
    /// Index in the schedule.
    pub index: usize,
    /// Whether it started (else it ended).
    pub started: bool,
}

impl FaultState {
    /// The faults that start or end in the step ending at `t1`.
    pub fn changes(&mut self, schedule: &FaultSchedule, t1: f64) -> Vec<FaultChange> {
        let n = schedule.faults.len();
        self.started.resize(n, false);
        self.ended.resize(n, false);
        let mut out = Vec::new();
        for (index, f) in schedule.faults.iter().enumerate() {
            if !self.started[index] && t1 >= f.start_s {
                self.started[index] = true;
                out.push(FaultChange {
                    index,
                    started: true,
                });
            }
            if self.started[index] && !self.ended[index] && t1 >= f.end_s {
                self.ended[index] = true;
                out.push(FaultChange {
                    index,
                    started: false,
                });
            }
        }
        out
    }
}

/// The drives' own sensors after a step at `t`: the encoders through the faults and the
/// efforts as measured (the extra sensors of [`crate::twin::sensors`] are read by the twin).
pub fn sensed(
    schedule: &FaultSchedule,
    t: f64,
    positions: &[f64; ACTUATOR_COUNT],
    efforts: &[f64; ACTUATOR_COUNT],
) -> Sensed {
    Sensed {
        time_s: t,
        positions: schedule.sense(t, positions),
        joint_positions: None,
        efforts: *efforts,
        pin_force_in_base_n: None,
        current_limits: [None; ACTUATOR_COUNT],
    }
}
