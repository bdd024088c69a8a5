//! The safety monitor: a component beside the controller that watches only what the robot's own
//! sensors report (both encoders, motor efforts, an optional force/torque sensor, and the load
//! the plan predicts) against the scenario's
//! `[safety]` limits, and stops the robot in the chosen IEC 60204-1 category when one is
//! crossed; optionally it resumes the plan once the faults have cleared.

use nalgebra::{Isometry3, Vector3};
use robot_model::{ACTUATOR_COUNT, ActuatorId, ActuatorKind, RobotModel};
use serde::Serialize;

use crate::anatomy::muscles::MuscleState;
use crate::twin::control::Sensed;
use crate::twin::input::Drive;
use crate::twin::sensors::{LoadPrediction, PinSag, SensorModel};
use crate::twin::spec::{SafetySection, StopCategory};

/// The monitor's limits and stop settings, SI.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SafetyLimits {
    /// Effort limit, fraction of each actuator's rating.
    pub effort_fraction: f64,
    /// Extend tracking-error limit, m.
    pub tracking_error_m: f64,
    /// Swing tracking-error limit, rad.
    pub tracking_error_rad: f64,
    /// Speed limit, fraction of each actuator's rated speed.
    pub velocity_fraction: f64,
    /// The force the bone must never carry, N.
    pub bone_force_n: f64,
    /// The monitor trips at this fraction of it.
    pub bone_force_fraction: f64,
    /// How the robot stops.
    pub stop_category: StopCategory,
    /// Controlled-stop length, s.
    pub stop_ramp_s: f64,
    /// Brake engagement time, s.
    pub brake_engage_s: f64,
    /// Brake holding effort, times the rating.
    pub brake_holding_ratio: f64,
    /// Whether to resume after the faults clear.
    pub resume_after_clear: bool,
    /// How long the limits must hold before resuming, s.
    pub resume_delay_s: f64,
    /// How long the simulation goes on after a stop, s.
    pub run_after_stop_s: f64,
}

impl SafetyLimits {
    /// From the scenario's section (whether the monitor is on is the section's `enabled`).
    pub fn of(s: &SafetySection) -> Self {
        Self {
            effort_fraction: s.effort_fraction,
            tracking_error_m: s.tracking_error_mm * 1e-3,
            tracking_error_rad: s.tracking_error_deg.to_radians(),
            velocity_fraction: s.velocity_fraction,
            bone_force_n: s.bone_force_n,
            bone_force_fraction: s.bone_force_fraction,
            stop_category: s.stop_category,
            stop_ramp_s: s.stop_ramp_ms * 1e-3,
            brake_engage_s: s.brake_engage_ms * 1e-3,
            brake_holding_ratio: s.brake_holding_ratio,
            resume_after_clear: s.resume_after_clear,
            resume_delay_s: s.resume_delay_s,
            run_after_stop_s: s.run_after_stop_s,
        }
    }

    /// The holding brakes these limits set.
    pub fn brakes(&self) -> crate::twin::brakes::Brakes {
        crate::twin::brakes::Brakes {
            holding_ratio: self.brake_holding_ratio,
            engage_s: self.brake_engage_s,
        }
    }

    /// How long a stop takes from the trip to its end (brakes engaged, or holding), s.
    pub fn stop_duration_s(&self) -> f64 {
        match self.stop_category {
            StopCategory::Category0 => self.brake_engage_s,
            StopCategory::Category1 => self.stop_ramp_s + self.brake_engage_s,
            StopCategory::Category2 => self.stop_ramp_s,
        }
    }
}

