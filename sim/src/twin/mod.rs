//! The physics twin (DESIGN §9): the Robossis robot holding the distal fragment under muscle
//! load in rapier3d-f64, driven along an actuator trajectory with a fixed step, every force it
//! takes read back each step, and divergence stopped with a diagnosis.
//!
//! Model and state are split as in MuJoCo: a [`TwinModel`] (robot, anatomy, options) is built
//! once and shared; each [`Twin`] owns its rapier world and per-step [`TwinState`], so runs can
//! go in parallel.

mod build;
pub mod events;
pub mod input;
mod plant;
mod state;

use std::sync::Arc;

use nalgebra::{Isometry3, Vector3};
use robot_model::{ACTUATOR_COUNT, JointKind, RobotModel};
use serde::{Deserialize, Serialize};

use crate::anatomy::Anatomy;
use crate::control::{Reference, Sensed, ServoController};
use crate::fault::{FaultRecord, FaultSchedule, FaultState};
use crate::muscles::MuscleState;
use crate::safety::{SafetyLimits, SafetyMonitor};
use crate::trajectory::ActuatorTrajectory;
pub(crate) use build::fragment_inertial;
pub use events::TwinEvent;
use plant::Plant;
pub use state::{RunSummary, TwinError, TwinObserver, TwinState};

/// An effort at this share of its limit counts as at the limit: a force-limited rapier motor
/// reaches its limit only to within the solver's rounding.
pub(crate) const AT_LIMIT: f64 = 0.999;

/// Step, solver, servo and divergence settings of the twin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwinOptions {
    /// Fixed time step, s.
    pub dt_s: f64,
    /// Solver substeps per step.
    pub substeps: usize,
    /// Projected Gauss-Seidel iterations inside each substep.
    pub pgs_iterations: usize,
    /// Swing servo stiffness, N·m/rad.
    pub swing_stiffness_nm_per_rad: f64,
    /// Swing servo damping, N·m·s/rad.
    pub swing_damping_nm_s_per_rad: f64,
    /// Extend servo stiffness, N/m.
    pub extend_stiffness_n_per_m: f64,
    /// Extend servo damping, N·s/m.
    pub extend_damping_n_s_per_m: f64,
    /// Reflected rotor inertia of each swing motor about its axis (MuJoCo's joint `armature`),
    /// kg·m². A geared 80 N·m drive has some 0.01 to 0.1 kg·m²; besides being real, it keeps
    /// the iterative solver well conditioned next to the cardan cross's tiny own inertia.
    pub swing_armature_kg_m2: f64,
    /// Integral action of the servos: the position error is integrated at this rate, 1/s
    /// (0 = pure PD, which leaves a load-dependent tracking error).
    pub integral_rate_per_s: f64,
    /// The run stops when a ball closure opens wider than this, m.
    pub loop_tolerance_m: f64,
    /// The run stops when an actuator stays at its rating longer than this, s.
    pub saturation_limit_s: f64,
    /// How the distal pins give way (`None`: rigid pins; see [`PinCompliance::of_pins`]).
    pub pin_compliance: Option<PinCompliance>,
    /// Pass every n-th step to the observer.
    pub record_every: usize,
    /// Before t = 0 the twin holds the start pose this long, s, so that the servos have taken
    /// up the arms' own weight and the run starts at rest in equilibrium (0 = no settling).
    pub settle_s: f64,
    /// A brake or a jammed joint holds with this times its servo's stiffness.
    pub lock_stiffness_scale: f64,
    /// ... and this times its servo's damping.
    pub lock_damping_scale: f64,
}

impl Default for TwinOptions {
    fn default() -> Self {
        Self {
            dt_s: 0.002,
            // Chosen from the settings table (benches/twin_settings.rs): force error and
            // closure gap scale with the substep squared; at 100 us per substep the closure
            // stays under 0.01 mm at full muscle pull and the hold forces within 0.1 % of the
            // largest effort of each kind, at about 12x real time on one core.
            substeps: 20,
            // Two Gauss-Seidel passes per substep: the MuJoCo cross-check (tests/mujoco) showed
            // the ring sitting 0.08 mm off under the high-tone load with one (the solver not
            // converging the closures); two halve that for 14 % more time, four quarter it.
            pgs_iterations: 2,
            swing_stiffness_nm_per_rad: 2.0e4,
            swing_damping_nm_s_per_rad: 100.0,
            extend_stiffness_n_per_m: 2.0e6,
            extend_damping_n_s_per_m: 5.0e3,
            swing_armature_kg_m2: 0.02,
            integral_rate_per_s: 5.0,
            loop_tolerance_m: 1e-3,
            saturation_limit_s: 0.5,
            pin_compliance: None,
            record_every: 10,
            settle_s: 0.5,
            // A holding brake or a seized screw is far stiffer than the position loop: 100x
            // the servo stiffness, with ten times its damping (about critical for the rod and
            // ring behind an extend drive), is stiff and still well inside the implicit
            // spring's stable range at 100 us substeps.
            lock_stiffness_scale: 100.0,
            lock_damping_scale: 10.0,
        }
    }
}

