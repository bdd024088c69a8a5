//! The plant: the rapier world of robot, fragment, pins and muscles stepped under a
//! [`PlantInput`], every force read back, and divergence stopped with a diagnosis. It knows no
//! controller; what drives it is decided outside (DESIGN §2, Drake's plant/controller split).

use std::sync::Arc;

use nalgebra::{Isometry3, Vector3};
use robot_model::{ACTUATOR_COUNT, ARM_COUNT, ActuatorId, ActuatorKind, JointKind};

use crate::anatomy::alignment::twist_about;
use crate::anatomy::muscles::MuscleState;
use crate::twin::build::{self, Built};
use crate::twin::convert::{pose_from_glam, vec_from_glam, vec_to_glam};
use crate::twin::input::{Drive, PlantInput, Wrench};
use crate::twin::reduced::{ArmDofs, ReducedDrives, Setting};
use crate::twin::{TwinError, TwinModel, TwinState};
use rapier3d_f64::prelude::RigidBodyHandle;

/// Actuator efforts (N·m, N) and the ball and universal-joint reactions (N, base frame) of one
/// substep, or their mean over a step.
#[derive(Debug, Clone, Copy, Default)]
struct JointForces {
    efforts: [f64; ACTUATOR_COUNT],
    balls: [Vector3<f64>; ARM_COUNT],
    universals: [Vector3<f64>; ARM_COUNT],
}

impl JointForces {
    fn accumulate(&mut self, other: &Self, weight: f64) {
        for (a, b) in self.efforts.iter_mut().zip(other.efforts) {
            *a += weight * b;
        }
        for (a, b) in self.balls.iter_mut().zip(other.balls) {
            *a += weight * b;
        }
        for (a, b) in self.universals.iter_mut().zip(other.universals) {
            *a += weight * b;
        }
    }
}

/// Apply a force and a moment about the body frame's origin (base frame, N and N·m) to a body,
/// as a force at its centre of mass plus the matching torque. The centre of mass comes from the
/// body's pose and local mass properties, because rapier's cached world centre of mass is only
/// valid after a step.
fn apply_wrench(
    body: &mut rapier3d_f64::prelude::RigidBody,
    base_from_body: &Isometry3<f64>,
    force: &Vector3<f64>,
    moment_about_origin: &Vector3<f64>,
) {
    let local_com = vec_from_glam(body.mass_properties().local_mprops.local_com);
    let com = base_from_body * nalgebra::Point3::from(local_com);
    let lever = com.coords - base_from_body.translation.vector;
    body.add_force(vec_to_glam(force), false);
    body.add_torque(
        vec_to_glam(&(moment_about_origin - lever.cross(force))),
        false,
    );
}

/// The plant's world and per-step state.
pub(crate) struct Plant {
    model: Arc<TwinModel>,
    built: Built,
    pub(crate) state: TwinState,
    muscles: MuscleState,
    /// Where each brake or jam holds its joint (true joint coordinates), while it does.
    held_at: [Option<f64>; ACTUATOR_COUNT],
    saturated_s: [f64; ACTUATOR_COUNT],
    /// The muscle tone of the last step's input.
    tone: f64,
    /// The pin stiffness scale last set.
    pin_scale: f64,
    /// The multibody arms, when the arms are multibodies.
    reduced_arms: Option<[(ArmDofs, [RigidBodyHandle; 3]); ARM_COUNT]>,
    /// The multibody drives' workspace.
    reduced: ReducedDrives,
    /// The last step's input.
    last_input: Option<PlantInput>,
    /// The forces applied on the fragment and on the ring over the last step, base frame, N.
    last_loads_n: Option<[Vector3<f64>; 2]>,
    /// The mean efforts of the step before the last, when the last was taken in a transient
    /// (multibody arms).
    transient_efforts: Option<[f64; ACTUATOR_COUNT]>,
}