/// What crossed its limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    /// An actuator's effort over its fraction of the rating.
    Effort,
    /// An actuator's encoder too far from its setpoint.
    TrackingError,
    /// An actuator moving too fast.
    Velocity,
    /// The force on the bone.
    BoneForce,
    /// A drive's encoder and its joint-side encoder disagree (an offset or a drift).
    EncoderDisagreement,
    /// The load the distal pins carry departs from the plan's quasi-static prediction at the
    /// scenario's muscle tone (a loosening pin, a spasm, or a push on the fragment).
    PinLoad,
    /// A drive reports its amplifier at its current limit: it can give no more, so it no
    /// longer follows the path with authority (a weakened drive whose limit sits under the
    /// effort trigger's share of the rating).
    CurrentLimit,
}

impl Trigger {
    /// Every trigger, in report order.
    pub const ALL: [Trigger; 7] = [
        Trigger::Effort,
        Trigger::TrackingError,
        Trigger::Velocity,
        Trigger::BoneForce,
        Trigger::EncoderDisagreement,
        Trigger::PinLoad,
        Trigger::CurrentLimit,
    ];

    /// The name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Trigger::Effort => "effort",
            Trigger::TrackingError => "tracking_error",
            Trigger::Velocity => "velocity",
            Trigger::BoneForce => "bone_force",
            Trigger::EncoderDisagreement => "encoder_disagreement",
            Trigger::PinLoad => "pin_load",
            Trigger::CurrentLimit => "current_limit",
        }
    }

    /// What a crossing of it means, for the report and the log.
    pub fn meaning(self) -> &'static str {
        match self {
            Trigger::Effort => "an actuator's effort passed its share of the rating",
            Trigger::TrackingError => "an actuator was too far from its setpoint",
            Trigger::Velocity => "an actuator moved too fast",
            Trigger::BoneForce => "the force on the bone passed its share of the limit",
            Trigger::EncoderDisagreement => {
                "a drive's encoder disagreed with its joint-side encoder: an encoder offset or drift"
            }
            Trigger::PinLoad => {
                "the distal pins' load departed from the plan's prediction: a loosening pin, a spasm or a push"
            }
            Trigger::CurrentLimit => {
                "a drive's amplifier was at its current limit: the drive could give no more"
            }
        }
    }
}

/// One limit crossed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SafetyEvent {
    /// The step it was seen at (the monitor samples once a step), s.
    pub time_s: f64,
    /// That step's number.
    pub step: usize,
    /// What crossed.
    pub trigger: Trigger,
    /// Which actuator's joint, or "bone".
    pub subject: String,
    /// The value (SI: N·m, N, rad, m, rad/s, m/s).
    pub value: f64,
    /// The limit, same unit.
    pub limit: f64,
    /// Their unit.
    pub unit: &'static str,
}

impl SafetyEvent {
    /// The value and limit in display units (mm, deg, mm/s, deg/s, N, N m) and that unit.
    pub fn in_display_units(&self) -> (f64, f64, &'static str) {
        let (scale, unit) = match self.unit {
            "m" => (1e3, "mm"),
            "rad" => (1f64.to_degrees(), "deg"),
            "m/s" => (1e3, "mm/s"),
            "rad/s" => (1f64.to_degrees(), "deg/s"),
            "fraction" => (100.0, "% of its current limit"),
            other => (1.0, other),
        };
        (self.value * scale, self.limit * scale, unit)
    }
}