/// The distal pins as one elastic support of the fragment: where it acts and how stiff it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PinCompliance {
    /// Combined lateral (and axial) stiffness, N/m.
    pub stiffness_n_per_m: f64,
    /// Combined rotational stiffness about axes through the anchor, N·m/rad.
    pub rotational_stiffness_nm_per_rad: f64,
    /// The anchor (the pins' stiffness centre) on the distal axis, from the fracture end, m.
    pub anchor_from_fracture_m: f64,
}

impl PinCompliance {
    /// From individual pins: stiffnesses add, the anchor is their stiffness-weighted centre, and
    /// the rotational stiffness is `sum k_i (z_i - z_anchor)^2` (each pin resists the rotation
    /// by bending at its lever arm), floored at the pins' own bending over a 10 mm arm.
    pub fn of_pins(pins: &[crate::anatomy::PinSpec]) -> Option<Self> {
        let total: f64 = pins.iter().map(|p| p.stiffness_n_per_m).sum();
        if pins.is_empty() || total <= 0.0 {
            return None;
        }
        let anchor = pins
            .iter()
            .map(|p| p.stiffness_n_per_m * p.distance_from_fracture_m)
            .sum::<f64>()
            / total;
        let rotational: f64 = pins
            .iter()
            .map(|p| p.stiffness_n_per_m * (p.distance_from_fracture_m - anchor).powi(2))
            .sum();
        Some(Self {
            stiffness_n_per_m: total,
            rotational_stiffness_nm_per_rad: rotational.max(total * 1e-4),
            anchor_from_fracture_m: anchor,
        })
    }
}

/// Everything a run shares and never changes.
#[derive(Debug, Clone)]
pub struct TwinModel {
    /// The robot.
    pub robot: Arc<RobotModel>,
    /// The true anatomy.
    pub anatomy: Arc<Anatomy>,
    /// How the distal fragment truly sits on the moving ring.
    pub ring_from_distal: Isometry3<f64>,
    /// Settings.
    pub options: TwinOptions,
    /// The faults injected into a run (none by default).
    pub faults: FaultSchedule,
    /// The safety monitor's limits (`None`: no monitor).
    pub safety: Option<SafetyLimits>,
}