impl Plant {
    /// The world of `model` with the moving ring at `start`, at rest.
    pub fn new(model: Arc<TwinModel>, start: &robot_model::IkSolution) -> Self {
        let built = build::build(&model, start);
        let reduced_arms = built.reduced_arms();
        let mut plant = Self {
            reduced_arms,
            reduced: ReducedDrives::default(),
            last_input: None,
            last_loads_n: None,
            transient_efforts: None,
            state: TwinState::empty(&model),
            built,
            model,
            muscles: MuscleState::default(),
            held_at: [None; ACTUATOR_COUNT],
            saturated_s: [0.0; ACTUATOR_COUNT],
            tone: 1.0,
            pin_scale: 1.0,
        };
        plant.state.setpoints = start.joints.actuated();
        plant.measure();
        plant
    }

    /// Restart the clock and the saturation timers (after settling).
    pub fn reset_clock(&mut self) {
        self.state.step = 0;
        self.state.time_s = 0.0;
        self.saturated_s = [0.0; ACTUATOR_COUNT];
    }

    /// The actuated joints' true values (swing rad, extend m, per arm).
    pub fn actuated_positions(&self) -> [f64; ACTUATOR_COUNT] {
        std::array::from_fn(|k| {
            let id = ActuatorId::ALL[k];
            self.state.joint_values[id.arm][match id.kind {
                ActuatorKind::Swing => 0,
                ActuatorKind::Extend => 2,
            }]
        })
    }

    /// The muscles' total pull on the distal fragment at the last measurement, base frame, N.
    pub fn muscle_force_n(&self) -> Vector3<f64> {
        self.model.anatomy.base_from_proximal.rotation * self.muscles.force_on_distal_n
    }

    fn body_pose(&self, handle: rapier3d_f64::prelude::RigidBodyHandle) -> Isometry3<f64> {
        self.built
            .world
            .bodies
            .get(handle)
            .map_or_else(Isometry3::identity, |b| pose_from_glam(b.position()))
    }

    /// Actuator efforts and joint reactions from the last substep's impulses.
    fn joint_forces(&self) -> JointForces {
        let dt_sub = self.built.world.integration_parameters.dt;
        let mut out = JointForces::default();
        let joints = &self.built.world.impulse_joints;
        for (i, arm) in self.model.robot.arms.iter().enumerate() {
            let handles = self.built.arms[i];
            let rod = self.body_pose(handles.rod);
            for kind in [ActuatorKind::Swing, ActuatorKind::Extend] {
                let Some((handle, axis)) = handles.actuated(kind) else {
                    continue;
                };
                if let Some(j) = joints.get(handle) {
                    // The motor impulse acts on body 1 (the parent); the actuator effort on the
                    // child is its opposite.
                    let id = ActuatorId { arm: i, kind };
                    out.efforts[id.index()] = -j.data.motors[axis as usize].impulse / dt_sub;
                }
            }
            if let Some(j) = joints.get(handles.ball) {
                // Ball impulses are along frame 1 (the rod's ball frame); the constraint pushes
                // body 2 (the ring) with minus this.
                let frame = rod.rotation * arm.ball.rod_from_ball.rotation;
                let impulse = Vector3::new(j.impulses[0], j.impulses[1], j.impulses[2]);
                out.balls[i] = -(frame * impulse) / dt_sub;
            }
            if let build::ArmJoints::Impulse { swing, .. } = handles.joints
                && let Some(j) = joints.get(swing)
            {
                let frame =
                    arm.swing.parent_from_joint.rotation * build::axis_frame(&arm.swing.axis);
                let impulse = Vector3::new(j.impulses[0], j.impulses[1], j.impulses[2]);
                out.universals[i] = -(frame * impulse) / dt_sub;
            }
        }
        out
    }