/// The monitor's whole record of a run.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct SafetyRecord {
    /// Whether the monitor stopped the robot.
    pub stopped: bool,
    /// Every limit crossing that tripped a stop.
    pub events: Vec<SafetyEvent>,
    /// When the stop ended (brakes engaged or holding), s.
    pub stop_completed_s: Option<f64>,
    /// Whether every drive held its joint (servo, brake or jam) when the stop ended: false when
    /// nothing could stop the robot (a power loss without brakes).
    pub held_at_stop: Option<bool>,
    /// When the plan resumed, s.
    pub resumed_s: Vec<f64>,
    /// Largest |effort| / rating of any actuator from the trip to the stop's end.
    pub peak_effort_ratio_during_stop: f64,
    /// Largest |effort| / rating of any actuator after the stop ended, and which.
    pub peak_effort_ratio_after_stop: f64,
    /// The actuator of that peak.
    pub peak_after_stop_actuator: Option<String>,
    /// How far each joint moved after its stop ended, by its joint-side encoder where fitted
    /// (else the drive's own), rad or m (swing, extend, per arm): a brake slipping under a load
    /// above its holding effort, or a limp drive.
    pub slip_after_stop: [f64; ACTUATOR_COUNT],
    /// The last estimate of the force on the bone, N.
    pub bone_force_estimate_n: f64,
    /// The largest departure of the pins' measured load from the plan's prediction over the
    /// run, N.
    pub pin_load_departure_n: f64,
    /// Per trigger, the largest value over limit seen while watching (1 = at the limit).
    pub peak_ratio: Vec<(Trigger, f64)>,
}

/// Where the monitor is in a stop.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Watching,
    Stopping { tripped_s: f64 },
    Stopped,
    Resuming { since_s: f64 },
}

/// What the monitor knows of the robot it watches besides its sensors: the robot's model and the
/// load the moving ring carries (the monitor never sees the twin's model or its truth).
#[derive(Debug, Clone, Copy)]
pub struct Watched<'a> {
    /// The robot: its kinematics, statics and ratings.
    pub robot: &'a RobotModel,
    /// Gravity in the base frame, m/s^2.
    pub gravity_in_base: Vector3<f64>,
    /// Mass of the distal fragment the ring carries, kg.
    pub distal_mass_kg: f64,
    /// The sensors beside the drives' own, with their noise and resolution.
    pub sensors: &'a SensorModel,
    /// The plan's prediction of the pins' load (`None`: none to compare with).
    pub load_prediction: Option<&'a LoadPrediction>,
}

/// The monitor of one run (its state; the limits are in the shared model).
#[derive(Debug, Clone)]
pub struct SafetyMonitor {
    limits: SafetyLimits,
    phase: Phase,
    last: Option<(f64, [f64; ACTUATOR_COUNT])>,
    pose_guess: Option<Isometry3<f64>>,
    clear_since: Option<f64>,
    /// The encoders when the last stop ended.
    at_stop: Option<[f64; ACTUATOR_COUNT]>,
    /// Scratch of the load prediction.
    muscles: MuscleState,
    /// The prediction's sag on compliant pins, from step to step.
    sag: PinSag,
    /// The record so far.
    pub record: SafetyRecord,
}

/// A monitored value: trigger, subject index (actuator, or 6 for the bone), value, limit.
type Reading = (Trigger, usize, f64, f64);

impl SafetyMonitor {
    /// A monitor watching with `limits`.
    pub fn new(limits: SafetyLimits) -> Self {
        Self {
            limits,
            phase: Phase::Watching,
            last: None,
            pose_guess: None,
            clear_since: None,
            at_stop: None,
            muscles: MuscleState::default(),
            sag: PinSag::default(),
            record: SafetyRecord {
                peak_ratio: Trigger::ALL.iter().map(|t| (*t, 0.0)).collect(),
                ..SafetyRecord::default()
            },
        }
    }

    /// The limits.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }

    /// Whether a stop has ended and the plan has not resumed.
    pub fn is_stopped(&self) -> bool {
        self.phase == Phase::Stopped
    }

    /// How fast the plan's clock runs at `t` (1 = as planned): a controlled stop decelerates
    /// along the planned path to rest over the stop ramp, a resume accelerates back.
    pub fn clock_rate(&self, t: f64) -> f64 {
        let ramp = self.limits.stop_ramp_s.max(1e-9);
        match self.phase {
            Phase::Watching => 1.0,
            Phase::Stopping { tripped_s } => match self.limits.stop_category {
                StopCategory::Category0 => 0.0,
                _ => (1.0 - (t - tripped_s) / ramp).clamp(0.0, 1.0),
            },
            Phase::Stopped => 0.0,
            Phase::Resuming { since_s } => ((t - since_s) / ramp).clamp(0.0, 1.0),
        }
    }