impl TwinModel {
    /// The twin of `anatomy` held by `robot`, with the distal fragment pinned to the moving ring
    /// while the ring is at `base_from_ring_start` (so the fragment starts at its true pose).
    pub fn new(
        robot: Arc<RobotModel>,
        anatomy: Arc<Anatomy>,
        base_from_ring_start: &Isometry3<f64>,
        options: TwinOptions,
    ) -> Result<Self, TwinError> {
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(TwinError::InvalidOption { field, value: v })
            }
        };
        positive("dt_s", options.dt_s)?;
        positive("substeps", options.substeps as f64)?;
        positive("pgs_iterations", options.pgs_iterations as f64)?;
        positive("record_every", options.record_every as f64)?;
        positive("loop_tolerance_m", options.loop_tolerance_m)?;
        positive("saturation_limit_s", options.saturation_limit_s)?;
        for (field, v) in [
            (
                "swing_stiffness_nm_per_rad",
                options.swing_stiffness_nm_per_rad,
            ),
            ("extend_stiffness_n_per_m", options.extend_stiffness_n_per_m),
        ] {
            positive(field, v)?;
        }
        if !(options.swing_armature_kg_m2.is_finite() && options.swing_armature_kg_m2 >= 0.0) {
            return Err(TwinError::InvalidOption {
                field: "swing_armature_kg_m2",
                value: options.swing_armature_kg_m2,
            });
        }
        if let Some(p) = options.pin_compliance {
            positive("pin_compliance.stiffness_n_per_m", p.stiffness_n_per_m)?;
            positive(
                "pin_compliance.rotational_stiffness_nm_per_rad",
                p.rotational_stiffness_nm_per_rad,
            )?;
            positive(
                "pin_compliance.anchor_from_fracture_m",
                p.anchor_from_fracture_m,
            )?;
        }
        let base_from_distal = anatomy.base_from_proximal * anatomy.proximal_from_distal_start;
        let ring_from_distal = base_from_ring_start.inverse() * base_from_distal;
        Ok(Self {
            robot,
            anatomy,
            ring_from_distal,
            options,
            faults: FaultSchedule::default(),
            safety: None,
        })
    }

    /// This model with `faults` injected and the monitor watching with `safety`.
    pub fn with_supervision(mut self, faults: FaultSchedule, safety: Option<SafetyLimits>) -> Self {
        self.faults = faults;
        self.safety = safety;
        self
    }

    /// The brakes' holding effort, times the ratings (the monitor's, else its default).
    fn brake_holding_ratio(&self) -> f64 {
        self.safety.map_or_else(
            || {
                SafetyLimits::of(&crate::scenario_faults::SafetySection::default())
                    .brake_holding_ratio
            },
            |s| s.brake_holding_ratio,
        )
    }

    /// The servo integrators that hold `base_from_ring_start` at rest in static equilibrium
    /// against the muscles and gravity on the ring and the distal fragment (the statics of the
    /// start pose, the arms' weight included, over each servo's stiffness; rad or m); zeros
    /// where the statics cannot be solved.
    pub fn servo_preload(&self, base_from_ring_start: &Isometry3<f64>) -> [f64; ACTUATOR_COUNT] {
        let anatomy = &self.anatomy;
        let mut integral = [0.0; ACTUATOR_COUNT];
        let Ok(ik) = self.robot.inverse_kinematics(base_from_ring_start) else {
            return integral;
        };
        let load = crate::checks::ring_load_at(
            &self.robot,
            anatomy,
            &anatomy.base_from_proximal,
            &(anatomy.base_from_proximal.inverse() * base_from_ring_start * self.ring_from_distal),
            None,
            base_from_ring_start,
            &mut MuscleState::default(),
        );
        if let Ok(statics) =
            self.robot
                .statics_with_arm_weight(&ik, &load, &anatomy.gravity_in_base)
        {
            for ((i, effort), joint) in integral
                .iter_mut()
                .zip(statics.actuator_efforts)
                .zip(self.robot.actuators())
            {
                *i = effort / self.servo_gains(joint.kind).0;
            }
        }
        integral
    }

    /// The servo stiffness and damping of an actuator kind: (N·m/rad, N·m·s/rad) or (N/m, N·s/m).
    pub fn servo_gains(&self, kind: JointKind) -> (f64, f64) {
        match kind {
            JointKind::Revolute => (
                self.options.swing_stiffness_nm_per_rad,
                self.options.swing_damping_nm_s_per_rad,
            ),
            JointKind::Prismatic => (
                self.options.extend_stiffness_n_per_m,
                self.options.extend_damping_n_s_per_m,
            ),
        }
    }
}

/// A running twin: the plant, the controller that drives it, the faults injected between them
/// and the safety monitor watching the robot's sensors (a small Drake diagram).
pub struct Twin {
    model: Arc<TwinModel>,
    plant: Plant,
    controller: ServoController,
    fault_state: FaultState,
    monitor: Option<SafetyMonitor>,
    /// An extra constant wrench on the moving ring (force N, moment about its origin N·m, base
    /// frame), for tests and calibration.
    extra_load: Option<(Vector3<f64>, Vector3<f64>)>,
    /// Events since the observer last took them.
    events: Vec<TwinEvent>,
    /// The faults seen so far.
    fault_records: Vec<FaultRecord>,
    summary: RunSummary,
}

impl Twin {
    /// Compile a model for `robot` holding `anatomy` and build the twin on it, the moving ring
    /// at `base_from_ring_start`: [`TwinModel::new`] then [`Twin::new`].
    pub fn start(
        robot: Arc<RobotModel>,
        anatomy: Arc<Anatomy>,
        base_from_ring_start: &Isometry3<f64>,
        options: TwinOptions,
    ) -> Result<Self, TwinError> {
        let model = TwinModel::new(robot, anatomy, base_from_ring_start, options)?;
        Self::new(Arc::new(model), base_from_ring_start)
    }