    /// Read joint values, forces, muscles, closure residual and alignment from the world.
    fn measure(&mut self) {
        let robot = &self.model.robot;
        let forces = self.joint_forces();
        let ring_pose = self.body_pose(self.built.ring);
        let fragment_pose = match self.built.pins {
            None => ring_pose * self.model.ring_from_distal,
            Some(_) => self.body_pose(self.built.fragment),
        };
        let state = &mut self.state;
        state.base_from_ring = ring_pose;
        state.actuator_efforts = forces.efforts;
        state.ball_forces_n = forces.balls;
        state.universal_forces_n = forces.universals;
        state.loop_residual_m = 0.0;
        for (i, arm) in robot.arms.iter().enumerate() {
            let handles = self.built.arms[i];
            let poses: [Isometry3<f64>; 3] = std::array::from_fn(|k| {
                self.built
                    .world
                    .bodies
                    .get(handles.bodies()[k])
                    .map_or_else(Isometry3::identity, |b| pose_from_glam(b.position()))
            });
            let parent = [Isometry3::identity(), poses[0], poses[1]];
            for (k, spec) in [&arm.swing, &arm.tilt, &arm.extend].into_iter().enumerate() {
                let rel = spec.parent_from_joint.inverse() * parent[k].inverse() * poses[k];
                state.joint_values[i][k] = match spec.kind {
                    JointKind::Revolute => twist_about(&rel.rotation, &spec.axis),
                    JointKind::Prismatic => rel.translation.vector.dot(&spec.axis),
                };
            }
            let rod_side = poses[2] * arm.ball.rod_from_ball;
            let ring_side = ring_pose * arm.ball.ring_from_ball;
            let gap = (rod_side.translation.vector - ring_side.translation.vector).norm();
            state.loop_residual_m = state.loop_residual_m.max(gap);
            state.cone_rad[i] = (rod_side.rotation * Vector3::z())
                .dot(&(ring_side.rotation * Vector3::z()))
                .clamp(-1.0, 1.0)
                .acos();
        }
        let anatomy = &self.model.anatomy;
        let proximal_from_distal = anatomy.base_from_proximal.inverse() * fragment_pose;
        state.base_from_distal = fragment_pose;
        state.alignment = anatomy.alignment_error(&proximal_from_distal);
        // Muscles at the current pose and velocity.
        let (v, w) = self.built.world.bodies.get(self.built.fragment).map_or(
            (Vector3::zeros(), Vector3::zeros()),
            |b| {
                let com = vec_from_glam(b.center_of_mass());
                let v_origin = vec_from_glam(b.linvel())
                    + vec_from_glam(b.angvel()).cross(&(fragment_pose.translation.vector - com));
                (v_origin, vec_from_glam(b.angvel()))
            },
        );
        let to_proximal = anatomy.base_from_proximal.rotation.inverse();
        anatomy.muscles.evaluate_with_tone(
            &proximal_from_distal,
            Some((to_proximal * v, to_proximal * w)),
            self.tone,
            &mut self.muscles,
        );
        state.muscle_lengths_m.clone_from(&self.muscles.lengths_m);
        state.muscle_tensions_n.clone_from(&self.muscles.tensions_n);
    }

    /// Apply the muscles' pull and the input's extra wrenches to the bodies for this step.
    /// Returns the forces applied on the fragment and on the ring, base frame, N.
    fn apply_loads(&mut self, input: &PlantInput) -> [Vector3<f64>; 2] {
        let anatomy = &self.model.anatomy;
        let to_base = anatomy.base_from_proximal.rotation;
        let force = to_base * self.muscles.force_on_distal_n + input.fragment_wrench.force_n;
        let moment = to_base * self.muscles.moment_on_distal_nm + input.fragment_wrench.moment_nm;
        let origin = self.state.base_from_distal.translation.vector;
        let ring_pose = self.state.base_from_ring;
        let fragment_pose = self.state.base_from_distal;
        let bodies = &mut self.built.world.bodies;
        for handle in [self.built.ring, self.built.fragment] {
            if let Some(b) = bodies.get_mut(handle) {
                // Rapier keeps user forces and torques until they are cleared, each separately.
                b.reset_forces(false);
                b.reset_torques(false);
            }
        }
        // The pull is given about the distal origin; the body is the ring itself when the pins
        // are rigid, so the moment is carried over to that body's own origin.
        let base_from_body = if self.built.fragment == self.built.ring {
            ring_pose
        } else {
            fragment_pose
        };
        if let Some(b) = bodies.get_mut(self.built.fragment) {
            apply_wrench(
                b,
                &base_from_body,
                &force,
                &(moment + (origin - base_from_body.translation.vector).cross(&force)),
            );
        }
        let Wrench {
            force_n: f,
            moment_nm: m,
        } = input.ring_wrench;
        if !input.ring_wrench.is_zero()
            && let Some(b) = bodies.get_mut(self.built.ring)
        {
            apply_wrench(b, &ring_pose, &f, &m);
        }
        [force, f]
    }