    /// The stop's demands on the drives for the step ending at `t`: category 0 cuts power and
    /// brakes once they engage; category 1 brakes after its controlled stop; category 2 holds.
    pub fn override_drives(
        &self,
        watched: &Watched<'_>,
        t: f64,
        drives: &mut [Drive; ACTUATOR_COUNT],
    ) {
        let l = &self.limits;
        let brakes = l.brakes();
        // Power cut `since_s` ago: each brake holds what its friction has built up to.
        let brake = |drives: &mut [Drive; ACTUATOR_COUNT], since_s: f64| {
            for (k, d) in drives.iter_mut().enumerate() {
                *d = Drive::Brake {
                    holding_effort: brakes.holding(
                        watched.robot.actuator(ActuatorId::ALL[k]).effort_rating,
                        since_s,
                    ),
                };
            }
        };
        match (self.phase, l.stop_category) {
            // Category 0 cuts the power at the trip; the brakes engage from then.
            (Phase::Stopping { tripped_s }, StopCategory::Category0) => {
                brake(drives, t - tripped_s)
            }
            // Category 1 holds on the servos until the brakes have engaged, then cuts power.
            (Phase::Stopping { tripped_s }, StopCategory::Category1)
                if t >= tripped_s + l.stop_ramp_s + l.brake_engage_s =>
            {
                brake(drives, f64::INFINITY);
            }
            (Phase::Stopped, StopCategory::Category0 | StopCategory::Category1) => {
                brake(drives, f64::INFINITY);
            }
            _ => {}
        }
    }

    /// The ring's pose as the encoders tell it (the joint-side ones where fitted), by the
    /// forward kinematics from the last pose; `None` when it cannot be solved.
    fn ring_pose(&mut self, watched: &Watched<'_>, sensed: &Sensed) -> Option<Isometry3<f64>> {
        let positions = sensed.joint_positions.unwrap_or(sensed.positions);
        let ik = watched
            .robot
            .forward_kinematics(&positions, self.pose_guess.as_ref())
            .ok()?;
        self.pose_guess = Some(ik.base_from_ring);
        Some(ik.base_from_ring)
    }

    /// The force the distal pins carry as the robot can tell it (base frame, N): from the
    /// force/torque sensor, or from the motor efforts through the statics at the encoders'
    /// pose, less the ring's and fragment's weight; `None` when the statics cannot be solved.
    fn pin_load(&self, watched: &Watched<'_>, sensed: &Sensed) -> Option<Vector3<f64>> {
        if let Some(f) = sensed.pin_force_in_base_n {
            return Some(f);
        }
        let robot = &watched.robot;
        let ik = robot
            .forward_kinematics(&sensed.positions, self.pose_guess.as_ref())
            .ok()?;
        let g = watched.gravity_in_base;
        // Virtual work: the efforts hold the ring against the load, J^T efforts + load + the
        // arms' weight (as a ring wrench) = 0, with J the inverse Jacobian (q_dot = J twist).
        let efforts = robot_model::Vector6f::from_column_slice(&sensed.efforts);
        let arms = robot.arm_weight_wrench(&ik, &g).ok()?;
        let load = -(robot.jacobian(&ik).transpose() * efforts) - arms;
        let weight = (robot.moving_ring_inertial.mass_kg + watched.distal_mass_kg) * g;
        Some(Vector3::new(load[0], load[1], load[2]) - weight)
    }