    /// Build the world with the moving ring at `base_from_ring_start` and let it settle at rest
    /// (faults and monitor start at t = 0, after settling).
    pub fn new(
        model: Arc<TwinModel>,
        base_from_ring_start: &Isometry3<f64>,
    ) -> Result<Self, TwinError> {
        let ik = model
            .robot
            .inverse_kinematics(base_from_ring_start)
            .map_err(|source| TwinError::Start { source })?;
        let hold = ik.joints.actuated();
        let plant = Plant::new(model.clone(), &ik);
        let controller = ServoController::new(hold, model.servo_preload(base_from_ring_start));
        let mut twin = Self {
            plant,
            controller,
            fault_state: FaultState::default(),
            monitor: None,
            extra_load: None,
            events: Vec::new(),
            fault_records: Vec::new(),
            summary: RunSummary::new(&model),
            model,
        };
        let settle_steps = (twin.model.options.settle_s / twin.model.options.dt_s).round() as usize;
        for _ in 0..settle_steps {
            twin.step(&hold, &[0.0; ACTUATOR_COUNT])?;
        }
        twin.plant.reset_clock();
        twin.monitor = twin.model.safety.map(SafetyMonitor::new);
        twin.summary = RunSummary::new(&twin.model);
        twin.events.clear();
        Ok(twin)
    }

    /// The state after the last step.
    pub fn state(&self) -> &TwinState {
        &self.plant.state
    }

    /// The shared model.
    pub fn model(&self) -> &TwinModel {
        &self.model
    }

    /// The run so far: peaks, faults and the monitor's record (also after a failed step).
    pub fn summary(&self) -> RunSummary {
        let mut summary = self.summary.clone();
        summary.faults.clone_from(&self.fault_records);
        summary.safety = self.monitor.as_ref().map(|m| m.record.clone());
        summary.final_state = Some(self.plant.state.clone());
        summary
    }

    /// Apply a constant extra wrench to the moving ring from now on (force N, moment about the
    /// ring's origin N·m, base frame); `None` removes it.
    pub fn set_extra_load(&mut self, load: Option<(Vector3<f64>, Vector3<f64>)>) {
        self.extra_load = load;
    }

    /// What the robot's sensors read now, at `t` (the faults' encoder errors included).
    fn sense(&self, t: f64) -> Sensed {
        let state = &self.plant.state;
        let sensor = self
            .model
            .safety
            .is_some_and(|s| s.force_sensor)
            .then(|| self.plant.muscle_force_n());
        crate::fault::sensed(
            &self.model.faults,
            t,
            &self.plant.actuated_positions(),
            &state.actuator_efforts,
            sensor,
        )
    }

    /// Advance one step towards `setpoints` (moving at `rates`): the sensors read, the
    /// controller commands, the monitor's stop and the faults act on the commands, the plant
    /// steps, and the monitor watches the result.
    pub fn step(
        &mut self,
        setpoints: &[f64; ACTUATOR_COUNT],
        rates: &[f64; ACTUATOR_COUNT],
    ) -> Result<&TwinState, TwinError> {
        let model = self.model.clone();
        let dt = model.options.dt_s;
        let t0 = self.plant.state.time_s;
        let t1 = (self.plant.state.step + 1) as f64 * dt;
        let supervised = self.monitor.is_some() || !model.faults.is_empty();
        let sensed = self.sense(t0);
        let reference = Reference {
            setpoints: *setpoints,
            rates: *rates,
        };
        let mut drives = self.controller.command(&model, &sensed, &reference, dt);
        if let Some(monitor) = &self.monitor {
            monitor.override_drives(&model, t1, &mut drives);
        }
        let mut input =
            model
                .faults
                .actuate(&model.robot, t0, t1, model.brake_holding_ratio(), drives);
        if let Some((force_n, moment_nm)) = self.extra_load {
            input.ring_wrench.force_n += force_n;
            input.ring_wrench.moment_nm += moment_nm;
        }
        if supervised {
            self.note_faults(t1);
        }
        self.plant.state.setpoints = *setpoints;
        let result = self.plant.step(&input).map(|_| ());
        let push = model.faults.fragment_push_n(t1);
        self.plant.state.bone_force_n = (self.plant.muscle_force_n() + push).norm();
        self.summary.absorb(&self.plant.state);
        self.note_exceedances(&model);
        result?;
        let sensed = self.sense(t1);
        if let Some(monitor) = &mut self.monitor {
            let was_stopped = monitor.is_stopped();
            let cleared = model.faults.all_cleared(t1);
            for event in monitor.observe(&model, self.plant.state.step, &sensed, setpoints, cleared)
            {
                self.events.push(TwinEvent::Safety(event));
            }
            if monitor.is_stopped() && !was_stopped {
                self.summary.state_at_stop = Some(self.plant.state.clone());
                monitor.record.held_at_stop = Some(!input.drives.contains(&input::Drive::Limp));
                self.events.push(TwinEvent::Stopped {
                    time_s: t1,
                    category: monitor.limits().stop_category,
                });
            }
            if let Some(&resumed) = monitor.record.resumed_s.last()
                && resumed == t1
            {
                self.events.push(TwinEvent::Resumed { time_s: t1 });
            }
        }
        Ok(&self.plant.state)
    }

