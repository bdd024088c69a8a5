//! The arms in reduced coordinates (`simulation.arms = "multibody"`): each arm a rapier
//! multibody (swing, tilt, extend), the drives applied by the plant as generalized forces whose
//! value it knows exactly, and the universal joints' reactions from the arms' momentum.
//!
//! Each drive is a PD servo integrated implicitly: rapier's multibody joint spring (stiffness
//! `k`, rest `r`) and joint damping `c` enter the generalized dynamics by backward Euler, so over
//! a substep of `dt` the drive applies exactly
//!
//! ```text
//! τ = −k (q − r) − (k dt + c) v⁺
//! ```
//!
//! with `q` the coordinate at the substep's start and `v⁺` the velocity at its end (the closure
//! impulses are solved against the same augmented mass, so they see the drive's stiffness too).
//! The target velocity's feed-forward `c · rate` is folded into the rest, `r = target + c rate /
//! k`. An explicit PD at the servo's gains would need `dt < 2 m / c`: 0.4 ms for an extend drive
//! at 5 kN·s/m behind about 1 kg. The implicit one is stable at any step.
//!
//! A drive whose effort would pass its limit applies the limit itself, as a constant generalized
//! force: a pure torque on the cross about the swing axis, or equal and opposite forces along
//! the extend axis on the rod and the cylinder through one point. A brake at its holding effort
//! slips the same way.

use nalgebra::{Isometry3, Vector3};
use rapier3d_f64::prelude::{
    ImpulseJointSet, IslandManager, MultibodyJointHandle, MultibodyJointSet, PhysicsWorld,
    RigidBodyHandle, RigidBodySet,
};
use robot_model::{ACTUATOR_COUNT, ARM_COUNT, ActuatorId, ActuatorKind};

use crate::twin::convert::{pose_from_glam, vec_from_glam, vec_to_glam};

/// The multibody joints of one arm.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ArmDofs {
    /// Fixed ring to cross (actuated).
    pub swing: MultibodyJointHandle,
    /// Cross to cylinder (passive).
    pub tilt: MultibodyJointHandle,
    /// Cylinder to rod (actuated).
    pub extend: MultibodyJointHandle,
}

impl ArmDofs {
    /// The joint an actuator of this arm drives.
    pub fn actuated(&self, kind: ActuatorKind) -> MultibodyJointHandle {
        match kind {
            ActuatorKind::Swing => self.swing,
            ActuatorKind::Extend => self.extend,
        }
    }
}

/// The rapier spatial axis index of a joint's one degree of freedom (x along the joint axis:
/// 0 for a prismatic joint, 3 for a revolute one).
fn spatial_axis(kind: ActuatorKind) -> usize {
    match kind {
        ActuatorKind::Swing => 3,
        ActuatorKind::Extend => 0,
    }
}

/// Set each multibody joint of `dofs` to its value (rad or m) and the link poses to match;
/// zero every joint's damping (rapier gives angular joints a default damping of 0.1) and give
/// the swing its motor's armature, kg·m².
pub(crate) fn set_coordinates(
    joints: &mut MultibodyJointSet,
    bodies: &mut RigidBodySet,
    dofs: &ArmDofs,
    values: &[f64; 3],
    swing_armature_kg_m2: f64,
) {
    for (handle, value) in [dofs.swing, dofs.tilt, dofs.extend].into_iter().zip(values) {
        if let Some((mb, link)) = joints.get_mut(handle)
            && let Some(l) = mb.link_mut(link)
        {
            l.joint.apply_displacement(&[*value]);
        }
    }
    if let Some((mb, link)) = joints.get_mut(dofs.swing) {
        mb.damping_mut().fill(0.0);
        if let Some(i) = mb.link(link).map(|l| l.assembly_id()) {
            mb.armature_mut()[i] = swing_armature_kg_m2;
        }
        mb.forward_kinematics(bodies, false);
        mb.update_rigid_bodies(bodies, true);
    }
}

/// How a drive acts over one substep.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Action {
    /// The implicit PD: stiffness, rest, damping, and the coordinate at the substep's start.
    Spring { k: f64, rest: f64, c: f64, q: f64 },
    /// A constant generalized force, N·m or N.
    Force(f64),
}

/// The drives' actions over the current substep, and what they applied.
#[derive(Debug, Clone, Default)]
pub(crate) struct ReducedDrives {
    actions: [Option<Action>; ACTUATOR_COUNT],
    /// Each drive held at its limit over the last substep while its servo law would still ask
    /// for more: the sign of the limit it gave (it gives this substep's limit, which a brake's
    /// engagement raises from step to step).
    saturated: [Option<f64>; ACTUATOR_COUNT],
    /// Where each slipping drive holds from after a substep at its limit within the step, rad
    /// or m (a brake's friction moves with the joint), kept while the drive is a brake.
    anchors: [Option<f64>; ACTUATOR_COUNT],
    /// Each arm's links' centre-of-mass velocities at the substep's start, base frame, m/s.
    com_velocities: [[Vector3<f64>; 3]; ARM_COUNT],
    /// Each drive's effort over the last substep taken (N·m or N; `None` before the first).
    last_efforts: Option<[f64; ACTUATOR_COUNT]>,
}