    /// Every monitored value after a step.
    fn readings(
        &mut self,
        watched: &Watched<'_>,
        sensed: &Sensed,
        setpoints: &[f64; ACTUATOR_COUNT],
    ) -> Vec<Reading> {
        let l = self.limits;
        let mut out = Vec::with_capacity(3 * ACTUATOR_COUNT + 1);
        for id in ActuatorId::ALL {
            let k = id.index();
            let spec = watched.robot.actuator(id);
            out.push((
                Trigger::Effort,
                k,
                sensed.efforts[k].abs(),
                l.effort_fraction * spec.effort_rating,
            ));
            let tracking = match id.kind {
                ActuatorKind::Swing => l.tracking_error_rad,
                ActuatorKind::Extend => l.tracking_error_m,
            };
            out.push((
                Trigger::TrackingError,
                k,
                (setpoints[k] - sensed.positions[k]).abs(),
                tracking,
            ));
            if let Some((t, last)) = self.last
                && sensed.time_s > t
            {
                let speed = (sensed.positions[k] - last[k]).abs() / (sensed.time_s - t);
                out.push((
                    Trigger::Velocity,
                    k,
                    speed,
                    l.velocity_fraction * spec.velocity_rating,
                ));
            }
        }
        if let (Some(joints), Some(bounds)) = (
            sensed.joint_positions,
            watched.sensors.disagreement_bounds(),
        ) {
            for (k, bound) in bounds.into_iter().enumerate() {
                out.push((
                    Trigger::EncoderDisagreement,
                    k,
                    (sensed.positions[k] - joints[k]).abs(),
                    bound,
                ));
            }
        }
        for (k, limit) in sensed.current_limits.iter().enumerate() {
            if let Some(limit) = limit.filter(|l| *l > 0.0) {
                // At the limit to within the solver's rounding ([`AT_LIMIT`]).
                out.push((
                    Trigger::CurrentLimit,
                    k,
                    sensed.efforts[k].abs() / limit,
                    crate::twin::input::AT_LIMIT,
                ));
            }
        }
        let pose = self.ring_pose(watched, sensed);
        if let Some(load) = self.pin_load(watched, sensed) {
            self.record.bone_force_estimate_n = load.norm();
            out.push((
                Trigger::BoneForce,
                ACTUATOR_COUNT,
                load.norm(),
                l.bone_force_fraction * l.bone_force_n,
            ));
            if let (Some(prediction), Some(fraction), Some(pose)) = (
                watched.load_prediction,
                watched.sensors.force_model_fraction,
                pose,
            ) {
                let predicted = prediction.pull_n(&pose, &mut self.muscles, &mut self.sag);
                // The sensor's own bound on each axis, over the three axes.
                let sensor = watched
                    .sensors
                    .force_torque
                    .map_or(0.0, |c| c.bound() * 3f64.sqrt());
                let departure = (load - predicted).norm();
                self.record.pin_load_departure_n = self.record.pin_load_departure_n.max(departure);
                out.push((
                    Trigger::PinLoad,
                    ACTUATOR_COUNT,
                    departure,
                    fraction * predicted.norm() + sensor,
                ));
            }
        }
        self.last = Some((sensed.time_s, sensed.positions));
        out
    }

