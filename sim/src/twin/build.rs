//! Building the rapier world of the twin from the robot model and the anatomy: bodies with the
//! URDF's masses and inertias at their start poses, the arm joints and the three ball closures as
//! impulse joints, the actuated joints as force-limited position servos.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rapier3d_f64::prelude::{
    GenericJointBuilder, ImpulseJointHandle, JointAxesMask, JointAxis, MassProperties, MotorModel,
    PhysicsWorld, RigidBodyBuilder, RigidBodyHandle,
};
use robot_model::{ARM_COUNT, IkSolution, Inertial, JointKind, JointSpec};

use crate::twin::convert::{mat_to_glam, point_to_glam, pose_to_glam};
use crate::twin::model::{ArmFormulation, TwinModel};
use crate::twin::reduced::ArmDofs;

/// The arm joints of one arm, by how the arms are modelled.
#[derive(Debug, Clone, Copy)]
pub(crate) enum ArmJoints {
    /// Impulse joints, solved as constraints; the drives are rapier's force-limited motors.
    Impulse {
        /// The actuated swing joint (fixed ring to cross).
        swing: ImpulseJointHandle,
        /// The actuated extend joint (cylinder to rod).
        extend: ImpulseJointHandle,
    },
    /// A multibody in reduced coordinates; the plant applies the drives' efforts.
    Multibody(ArmDofs),
}

/// Rapier handles of one arm.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ArmHandles {
    /// The cardan cross (the swing joint's child).
    pub cross: RigidBodyHandle,
    /// The cylinder (the tilt joint's child).
    pub cylinder: RigidBodyHandle,
    /// The rod (the extend joint's child, carrying the ball).
    pub rod: RigidBodyHandle,
    /// The swing, tilt and extend joints.
    pub joints: ArmJoints,
    /// The ball closure (rod to moving ring), an impulse joint either way.
    pub ball: ImpulseJointHandle,
}

impl ArmHandles {
    /// The arm's bodies from the fixed ring out: cross, cylinder, rod (the URDF's link order).
    pub fn bodies(&self) -> [RigidBodyHandle; 3] {
        [self.cross, self.cylinder, self.rod]
    }

    /// The impulse joint an actuator of this arm drives, with the motor axis it drives (`None`
    /// for multibody arms).
    pub fn actuated(
        &self,
        kind: robot_model::ActuatorKind,
    ) -> Option<(ImpulseJointHandle, JointAxis)> {
        let ArmJoints::Impulse { swing, extend } = self.joints else {
            return None;
        };
        Some(match kind {
            robot_model::ActuatorKind::Swing => (swing, JointAxis::AngX),
            robot_model::ActuatorKind::Extend => (extend, JointAxis::LinX),
        })
    }
}

/// The rapier world and where everything is in it.
pub(crate) struct Built {
    pub world: PhysicsWorld,
    pub ring: RigidBodyHandle,
    /// The body carrying the distal fragment: the ring itself when the pins are rigid.
    pub fragment: RigidBodyHandle,
    /// The pins' joint when they are compliant.
    pub pins: Option<ImpulseJointHandle>,
    pub arms: [ArmHandles; ARM_COUNT],
}

impl Built {
    /// Each multibody arm's joints and bodies (`None` for impulse-joint arms).
    pub fn reduced_arms(&self) -> Option<[(ArmDofs, [RigidBodyHandle; 3]); ARM_COUNT]> {
        let dofs: [Option<ArmDofs>; ARM_COUNT] =
            std::array::from_fn(|i| match self.arms[i].joints {
                ArmJoints::Multibody(d) => Some(d),
                ArmJoints::Impulse { .. } => None,
            });
        let [Some(a), Some(b), Some(c)] = dofs else {
            return None;
        };
        Some([
            (a, self.arms[0].bodies()),
            (b, self.arms[1].bodies()),
            (c, self.arms[2].bodies()),
        ])
    }
}

/// Mass properties of an inertial expressed in a body frame `body_from_link`.
fn mass_properties(inertial: &Inertial, body_from_link: &Isometry3<f64>) -> MassProperties {
    let rotation = body_from_link.rotation.to_rotation_matrix();
    let inertia = rotation.matrix() * inertial.inertia_kg_m2 * rotation.matrix().transpose();
    MassProperties::with_inertia_matrix(
        point_to_glam(&(body_from_link * inertial.p_com_in_link)),
        inertial.mass_kg,
        mat_to_glam(&inertia),
    )
}