/// One drive's setting for a substep: target (rad or m), target rate (per s), stiffness,
/// damping, largest effort, and whether the drive slips at its limit (a brake, whose friction
/// holds from wherever the joint has got to) or keeps its target (a servo).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Setting {
    pub target: f64,
    pub rate: f64,
    pub stiffness: f64,
    pub damping: f64,
    pub max_effort: f64,
    pub slips: bool,
}

/// Everything a rapier step changes, to take a substep again.
struct Snapshot {
    bodies: RigidBodySet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    islands: IslandManager,
}

impl Snapshot {
    fn of(world: &PhysicsWorld) -> Self {
        Self {
            bodies: world.bodies.clone(),
            impulse_joints: world.impulse_joints.clone(),
            multibody_joints: world.multibody_joints.clone(),
            islands: world.islands.clone(),
        }
    }

    fn restore(&self, world: &mut PhysicsWorld) {
        world.bodies.clone_from(&self.bodies);
        world.impulse_joints.clone_from(&self.impulse_joints);
        world.multibody_joints.clone_from(&self.multibody_joints);
        world.islands.clone_from(&self.islands);
    }
}

/// A drive's coordinate (rad or m) and velocity (rad/s or m/s) now.
fn coordinate(
    joints: &MultibodyJointSet,
    handle: MultibodyJointHandle,
    kind: ActuatorKind,
) -> (f64, f64) {
    joints
        .get(handle)
        .and_then(|(mb, link)| {
            mb.link(link).map(|l| {
                (
                    l.joint.coords()[spatial_axis(kind)],
                    mb.generalized_velocity()[l.assembly_id()],
                )
            })
        })
        .unwrap_or((0.0, 0.0))
}

/// The rest of a drive's implicit spring: its target with the rate's feed-forward folded in,
/// or where a slipping drive last slipped to, `anchor` (rad or m; the coordinate itself when
/// the drive has no stiffness).
fn rest_of(setting: &Setting, anchor: Option<f64>, q: f64) -> f64 {
    match anchor {
        _ if setting.stiffness <= 0.0 => q,
        Some(at) if setting.slips => at,
        _ => setting.target + setting.damping * setting.rate / setting.stiffness,
    }
}

impl ReducedDrives {
    /// How far each drive's effort would jump at a step's start under its new `settings`, N·m
    /// or N: its servo law at the state now, held to its limit, less the effort it gave over
    /// the last substep. The implicit spring's effort over a substep is its law at the
    /// substep's end state, so a setting that carries on smoothly from the last jumps by
    /// nothing; a jumped target (an encoder's step), a brake's engagement or a drive going
    /// limp jumps by the effort it changes at once. Zeros before the first substep.
    pub fn jumps(
        &self,
        world: &PhysicsWorld,
        arms: &[(ArmDofs, [RigidBodyHandle; 3]); ARM_COUNT],
        settings: &[Setting; ACTUATOR_COUNT],
    ) -> [f64; ACTUATOR_COUNT] {
        let Some(last) = self.last_efforts else {
            return [0.0; ACTUATOR_COUNT];
        };
        std::array::from_fn(|n| {
            let id = ActuatorId::ALL[n];
            let setting = &settings[n];
            let (q, v) = coordinate(
                &world.multibody_joints,
                arms[id.arm].0.actuated(id.kind),
                id.kind,
            );
            let law = -setting.stiffness * (q - rest_of(setting, self.anchors[n], q))
                - setting.damping * v;
            let max = setting.max_effort.max(0.0);
            (law.clamp(-max, max) - last[n]).abs()
        })
    }