    /// Watch the state after the step `step` ending at `sensed.time_s`: trip a stop on the
    /// first crossing, move the stop along, and resume when allowed. Returns the crossings
    /// that tripped a stop at this step.
    pub fn observe(
        &mut self,
        watched: &Watched<'_>,
        step: usize,
        sensed: &Sensed,
        setpoints: &[f64; ACTUATOR_COUNT],
        faults_cleared: bool,
    ) -> Vec<SafetyEvent> {
        let t = sensed.time_s;
        let readings = self.readings(watched, sensed, setpoints);
        let ratings: [f64; ACTUATOR_COUNT] =
            std::array::from_fn(|k| watched.robot.actuator(ActuatorId::ALL[k]).effort_rating);
        let worst_effort = (0..ACTUATOR_COUNT)
            .map(|k| (sensed.efforts[k].abs() / ratings[k], k))
            .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a });
        let mut events = Vec::new();
        match self.phase {
            Phase::Watching | Phase::Resuming { .. } => {
                for &(trigger, subject, value, limit) in &readings {
                    let ratio = value / limit;
                    if let Some(peak) = self.record.peak_ratio.iter_mut().find(|p| p.0 == trigger) {
                        peak.1 = peak.1.max(ratio);
                    }
                    if ratio > 1.0 {
                        events.push(SafetyEvent {
                            time_s: t,
                            step,
                            trigger,
                            subject: match (ActuatorId::at(subject), trigger) {
                                (Some(id), _) => watched.robot.actuator(id).name.clone(),
                                (None, Trigger::PinLoad) => "distal pins".into(),
                                (None, _) => "bone".into(),
                            },
                            value,
                            limit,
                            unit: unit_of(trigger, subject),
                        });
                    }
                }
                if let Phase::Resuming { since_s } = self.phase
                    && t >= since_s + self.limits.stop_ramp_s
                {
                    self.phase = Phase::Watching;
                }
                if !events.is_empty() {
                    self.phase = Phase::Stopping { tripped_s: t };
                    self.record.stopped = true;
                    self.record.events.extend(events.iter().cloned());
                }
            }
            Phase::Stopping { tripped_s } => {
                self.record.peak_effort_ratio_during_stop = self
                    .record
                    .peak_effort_ratio_during_stop
                    .max(worst_effort.0);
                if t >= tripped_s + self.limits.stop_duration_s() - 1e-9 {
                    self.phase = Phase::Stopped;
                    self.record.stop_completed_s = Some(t);
                    self.clear_since = None;
                    // Where the joint-side encoders are fitted they read the joint itself,
                    // not a faulty motor encoder's drift.
                    self.at_stop = Some(sensed.joint_positions.unwrap_or(sensed.positions));
                }
            }
            Phase::Stopped => {
                if let Some(at_stop) = self.at_stop {
                    for (slip, (now, then)) in self.record.slip_after_stop.iter_mut().zip(
                        sensed
                            .joint_positions
                            .unwrap_or(sensed.positions)
                            .iter()
                            .zip(at_stop),
                    ) {
                        *slip = slip.max((now - then).abs());
                    }
                }
                if worst_effort.0 > self.record.peak_effort_ratio_after_stop {
                    self.record.peak_effort_ratio_after_stop = worst_effort.0;
                    self.record.peak_after_stop_actuator = ActuatorId::at(worst_effort.1)
                        .map(|id| watched.robot.actuator(id).name.clone());
                }
                // Tracking is not asked of a stopped robot; the loads must be back in limits.
                let within = readings
                    .iter()
                    .filter(|r| r.0 != Trigger::TrackingError)
                    .all(|&(_, _, value, limit)| value <= limit);
                if self.limits.resume_after_clear && faults_cleared && within {
                    let since = *self.clear_since.get_or_insert(t);
                    if t - since >= self.limits.resume_delay_s {
                        self.phase = Phase::Resuming { since_s: t };
                        self.record.resumed_s.push(t);
                    }
                } else {
                    self.clear_since = None;
                }
            }
        }
        events
    }
}

/// The SI unit of a trigger's value for a subject (an actuator index, or the bone).
fn unit_of(trigger: Trigger, subject: usize) -> &'static str {
    let kind = ActuatorId::at(subject).map(|id| id.kind);
    match (trigger, kind) {
        (Trigger::BoneForce | Trigger::PinLoad, _) => "N",
        (Trigger::CurrentLimit, _) => "fraction",
        (Trigger::Effort, Some(ActuatorKind::Swing)) => "N m",
        (Trigger::Effort, _) => "N",
        (Trigger::TrackingError | Trigger::EncoderDisagreement, Some(ActuatorKind::Swing)) => "rad",
        (Trigger::TrackingError | Trigger::EncoderDisagreement, _) => "m",
        (Trigger::Velocity, Some(ActuatorKind::Swing)) => "rad/s",
        (Trigger::Velocity, _) => "m/s",
    }
}
