//! A running twin: the plant, the controller that drives it, the faults injected between them
//! and the safety monitor watching the robot's sensors, stepped together (a small Drake
//! diagram), with divergence stopped with a diagnosis.

use std::sync::Arc;

use nalgebra::{Isometry3, Vector3};
use robot_model::{ACTUATOR_COUNT, RobotModel};

use crate::anatomy::model::Anatomy;
use crate::plan::trajectory::ActuatorTrajectory;
use crate::twin::control::{Reference, Sensed, ServoController, ServoSettings};
use crate::twin::error::TwinError;
use crate::twin::events::TwinEvent;
use crate::twin::fault::{FaultRecord, FaultState};
use crate::twin::input;
use crate::twin::input::AT_LIMIT;
use crate::twin::model::{TwinModel, TwinOptions};
use crate::twin::plant::Plant;
use crate::twin::safety::SafetyMonitor;
use crate::twin::sensors::SensorNoise;
use crate::twin::state::{RunSummary, TwinObserver, TwinState};

/// A running twin: the plant, the controller that drives it, the faults injected between them
/// and the safety monitor watching the robot's sensors (a small Drake diagram).
pub struct Twin {
    model: Arc<TwinModel>,
    plant: Plant,
    controller: ServoController,
    /// The controller's settings, compiled from the model once.
    servo: ServoSettings,
    fault_state: FaultState,
    /// The extra sensors' noise.
    noise: SensorNoise,
    monitor: Option<SafetyMonitor>,
    /// An extra constant wrench on the moving ring (force N, moment about its origin N·m, base
    /// frame), for tests and calibration.
    extra_load: Option<(Vector3<f64>, Vector3<f64>)>,
    /// Events since the observer last took them.
    events: Vec<TwinEvent>,
    /// The faults seen so far.
    fault_records: Vec<FaultRecord>,
    /// Each drive's amplifier current limit in the last step, as an effort (`None`: no power).
    current_limits: [Option<f64>; ACTUATOR_COUNT],
    /// Whether the twin is settling before t = 0: the faults are read as they are at t = 0.
    settling: bool,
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
    /// (faults and monitor start at t = 0, after settling; an encoder fault already on at
    /// t = 0 is read while settling, so the ring settles where it truly starts).
    pub fn new(
        model: Arc<TwinModel>,
        base_from_ring_start: &Isometry3<f64>,
    ) -> Result<Self, TwinError> {
        let ik = model
            .robot
            .inverse_kinematics(base_from_ring_start)
            .map_err(|source| TwinError::Start { source })?;
        // The start as the encoders read it: an encoder fault present from the start (a check
        // shot's correction, which starts where the last run left an offset) is present while
        // the twin settles, so the servo holds the true start through it.
        let hold = model.faults.sense(0.0, &ik.joints.actuated());
        let plant = Plant::new(model.clone(), &ik);
        let controller = ServoController::new(hold, model.servo_preload(base_from_ring_start));
        let mut twin = Self {
            plant,
            controller,
            servo: model.servo_settings(),
            fault_state: FaultState::default(),
            noise: SensorNoise::new(&model.sensors),
            monitor: None,
            extra_load: None,
            events: Vec::new(),
            fault_records: Vec::new(),
            current_limits: [None; ACTUATOR_COUNT],
            settling: true,
            summary: RunSummary::new(&model),
            model,
        };
        let settle_steps = (twin.model.options.settle_s / twin.model.options.dt_s).round() as usize;
        for _ in 0..settle_steps {
            twin.step(&hold, &[0.0; ACTUATOR_COUNT])?;
        }
        twin.plant.reset_clock();
        twin.settling = false;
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

    /// What the robot's sensors read now, at `t`: the drives' encoders through the faults,
    /// their efforts, and the extra sensors with their noise. The force/torque sensor carries
    /// the muscles' pull and any push on the fragment: the load the pins carry, inertia aside.
    fn sense(&mut self, t: f64) -> Sensed {
        let positions = self.plant.actuated_positions();
        let mut sensed = crate::twin::fault::sensed(
            &self.model.faults,
            t,
            &positions,
            &self.plant.state.actuator_efforts,
        );
        let sensors = &self.model.sensors;
        sensed.joint_positions = self.noise.joint_encoders(sensors, &positions);
        let pull = self.plant.muscle_force_n() + self.model.faults.fragment_push_n(t);
        sensed.pin_force_in_base_n = self.noise.force(sensors, &pull);
        sensed.current_limits = self.current_limits;
        sensed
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
        // While settling, the plant's clock runs but the faults stay as they are at t = 0
        // (regression: a fault drawn in the first 0.5 s acted on the settling twin too).
        let (t0, t1) = if self.settling { (0.0, 0.0) } else { (t0, t1) };
        let supervised = self.monitor.is_some() || !model.faults.is_empty();
        let mut sensed = self.sense(t0);
        // A dual-loop drive closes on its joint-side encoder where the two disagree.
        let joint_side = model.sensors.disagreement_bounds();
        if let (Some(bound), Some(joints)) = (joint_side, sensed.joint_positions) {
            for (k, (position, joint)) in sensed.positions.iter_mut().zip(joints).enumerate() {
                if (*position - joint).abs() > bound[k] {
                    *position = joint;
                }
            }
        }
        let reference = Reference {
            setpoints: *setpoints,
            rates: *rates,
        };
        let mut drives = self
            .controller
            .command(&self.servo, &sensed, &reference, dt);
        if let Some(monitor) = &self.monitor {
            monitor.override_drives(&model.watched(), t1, &mut drives);
        }
        let mut input =
            model
                .faults
                .actuate(&model.robot, t0, t1, &model.brakes(), joint_side, drives);
        if let Some((force_n, moment_nm)) = self.extra_load {
            input.ring_wrench.force_n += force_n;
            input.ring_wrench.moment_nm += moment_nm;
        }
        if supervised {
            self.note_faults(t1);
        }
        self.plant.state.setpoints = *setpoints;
        self.current_limits = input.drives.map(|d| match d {
            input::Drive::Servo { max_effort, .. } => Some(max_effort),
            _ => None,
        });
        let result = self.plant.step(&input).map(|_| ());
        let push = model.faults.fragment_push_n(t1);
        let pull = self.plant.muscle_force_n();
        self.plant.state.bone_force_n = (pull + push).norm();
        self.plant.state.muscle_pull_n = pull.norm();
        self.plant.state.push_n = push.norm();
        self.summary.absorb(&self.plant.state);
        if self.monitor.as_ref().is_some_and(SafetyMonitor::is_stopped) {
            self.summary.peak_bone_force_after_stop_n = self
                .summary
                .peak_bone_force_after_stop_n
                .max(self.plant.state.bone_force_n);
        }
        self.note_exceedances(&model);
        result?;
        let sensed = self.sense(t1);
        if let Some(monitor) = &mut self.monitor {
            let was_stopped = monitor.is_stopped();
            let cleared = model.faults.all_cleared(t1);
            for event in monitor.observe(
                &model.watched(),
                self.plant.state.step,
                &sensed,
                setpoints,
                cleared,
            ) {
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
            self.summary.bone_force_at_overload = Some(crate::twin::state::BoneLoadParts {
                total_n: s.bone_force_n,
                muscles_n: s.muscle_pull_n,
                push_n: s.push_n,
            });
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