/// Inertial of the distal fragment (its mesh's mass properties), fragment frame.
pub(crate) fn fragment_inertial(model: &TwinModel) -> Inertial {
    let f = &model.anatomy.distal;
    Inertial {
        mass_kg: f.mass_kg,
        p_com_in_link: f.p_com_in_fragment,
        inertia_kg_m2: f.inertia_about_com_kg_m2,
    }
}

/// A joint frame whose x axis is the URDF joint axis: `joint_from_frame`.
pub(crate) fn axis_frame(axis: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    })
}

/// The rapier joint for one URDF joint: `frame1` in the parent body, `frame2` in the child, both
/// with x along the joint axis, so rapier's joint coordinate is the URDF joint value.
fn arm_joint(
    spec: &JointSpec,
    model: &TwinModel,
    motor: bool,
) -> rapier3d_f64::prelude::GenericJoint {
    let frame = axis_frame(&spec.axis);
    let frame1 =
        spec.parent_from_joint * Isometry3::from_parts(nalgebra::Translation3::identity(), frame);
    let frame2 = Isometry3::from_parts(nalgebra::Translation3::identity(), frame);
    let (locked, axis) = match spec.kind {
        JointKind::Revolute => (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX),
        JointKind::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
    };
    let mut builder = GenericJointBuilder::new(locked)
        .local_frame1(pose_to_glam(&frame1))
        .local_frame2(pose_to_glam(&frame2))
        .contacts_enabled(false);
    if motor && spec.actuated {
        let (stiffness, damping) = model.servo_gains(spec.kind);
        builder = builder
            .motor_model(axis, MotorModel::ForceBased)
            .set_motor(axis, 0.0, 0.0, stiffness, damping)
            .motor_max_force(axis, spec.effort_rating);
    }
    builder.build()
}

/// The compliant pins' six spring axes: (axis, stiffness N/m or N·m/rad, the mass kg or
/// nominal inertia kg·m² their damping is critical for).
pub(crate) fn pin_axes(
    model: &TwinModel,
    compliance: &crate::twin::model::PinCompliance,
) -> [(JointAxis, f64, f64); 6] {
    let (stiffness, rotational) = (
        compliance.stiffness_n_per_m,
        compliance.rotational_stiffness_nm_per_rad,
    );
    let mass = model.anatomy.distal.mass_kg;
    [
        (JointAxis::LinX, stiffness, mass),
        (JointAxis::LinY, stiffness, mass),
        (JointAxis::LinZ, stiffness, mass),
        (JointAxis::AngX, rotational, 1e-3),
        (JointAxis::AngY, rotational, 1e-3),
        (JointAxis::AngZ, rotational, 1e-4),
    ]
}

