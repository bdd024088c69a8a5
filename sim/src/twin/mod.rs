//! The physics twin (DESIGN §9): the Robossis robot holding the distal fragment under muscle
//! load in rapier3d-f64, driven along an actuator trajectory with a fixed step, every force it
//! takes read back each step, and divergence stopped with a diagnosis.
//!
//! Model and state are split as in MuJoCo: a [`TwinModel`] (robot, anatomy, options) is built
//! once and shared; each [`Twin`] owns its rapier world and per-step [`TwinState`], so runs can
//! go in parallel.

mod build;
mod state;

use std::sync::Arc;

use nalgebra::{Isometry3, Vector3};
use robot_model::{ACTUATOR_COUNT, ARM_COUNT, JointKind, RobotModel};
use serde::{Deserialize, Serialize};

use crate::anatomy::Anatomy;
use crate::convert::{pose_from_glam, vec_from_glam, vec_to_glam};
use crate::muscles::MuscleState;
use crate::outcome::twist_about;
use crate::trajectory::ActuatorTrajectory;
use build::Built;
pub(crate) use build::fragment_inertial;
pub use state::{RunSummary, TwinError, TwinObserver, TwinState};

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
        })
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

/// A running twin: its rapier world, servo integrators and state.
pub struct Twin {
    model: Arc<TwinModel>,
    built: Built,
    state: TwinState,
    integral: [f64; ACTUATOR_COUNT],
    saturated_s: [f64; ACTUATOR_COUNT],
    muscles: MuscleState,
    /// An extra constant wrench on the moving ring (force N, moment about its origin N·m, base
    /// frame), for tests and calibration.
    extra_load: Option<(Vector3<f64>, Vector3<f64>)>,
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

    /// Build the world with the moving ring at `base_from_ring_start`, at rest.
    pub fn new(
        model: Arc<TwinModel>,
        base_from_ring_start: &Isometry3<f64>,
    ) -> Result<Self, TwinError> {
        let ik = model
            .robot
            .inverse_kinematics(base_from_ring_start)
            .map_err(|source| TwinError::Start { source })?;
        let built = build::build(&model, &ik);
        let integral = model.servo_preload(base_from_ring_start);
        let mut twin = Self {
            state: TwinState::empty(&model),
            built,
            model,
            integral,
            saturated_s: [0.0; ACTUATOR_COUNT],
            muscles: MuscleState::default(),
            extra_load: None,
        };
        let hold = ik.joints.actuated();
        twin.state.setpoints = hold;
        twin.measure();
        let settle_steps = (twin.model.options.settle_s / twin.model.options.dt_s).round() as usize;
        for _ in 0..settle_steps {
            twin.step(&hold, &[0.0; ACTUATOR_COUNT])?;
        }
        twin.state.step = 0;
        twin.state.time_s = 0.0;
        twin.saturated_s = [0.0; ACTUATOR_COUNT];
        Ok(twin)
    }

    /// The state after the last step.
    pub fn state(&self) -> &TwinState {
        &self.state
    }

    /// The shared model.
    pub fn model(&self) -> &TwinModel {
        &self.model
    }