    /// One substep of `dt` s of `world` with the drives at `settings`; returns each drive's
    /// effort over it (N·m or N, positive along its joint axis).
    ///
    /// A drive whose servo law would pass its limit gives the limit, exactly: when a drive may
    /// come near its limit this substep (its effort last substep or now past half of it, or the
    /// plant's loads or limits changed, `inputs_changed`) the world is kept, and a substep in
    /// which a spring passed its limit is taken again with that drive at its limit. A drive
    /// stays at its limit while its servo law, at the state reached, still asks for more. A
    /// brake at its limit slips: from the next substep it holds from where the joint got to
    /// (its friction moves with the joint; without it, the lock's pull back to where it
    /// engaged, 100 times a servo's stiffness, made a bang-bang of full rating either way).
    /// A slipping brake holds from where it last slipped to, from one step to the next (the
    /// plant's own anchor, `Setting::target`, moves only when a whole step's mean effort is at
    /// the limit: at fine substeps a step that slipped in some substeps and held in others fell
    /// back to it, and the brake pulled the joint back at its full rating).
    pub fn substep(
        &mut self,
        world: &mut PhysicsWorld,
        arms: &[(ArmDofs, [RigidBodyHandle; 3]); ARM_COUNT],
        settings: &[Setting; ACTUATOR_COUNT],
        dt: f64,
        inputs_changed: bool,
    ) -> [f64; ACTUATOR_COUNT] {
        for (anchor, setting) in self.anchors.iter_mut().zip(settings) {
            if !setting.slips {
                *anchor = None;
            }
        }
        let mut forced: [Option<f64>; ACTUATOR_COUNT] = std::array::from_fn(|n| {
            self.saturated[n].map(|sign| settings[n].max_effort.copysign(sign))
        });
        let near_limit = settings.iter().enumerate().any(|(n, setting)| {
            let id = ActuatorId::ALL[n];
            let (q, v) = coordinate(
                &world.multibody_joints,
                arms[id.arm].0.actuated(id.kind),
                id.kind,
            );
            let k = setting.stiffness;
            let now = (-k * (q - rest_of(setting, self.anchors[n], q))
                - (k * dt + setting.damping) * v)
                .abs();
            let last = match self.actions[n] {
                Some(Action::Force(f)) => f.abs(),
                _ => 0.0,
            };
            setting.max_effort.is_finite() && now.max(last) > 0.5 * setting.max_effort
        });
        let snapshot = (near_limit || inputs_changed).then(|| Snapshot::of(world));
        let efforts = loop {
            self.apply(world, arms, settings, &forced);
            world.step();
            let efforts = self.efforts(&world.multibody_joints, arms, dt);
            let mut again = false;
            for (n, e) in efforts.iter().enumerate() {
                let max = settings[n].max_effort;
                if matches!(self.actions[n], Some(Action::Spring { .. })) && e.abs() > max {
                    forced[n] = Some(max.copysign(*e));
                    again = true;
                }
            }
            match &snapshot {
                Some(s) if again => s.restore(world),
                _ => break efforts,
            }
        };
        self.last_efforts = Some(efforts);
        // Still at the limit where the servo law, at the state reached, asks for more.
        for (n, setting) in settings.iter().enumerate() {
            let id = ActuatorId::ALL[n];
            self.saturated[n] = match self.actions[n] {
                // A limp drive's law is zero, so it never stays.
                Some(Action::Force(f)) => {
                    let (q, v) = coordinate(
                        &world.multibody_joints,
                        arms[id.arm].0.actuated(id.kind),
                        id.kind,
                    );
                    // A brake at its limit slipped: it holds from here on, its lock still
                    // wound to the limit it slipped at (k (anchor - q) = f), as a stuck
                    // friction contact's elastic deflection stays. An anchor put at `q`
                    // itself unloaded the lock at each slip: the load took it up again,
                    // overshot the limit and slipped again, a ratchet that crept under a
                    // load below the holding effort.
                    if setting.slips && setting.stiffness > 0.0 {
                        self.anchors[n] = Some(q + f / setting.stiffness);
                    }
                    let law = -setting.stiffness * (q - rest_of(setting, self.anchors[n], q))
                        - setting.damping * v;
                    (law.abs() > setting.max_effort && law.signum() == f.signum())
                        .then_some(law.signum())
                }
                _ => None,
            };
        }
        efforts
    }

    /// Before a substep: set each drive's spring and damping, or its force (those in `forced`
    /// at the force given there), and note the arms' velocities for the reactions.
    fn apply(
        &mut self,
        world: &mut PhysicsWorld,
        arms: &[(ArmDofs, [RigidBodyHandle; 3]); ARM_COUNT],
        settings: &[Setting; ACTUATOR_COUNT],
        forced: &[Option<f64>; ACTUATOR_COUNT],
    ) {
        let (joints, bodies) = (&mut world.multibody_joints, &mut world.bodies);
        for (i, (_, links)) in arms.iter().enumerate() {
            for (k, handle) in links.iter().enumerate() {
                if let Some(b) = bodies.get_mut(*handle) {
                    b.reset_forces(false);
                    b.reset_torques(false);
                    self.com_velocities[i][k] = vec_from_glam(b.linvel());
                }
            }
        }
        for (n, setting) in settings.iter().enumerate() {
            let id = ActuatorId::ALL[n];
            let (dofs, links) = &arms[id.arm];
            let handle = dofs.actuated(id.kind);
            let (q, _) = coordinate(joints, handle, id.kind);
            let Some((mb, link)) = joints.get_mut(handle) else {
                continue;
            };
            let Some(index) = mb.link(link).map(|l| l.assembly_id()) else {
                continue;
            };
            let axis = spatial_axis(id.kind);
            let (k, c) = (setting.stiffness, setting.damping);
            let action = match forced[n] {
                Some(f) => Action::Force(f),
                // No stiffness, no damping, no effort: a limp drive.
                None if k == 0.0 && c == 0.0 => Action::Force(0.0),
                None => Action::Spring {
                    k,
                    rest: rest_of(setting, self.anchors[n], q),
                    c,
                    q,
                },
            };
            let (spring_k, spring_rest, damping) = match action {
                Action::Spring { k, rest, c, .. } => (k, rest, c),
                Action::Force(_) => (0.0, 0.0, 0.0),
            };
            if let Some(l) = mb.link_mut(link) {
                l.joint.set_spring(axis, spring_k, spring_rest);
            }
            mb.damping_mut()[index] = damping;
            if let Action::Force(f) = action
                && f != 0.0
            {
                apply_generalized_force(bodies, id.kind, links, &mb_axis(mb, link), f);
            }
            self.actions[n] = Some(action);
        }
    }