/// Build the world with the moving ring at `start` (its inverse kinematics).
pub(crate) fn build(model: &TwinModel, start: &IkSolution) -> Built {
    let robot = &model.robot;
    let options = &model.options;
    let mut world = PhysicsWorld::new();
    world.gravity = crate::twin::convert::vec_to_glam(&model.anatomy.gravity_in_base);
    // One rapier step per substep: the twin steps the world `substeps` times per control step
    // and updates the servo targets in between (see `Twin::step`).
    world.integration_parameters.dt = options.dt_s / options.substeps.max(1) as f64;
    world.integration_parameters.num_solver_iterations = 1;
    world.integration_parameters.num_internal_pgs_iterations = options.pgs_iterations;
    let fixed_ring = world.bodies.insert(RigidBodyBuilder::fixed());
    let dynamic = |pose: &Isometry3<f64>, props: MassProperties| {
        RigidBodyBuilder::dynamic()
            .pose(pose_to_glam(pose))
            .additional_mass_properties(props)
            .can_sleep(false)
    };
    let identity = Isometry3::identity();
    let base_from_ring = start.base_from_ring;
    let ring_from_distal = model.ring_from_distal;
    let fragment_props = mass_properties(&fragment_inertial(model), &identity);
    let ring_props = mass_properties(&robot.moving_ring_inertial, &identity);
    let (ring, fragment, pins) = match options.pin_compliance {
        None => {
            let carried = mass_properties(&fragment_inertial(model), &ring_from_distal);
            let ring = world
                .bodies
                .insert(dynamic(&base_from_ring, ring_props + carried));
            (ring, ring, None)
        }
        Some(compliance) => {
            let ring = world.bodies.insert(dynamic(&base_from_ring, ring_props));
            let fragment = world.bodies.insert(dynamic(
                &(base_from_ring * ring_from_distal),
                fragment_props,
            ));
            // The pins as an implicit six-axis spring between ring and fragment: force-based
            // motors on a free joint, targets zero, so the stiffness is exactly the given one.
            // It is anchored on the distal axis at the pins' stiffness centre.
            let at_pins = Isometry3::translation(0.0, 0.0, compliance.anchor_from_fracture_m);
            let mut builder = GenericJointBuilder::new(JointAxesMask::empty())
                .local_frame1(pose_to_glam(&(ring_from_distal * at_pins)))
                .local_frame2(pose_to_glam(&at_pins))
                .contacts_enabled(false);
            for (axis, k, m) in pin_axes(model, &compliance) {
                // Critical damping for the fragment's mass or a nominal inertia.
                builder = builder.motor_model(axis, MotorModel::ForceBased).set_motor(
                    axis,
                    0.0,
                    0.0,
                    k,
                    2.0 * (k * m).sqrt(),
                );
            }
            let joint = builder.build();
            let pins = world.impulse_joints.insert(ring, fragment, joint, true);
            (ring, fragment, Some(pins))
        }
    };
    let link_poses = robot.arm_link_poses(&start.joints);
    let multibody = options.arms == ArmFormulation::Multibody;
    let arms = std::array::from_fn(|i| {
        let arm = &robot.arms[i];
        let bodies: [RigidBodyHandle; 3] = std::array::from_fn(|k| {
            let mut props = mass_properties(&arm.links.inertials[k], &identity);
            if k == 0 && !multibody {
                // The swing motor's reflected inertia. The cardan cross turns only about the
                // swing axis (its other axes are locked to the fixed ring), so adding it on all
                // three axes is the same as adding it about the swing axis. A multibody takes
                // it as the swing's armature.
                props += MassProperties::new(
                    rapier3d_f64::math::Vector::ZERO,
                    0.0,
                    rapier3d_f64::math::Vector::splat(options.swing_armature_kg_m2),
                );
            }
            world.bodies.insert(dynamic(&link_poses[i][k], props))
        });
        let [cross, cylinder, rod] = bodies;
        let joints = if multibody {
            // Each arm its own multibody, rooted on its own fixed body (the fixed ring's mount):
            // three 3-dof multibodies factor faster than one of nine.
            let mount = world.bodies.insert(RigidBodyBuilder::fixed());
            let mut insert = |parent, child, spec: &JointSpec| {
                world
                    .multibody_joints
                    .insert(parent, child, arm_joint(spec, model, false), true)
            };
            let (Some(swing), Some(tilt), Some(extend)) = (
                insert(mount, cross, &arm.swing),
                insert(cross, cylinder, &arm.tilt),
                insert(cylinder, rod, &arm.extend),
            ) else {
                unreachable!("a fresh chain of three new bodies is a valid multibody");
            };
            let dofs = ArmDofs {
                swing,
                tilt,
                extend,
            };
            crate::twin::reduced::set_coordinates(
                &mut world.multibody_joints,
                &mut world.bodies,
                &dofs,
                &{
                    let a = &start.joints.arms[i];
                    [a.swing_rad, a.tilt_rad, a.extend_m]
                },
                options.swing_armature_kg_m2,
            );
            ArmJoints::Multibody(dofs)
        } else {
            let swing = world.impulse_joints.insert(
                fixed_ring,
                cross,
                arm_joint(&arm.swing, model, true),
                true,
            );
            // The passive tilt joint (cross to cylinder) is never addressed after it is made.
            world
                .impulse_joints
                .insert(cross, cylinder, arm_joint(&arm.tilt, model, true), true);
            let extend = world.impulse_joints.insert(
                cylinder,
                rod,
                arm_joint(&arm.extend, model, true),
                true,
            );
            ArmJoints::Impulse { swing, extend }
        };
        let ball = GenericJointBuilder::new(JointAxesMask::LOCKED_SPHERICAL_AXES)
            .local_frame1(pose_to_glam(&arm.ball.rod_from_ball))
            .local_frame2(pose_to_glam(&arm.ball.ring_from_ball))
            .contacts_enabled(false)
            .build();
        let ball = world.impulse_joints.insert(rod, ring, ball, true);
        ArmHandles {
            cross,
            cylinder,
            rod,
            joints,
            ball,
        }
    });
    Built {
        world,
        ring,
        fragment,
        pins,
        arms,
    }
}