    /// Set the compliant pins' stiffness to `scale` times as built (and the damping to match).
    fn set_pin_stiffness(&mut self, scale: f64) {
        let (Some(handle), Some(compliance)) = (self.built.pins, self.model.options.pin_compliance)
        else {
            return;
        };
        let Some(joint) = self.built.world.impulse_joints.get_mut(handle, false) else {
            return;
        };
        for (axis, k, m) in build::pin_axes(&self.model, &compliance) {
            let k = k * scale;
            joint
                .data
                .set_motor(axis, 0.0, 0.0, k, 2.0 * (k * m).sqrt());
        }
    }

    /// A drive's servo setting at substep fraction `s` of the step.
    fn motor_of(&self, k: usize, drive: &Drive, s: f64) -> Setting {
        let lock = |at: f64, max: f64, slips: bool| {
            let kind = self.model.robot.actuator(ActuatorId::ALL[k]).kind;
            let (stiffness, damping) = self.model.servo_gains(kind);
            let o = &self.model.options;
            Setting {
                target: at,
                rate: 0.0,
                stiffness: stiffness * o.lock_stiffness_scale,
                damping: damping * o.lock_damping_scale,
                max_effort: max,
                slips,
            }
        };
        let here = self.held_at[k].unwrap_or(0.0);
        match *drive {
            Drive::Servo {
                target_start,
                target_end,
                rate,
                stiffness,
                damping,
                max_effort,
            } => Setting {
                target: target_start + (target_end - target_start) * s,
                rate,
                stiffness,
                damping,
                max_effort,
                slips: false,
            },
            Drive::Limp => Setting {
                target: 0.0,
                rate: 0.0,
                stiffness: 0.0,
                damping: 0.0,
                max_effort: 0.0,
                slips: false,
            },
            Drive::Brake { holding_effort } => lock(here, holding_effort, true),
            Drive::Jammed => lock(here, f64::MAX, false),
        }
    }

    /// The substeps of this step (multibody arms): the transient count
    /// ([`TwinOptions::transient_substeps`]) when a drive's effort would jump at the step's
    /// start or within it, by more than the transient tolerance of its rating, or the load
    /// changed (`load_change_n`, N) by more than that share of the least extend rating, or when
    /// the last step was in a transient and a drive's mean effort still moved by that much; the
    /// usual count otherwise.
    ///
    /// [`TwinOptions::transient_substeps`]: crate::twin::model::TwinOptions::transient_substeps
    fn substeps_for(&self, input: &PlantInput, load_change_n: f64) -> usize {
        let options = &self.model.options;
        let usual = options.substeps.max(1);
        let Some(arms) = &self.reduced_arms else {
            return usual;
        };
        let fine = options.transient_substeps.max(usual);
        if fine == usual {
            return usual;
        }
        let settings: [Setting; ACTUATOR_COUNT] =
            std::array::from_fn(|k| self.motor_of(k, &input.drives[k], 0.0));
        let at_start = self.reduced.jumps(&self.built.world, arms, &settings);
        // Within the step: a target that moves otherwise than its rate says (an encoder's
        // jump comes in over one step) moves the servo's effort by stiffness times the
        // difference, up to its limit.
        let jumps: [f64; ACTUATOR_COUNT] = std::array::from_fn(|k| {
            let (start, end) = (&settings[k], self.motor_of(k, &input.drives[k], 1.0));
            let unforeseen = end.target - start.target - start.rate * options.dt_s;
            at_start[k].max(
                (start.stiffness * unforeseen)
                    .abs()
                    .min(start.max_effort.max(0.0)),
            )
        });
        let ratings = self.model.robot.actuators().map(|a| a.effort_rating);
        let tolerance = |k: usize| options.transient_tolerance * ratings[k];
        let least_force_rating = ActuatorId::ALL
            .iter()
            .filter(|id| id.kind == ActuatorKind::Extend)
            .map(|id| ratings[id.index()])
            .fold(f64::INFINITY, f64::min);
        let jumped = (0..ACTUATOR_COUNT).any(|k| jumps[k] > tolerance(k))
            || load_change_n > options.transient_tolerance * least_force_rating;
        let settling = self.transient_efforts.is_some_and(|last| {
            (0..ACTUATOR_COUNT)
                .any(|k| (self.state.actuator_efforts[k] - last[k]).abs() > tolerance(k))
        });
        if jumped || settling { fine } else { usual }
    }