    /// After the substep: each drive's effort (N·m or N, positive along its joint axis).
    fn efforts(
        &self,
        joints: &MultibodyJointSet,
        arms: &[(ArmDofs, [RigidBodyHandle; 3]); ARM_COUNT],
        dt: f64,
    ) -> [f64; ACTUATOR_COUNT] {
        std::array::from_fn(|n| {
            let id = ActuatorId::ALL[n];
            match self.actions[n] {
                Some(Action::Force(f)) => f,
                Some(Action::Spring { k, rest, c, q }) => {
                    let (_, v) = coordinate(joints, arms[id.arm].0.actuated(id.kind), id.kind);
                    -k * (q - rest) - (k * dt + c) * v
                }
                None => 0.0,
            }
        })
    }

    /// After the substep: the force of the fixed ring on each arm at its universal joint, base
    /// frame, N, from the arm's momentum: Σ m (a − g) less the ball's pull on the rod.
    pub fn universals(
        &self,
        bodies: &RigidBodySet,
        arms: &[(ArmDofs, [RigidBodyHandle; 3]); ARM_COUNT],
        balls_on_ring_n: &[Vector3<f64>; ARM_COUNT],
        gravity: &Vector3<f64>,
        dt: f64,
    ) -> [Vector3<f64>; ARM_COUNT] {
        std::array::from_fn(|i| {
            let mut total = balls_on_ring_n[i];
            for (k, handle) in arms[i].1.iter().enumerate() {
                if let Some(b) = bodies.get(*handle) {
                    let m = b.mass();
                    let a = (vec_from_glam(b.linvel()) - self.com_velocities[i][k]) / dt;
                    total += m * (a - gravity);
                }
            }
            total
        })
    }
}

/// The world pose of a multibody link's joint frame on the parent side (its x axis is the
/// joint axis), from the link's pose.
fn mb_axis(mb: &rapier3d_f64::prelude::Multibody, link: usize) -> Isometry3<f64> {
    mb.link(link).map_or_else(Isometry3::identity, |l| {
        let parent = l
            .parent_id()
            .and_then(|p| mb.link(p))
            .map_or_else(Isometry3::identity, |p| pose_from_glam(p.local_to_world()));
        parent * pose_from_glam(&l.joint.data.local_frame1)
    })
}

/// Apply a generalized force `f` (N·m or N) on one actuated joint whose parent-side frame is
/// `base_from_joint`: a torque on the cross about the swing axis (the fixed ring takes the
/// reaction), or a force pair along the extend axis on the rod and the cylinder through the
/// rod's centre of mass, so that it does no work on any other joint.
fn apply_generalized_force(
    bodies: &mut RigidBodySet,
    kind: ActuatorKind,
    links: &[RigidBodyHandle; 3],
    base_from_joint: &Isometry3<f64>,
    f: f64,
) {
    let axis = base_from_joint.rotation * Vector3::x();
    match kind {
        ActuatorKind::Swing => {
            if let Some(b) = bodies.get_mut(links[0]) {
                b.add_torque(vec_to_glam(&(f * axis)), false);
            }
        }
        ActuatorKind::Extend => {
            let force = f * axis;
            let through = bodies
                .get(links[2])
                .map_or_else(Vector3::zeros, |b| vec_from_glam(b.center_of_mass()));
            if let Some(b) = bodies.get_mut(links[2]) {
                b.add_force(vec_to_glam(&force), false);
            }
            if let Some(b) = bodies.get_mut(links[1]) {
                let com = vec_from_glam(b.center_of_mass());
                b.add_force(vec_to_glam(&-force), false);
                b.add_torque(vec_to_glam(&(through - com).cross(&-force)), false);
            }
        }
    }
}