    /// Apply a constant extra wrench to the moving ring from now on (force N, moment about the
    /// ring's origin N·m, base frame); `None` removes it.
    pub fn set_extra_load(&mut self, load: Option<(Vector3<f64>, Vector3<f64>)>) {
        self.extra_load = load;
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
            for kind in [
                robot_model::ActuatorKind::Swing,
                robot_model::ActuatorKind::Extend,
            ] {
                let (handle, axis) = handles.actuated(kind);
                if let Some(j) = joints.get(handle) {
                    // The motor impulse acts on body 1 (the parent); the actuator effort on the
                    // child is its opposite.
                    let id = robot_model::ActuatorId { arm: i, kind };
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
            if let Some(j) = joints.get(handles.swing) {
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
        anatomy.muscles.evaluate(
            &proximal_from_distal,
            Some((to_proximal * v, to_proximal * w)),
            &mut self.muscles,
        );
        state.muscle_lengths_m.clone_from(&self.muscles.lengths_m);
        state.muscle_tensions_n.clone_from(&self.muscles.tensions_n);
    }

    /// Advance one step towards `setpoints` (moving at `rates`): servo targets with integral
    /// action, muscle forces, one rapier step, then measurement and the divergence checks.
    pub fn step(
        &mut self,
        setpoints: &[f64; ACTUATOR_COUNT],
        rates: &[f64; ACTUATOR_COUNT],
    ) -> Result<&TwinState, TwinError> {
        let options = self.model.options;
        let dt = options.dt_s;
        // Servo integrators (once per step) and gains.
        let mut targets = [(0.0, 0.0, 0.0); ACTUATOR_COUNT];
        for i in 0..ARM_COUNT {
            for slot in 0..2 {
                let k = 2 * i + slot;
                let measured = self.state.joint_values[i][2 * slot];
                self.integral[k] += options.integral_rate_per_s * (setpoints[k] - measured) * dt;
                let kind = if slot == 0 {
                    JointKind::Revolute
                } else {
                    JointKind::Prismatic
                };
                let (stiffness, damping) = self.model.servo_gains(kind);
                targets[k] = (self.integral[k], stiffness, damping);
            }
        }
        // Muscle pull on the body carrying the distal fragment, and the extra load on the ring.
        let anatomy = &self.model.anatomy;
        let to_base = anatomy.base_from_proximal.rotation;
        let force = to_base * self.muscles.force_on_distal_n;
        let moment = to_base * self.muscles.moment_on_distal_nm;
        let origin = self.state.base_from_distal.translation.vector;
        let ring_origin = self.state.base_from_ring.translation.vector;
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
        if let (Some((f, m)), Some(b)) = (self.extra_load, bodies.get_mut(self.built.ring)) {
            apply_wrench(
                b,
                &ring_pose,
                &f,
                &(m + (ring_origin - ring_pose.translation.vector).cross(&f)),
            );
        }
        // The servos update every substep, their targets interpolated from the last setpoints
        // to these (a target held over the whole step would ramp each servo's force down within
        // the step, a sawtooth of stiffness x travel per step); efforts are the step's means.
        let previous = self.state.setpoints;
        let substeps = options.substeps.max(1);
        let mut mean = JointForces::default();
        for j in 1..=substeps {
            let s = j as f64 / substeps as f64;
            for i in 0..ARM_COUNT {
                for kind in [
                    robot_model::ActuatorKind::Swing,
                    robot_model::ActuatorKind::Extend,
                ] {
                    let (joint, axis) = self.built.arms[i].actuated(kind);
                    let k = robot_model::ActuatorId { arm: i, kind }.index();
                    let (integral, stiffness, damping) = targets[k];
                    let target = previous[k] + (setpoints[k] - previous[k]) * s;
                    if let Some(joint) = self.built.world.impulse_joints.get_mut(joint, false) {
                        joint
                            .data
                            .set_motor(axis, target + integral, rates[k], stiffness, damping);
                    }
                }
            }
            self.built.world.step();
            mean.accumulate(&self.joint_forces(), 1.0 / substeps as f64);
        }
        self.state.step += 1;
        self.state.time_s = self.state.step as f64 * dt;
        self.state.setpoints = *setpoints;
        self.measure();
        self.state.actuator_efforts = mean.efforts;
        self.state.ball_forces_n = mean.balls;
        self.state.universal_forces_n = mean.universals;
        self.check()?;
        Ok(&self.state)
    }

    /// The divergence checks on the state just measured.
    fn check(&mut self) -> Result<(), TwinError> {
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
            if s.actuator_efforts[k].abs() >= 0.999 * spec.effort_rating {
                self.saturated_s[k] += self.model.options.dt_s;
                if self.saturated_s[k] > self.model.options.saturation_limit_s {
                    return Err(TwinError::Saturated {
                        step,
                        time_s,
                        actuator: spec.name.clone(),
                        rating: spec.effort_rating,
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

    /// Drive `trajectory` for `duration_s` (its end plus any hold), passing every
    /// `record_every`-th state (and the last) to `observer`.
    pub fn run(
        &mut self,
        trajectory: &ActuatorTrajectory,
        duration_s: f64,
        observer: &mut dyn TwinObserver,
    ) -> Result<RunSummary, TwinError> {
        let dt = self.model.options.dt_s;
        let steps = (duration_s / dt).round() as usize;
        let record_every = self.model.options.record_every;
        let mut summary = RunSummary::new(&self.model);
        observer.on_state(&self.state);
        for k in 1..=steps {
            // The instant this step ends at, computed as the step counter does (not time + dt).
            let (q, rates) = trajectory.at((self.state.step + 1) as f64 * dt);
            let state = self.step(&q, &rates)?;
            summary.absorb(state);
            if k % record_every == 0 || k == steps {
                observer.on_state(state);
                observer.on_progress(k, steps);
            }
        }
        summary.final_state = Some(self.state.clone());
        Ok(summary)
    }
}