    /// Advance one step under `input`: loads, the drives every substep, one rapier step per
    /// substep, then measurement and the divergence checks.
    pub fn step(&mut self, input: &PlantInput) -> Result<&TwinState, TwinError> {
        let options = self.model.options;
        let positions = self.actuated_positions();
        for (k, drive) in input.drives.iter().enumerate() {
            self.held_at[k] = match (drive.is_held(), self.held_at[k]) {
                (true, Some(at)) => Some(at),
                (true, None) => Some(positions[k]),
                (false, _) => None,
            };
        }
        if self.tone != input.muscle_tone {
            // The tone acts from this step; the pull applied now is re-evaluated with it.
            self.tone = input.muscle_tone;
            self.measure();
        }
        let pin_scale_change = (input.pin_stiffness_scale - self.pin_scale).abs();
        if self.pin_scale != input.pin_stiffness_scale {
            self.pin_scale = input.pin_stiffness_scale;
            self.set_pin_stiffness(input.pin_stiffness_scale);
        }
        let loads = self.apply_loads(input);
        // The load's change this step: the forces applied, and the pins' share of the pull
        // that a change of their stiffness moves at once.
        let load_change_n = self.last_loads_n.map_or(0.0, |last| {
            (loads[0] - last[0]).norm() + (loads[1] - last[1]).norm()
        }) + pin_scale_change * loads[0].norm();
        self.last_loads_n = Some(loads);
        // The servos update every substep, their targets interpolated from the step's start to
        // its end (a target held over the whole step would ramp each servo's force down within
        // the step, a sawtooth of stiffness x travel per step); efforts are the step's means.
        let substeps = self.substeps_for(input, load_change_n);
        let before = self.state.actuator_efforts;
        let mut mean = JointForces::default();
        // A load or a limit that changed since the last step can take a drive past its limit
        // within a substep, unforeseen: the multibody drives keep the world to take it again.
        let changed = self
            .last_input
            .is_none_or(|last| !last.same_loads_and_limits(input));
        self.last_input = Some(*input);
        for j in 1..=substeps {
            let s = j as f64 / substeps as f64;
            let settings: [Setting; ACTUATOR_COUNT] =
                std::array::from_fn(|k| self.motor_of(k, &input.drives[k], s));
            if let Some(arms) = &self.reduced_arms {
                let world = &mut self.built.world;
                let dt = options.dt_s / substeps as f64;
                world.integration_parameters.dt = dt;
                let efforts = self
                    .reduced
                    .substep(world, arms, &settings, dt, changed && j == 1);
                let mut forces = self.joint_forces();
                let world = &self.built.world;
                forces.efforts = efforts;
                forces.universals = self.reduced.universals(
                    &world.bodies,
                    arms,
                    &forces.balls,
                    &vec_from_glam(world.gravity),
                    dt,
                );
                mean.accumulate(&forces, 1.0 / substeps as f64);
                continue;
            }
            for (k, setting) in settings.iter().enumerate() {
                let id = ActuatorId::ALL[k];
                let Some((handle, axis)) = self.built.arms[id.arm].actuated(id.kind) else {
                    continue;
                };
                if let Some(joint) = self.built.world.impulse_joints.get_mut(handle, false) {
                    joint
                        .data
                        .set_motor(
                            axis,
                            setting.target,
                            setting.rate,
                            setting.stiffness,
                            setting.damping,
                        )
                        .set_motor_max_force(axis, setting.max_effort);
                }
            }
            self.built.world.step();
            mean.accumulate(&self.joint_forces(), 1.0 / substeps as f64);
        }
        self.state.step += 1;
        self.state.time_s = self.state.step as f64 * options.dt_s;
        self.measure();
        self.state.transient = substeps != options.substeps.max(1);
        self.state.actuator_efforts = mean.efforts;
        self.transient_efforts = self.state.transient.then_some(before);
        // A brake at its holding effort slips: it holds from where the joint has got to, as
        // friction does, rather than pulling it back.
        let positions = self.actuated_positions();
        for (k, drive) in input.drives.iter().enumerate() {
            if let Drive::Brake { holding_effort } = *drive
                && mean.efforts[k].abs() >= crate::twin::input::AT_LIMIT * holding_effort
            {
                self.held_at[k] = Some(positions[k]);
            }
        }
        self.state.ball_forces_n = mean.balls;
        self.state.universal_forces_n = mean.universals;
        self.check(input)?;
        Ok(&self.state)
    }