    /// Record when an effort first reaches its rating and the bone force first passes the
    /// monitor's limit (the truth the monitor's catches are judged against).
    fn note_exceedances(&mut self, model: &TwinModel) {
        let s = &self.plant.state;
        if self.summary.first_at_rating_s.is_none()
            && model
                .robot
                .actuators()
                .iter()
                .zip(&s.actuator_efforts)
                .any(|(a, e)| e.abs() >= AT_LIMIT * a.effort_rating)
        {
            self.summary.first_at_rating_s = Some(s.time_s);
        }
        if self.summary.first_over_bone_limit_s.is_none()
            && model
                .safety
                .is_some_and(|l| s.bone_force_n > l.bone_force_n)
        {
            self.summary.first_over_bone_limit_s = Some(s.time_s);
        }
    }

    /// Record the faults that start or end in the step ending at `t1`.
    fn note_faults(&mut self, t1: f64) {
        for change in self.fault_state.changes(&self.model.faults, t1) {
            let fault = &self.model.faults.faults[change.index];
            let subject = fault.effect.subject(&self.model.robot);
            if change.started {
                self.fault_records.push(FaultRecord {
                    time_s: fault.start_s,
                    end_s: None,
                    kind: fault.effect.kind(),
                    subject: subject.clone(),
                });
            } else if let Some(r) = self
                .fault_records
                .iter_mut()
                .rev()
                .find(|r| r.kind == fault.effect.kind() && r.subject == subject)
            {
                r.end_s = Some(fault.end_s);
            }
            self.events.push(TwinEvent::Fault {
                time_s: if change.started {
                    fault.start_s
                } else {
                    fault.end_s
                },
                kind: fault.effect.kind(),
                subject,
                actuator: fault.effect.actuator(),
                started: change.started,
            });
        }
    }

    /// Drive `trajectory` for `duration_s` of plan time (its end plus any hold), passing every
    /// `record_every`-th state (and the last) and every event to `observer`. The plan's clock
    /// slows to rest in a controlled stop and waits while stopped; a stop that is not resumed
    /// ends the run `run_after_stop_s` after it completes.
    pub fn run(
        &mut self,
        trajectory: &ActuatorTrajectory,
        duration_s: f64,
        observer: &mut dyn TwinObserver,
    ) -> Result<RunSummary, TwinError> {
        let dt = self.model.options.dt_s;
        let steps = (duration_s / dt).round() as usize;
        let record_every = self.model.options.record_every;
        observer.on_state(&self.plant.state);
        // Plan time lost to stops, s; zero in a run that never stops, so that its plan time is
        // exactly the step count times the step.
        let mut paused_s = 0.0;
        let mut done = 0;
        let mut k = 0;
        loop {
            k += 1;
            let t1 = (self.plant.state.step + 1) as f64 * dt;
            let rate = self.monitor.as_ref().map_or(1.0, |m| m.clock_rate(t1));
            if rate < 1.0 {
                paused_s += (1.0 - rate) * dt;
            }
            let plan_t = t1 - paused_s;
            let (q, mut rates) = trajectory.at(plan_t);
            for r in &mut rates {
                *r *= rate;
            }
            let stepped = self.step(&q, &rates).map(|_| ());
            for event in self.events.drain(..) {
                observer.on_event(&event);
            }
            if let Err(e) = stepped {
                observer.on_state(&self.plant.state);
                return Err(e);
            }
            let plan_steps = ((plan_t / dt).round() as usize).min(steps);
            done = done.max(plan_steps);
            let ended_stop = self.monitor.as_ref().is_some_and(|m| {
                m.is_stopped()
                    && m.record
                        .stop_completed_s
                        .is_some_and(|s| t1 >= s + m.limits().run_after_stop_s - 1e-9)
            });
            let last = plan_steps >= steps || ended_stop;
            if k % record_every == 0 || last {
                observer.on_state(&self.plant.state);
                observer.on_progress(if ended_stop { steps } else { done }, steps);
            }
            if last {
                break;
            }
        }
        Ok(self.summary())
    }
}