    /// The divergence checks on the state just measured.
    fn check(&mut self, input: &PlantInput) -> Result<(), TwinError> {
        let s = &self.state;
        let (step, time_s) = (s.step, s.time_s);
        if !s.is_finite() {
            return Err(TwinError::NonFinite { step, time_s });
        }
        if s.loop_residual_m > self.model.options.loop_tolerance_m {
            return Err(TwinError::LoopOpened {
                step,
                time_s,
                residual_m: s.loop_residual_m,
                tolerance_m: self.model.options.loop_tolerance_m,
            });
        }
        let robot = &self.model.robot;
        for (k, spec) in robot.actuators().iter().enumerate() {
            // A servo held at its force limit; brakes, jams and limp drives have none.
            let limit = match input.drives[k] {
                Drive::Servo { max_effort, .. } => max_effort.min(spec.effort_rating),
                _ => f64::INFINITY,
            };
            if s.actuator_efforts[k].abs() >= crate::twin::input::AT_LIMIT * limit {
                self.saturated_s[k] += self.model.options.dt_s;
                if self.saturated_s[k] > self.model.options.saturation_limit_s {
                    return Err(TwinError::Saturated {
                        step,
                        time_s,
                        actuator: spec.name.clone(),
                        rating: limit,
                        duration_s: self.saturated_s[k],
                    });
                }
            } else {
                self.saturated_s[k] = 0.0;
            }
        }
        for (i, arm) in robot.arms.iter().enumerate() {
            for (k, spec) in [&arm.swing, &arm.tilt, &arm.extend].into_iter().enumerate() {
                let value = s.joint_values[i][k];
                if !(spec.lower..=spec.upper).contains(&value) {
                    return Err(TwinError::JointOutOfRange {
                        step,
                        time_s,
                        joint: spec.name.clone(),
                        value,
                        lower: spec.lower,
                        upper: spec.upper,
                    });
                }
            }
            if s.cone_rad[i] > arm.ball.cone_half_angle_rad {
                return Err(TwinError::JointOutOfRange {
                    step,
                    time_s,
                    joint: arm.ball.name.clone(),
                    value: s.cone_rad[i],
                    lower: 0.0,
                    upper: arm.ball.cone_half_angle_rad,
                });
            }
        }
        Ok(())
    }
}
