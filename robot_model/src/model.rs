//! The compiled, immutable Robossis model: arms, joints, rings, inertias, loop closures.

use nalgebra::{Isometry3, Matrix3, Point3, Unit, UnitQuaternion, Vector3};
use serde::Serialize;

/// Number of arms of the mechanism.
pub const ARM_COUNT: usize = 3;
/// Number of actuated joints (two per arm).
pub const ACTUATOR_COUNT: usize = 6;

/// Which kind of motion a joint allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    /// Rotation about an axis; values in rad.
    Revolute,
    /// Translation along an axis; values in m.
    Prismatic,
}

impl JointKind {
    /// SI unit of the joint's value.
    pub fn unit(self) -> &'static str {
        match self {
            JointKind::Revolute => "rad",
            JointKind::Prismatic => "m",
        }
    }
}

/// Mass properties of one rigid link, in the link's own frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Inertial {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of mass in the link frame, m.
    pub p_com_in_link: Point3<f64>,
    /// Rotational inertia about the centre of mass, in the link frame's axes, kg·m².
    pub inertia_kg_m2: Matrix3<f64>,
}

/// One URDF joint of an arm, as compiled.
#[derive(Debug, Clone, Serialize)]
pub struct JointSpec {
    /// The URDF joint name.
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// `parent_from_joint` at zero joint value (the URDF `<origin>`).
    pub parent_from_joint: Isometry3<f64>,
    /// Joint axis in the joint (child) frame, unit.
    pub axis: Unit<Vector3<f64>>,
    /// Lower limit of the joint value, rad or m.
    pub lower: f64,
    /// Upper limit of the joint value, rad or m.
    pub upper: f64,
    /// Actuator rating: N·m for revolute, N for prismatic; 0 for passive joints.
    pub effort_rating: f64,
    /// Speed rating: rad/s or m/s; 0 for passive joints.
    pub velocity_rating: f64,
    /// Whether a `<transmission>` drives this joint.
    pub actuated: bool,
}

impl JointSpec {
    /// `parent_from_child` at joint value `q` (rad or m).
    pub fn parent_from_child(&self, q: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Revolute => {
                self.parent_from_joint * UnitQuaternion::from_axis_angle(&self.axis, q)
            }
            JointKind::Prismatic => {
                self.parent_from_joint * nalgebra::Translation3::from(self.axis.into_inner() * q)
            }
        }
    }
}

/// One spherical loop closure between an arm's rod and the moving ring.
#[derive(Debug, Clone, Serialize)]
pub struct BallClosure {
    /// The `<loop_closure>` name.
    pub name: String,
    /// The ball's frame in the rod link; its z is the rod-side cone axis.
    pub rod_from_ball: Isometry3<f64>,
    /// The ball's frame in the moving-ring link; its z is the socket (cone) axis.
    pub ring_from_ball: Isometry3<f64>,
    /// Largest angle between the two cone axes, rad.
    pub cone_half_angle_rad: f64,
}

/// Links of one arm.
#[derive(Debug, Clone, Serialize)]
pub struct ArmLinks {
    /// Names of the cardan cross, cylinder and rod links.
    pub names: [String; 3],
    /// Their mass properties, in the same order.
    pub inertials: [Inertial; 3],
}

/// One arm (R-R-P-S chain from the fixed ring to the moving ring), compiled.
#[derive(Debug, Clone, Serialize)]
pub struct ArmModel {
    /// First revolute joint at the fixed ring (actuated).
    pub swing: JointSpec,
    /// Second revolute joint, axis intersecting the first (passive).
    pub tilt: JointSpec,
    /// Prismatic joint along the arm (actuated).
    pub extend: JointSpec,
    /// The ball joint at the moving ring.
    pub ball: BallClosure,
    /// The arm's links.
    pub links: ArmLinks,
    /// Universal-joint centre in the base frame, m.
    pub p_universal_in_base: Point3<f64>,
    /// Ball centre in the moving-ring frame, m.
    pub p_ball_in_ring: Point3<f64>,
    /// Rotation from the universal-joint frame U to the base frame (U's axes are the
    /// cylinder's at zero swing and tilt).
    pub base_from_universal: UnitQuaternion<f64>,
    /// Swing axis in U, unit.
    pub swing_axis_in_universal: Vector3<f64>,
    /// Tilt axis in U at zero swing, unit.
    pub tilt_axis_in_universal: Vector3<f64>,
    /// Arm direction (universal centre to ball centre) in U at zero swing and tilt, unit.
    pub arm_axis_in_universal: Vector3<f64>,
    /// `swing_axis × arm_axis` in U, unit: with `arm_axis` the plane in which swing moves the arm.
    pub swing_normal_in_universal: Vector3<f64>,
    /// +1 or -1: `tilt_axis × arm_axis = tilt_sign · swing_axis`.
    pub tilt_sign: f64,
    /// Arm length (universal centre to ball centre) at zero extension, m.
    pub length_at_zero_extension_m: f64,
}

/// The shape of a URDF `<visual>` element, in its own frame (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum VisualShape {
    /// A box of these full side lengths, m, centred.
    Box([f64; 3]),
    /// A cylinder about z, centred: radius and length, m.
    Cylinder {
        /// m.
        radius_m: f64,
        /// m.
        length_m: f64,
    },
    /// A sphere, m.
    Sphere(f64),
}

/// One `<visual>` element of a link: for drawing only.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Visual {
    /// The shape's frame in the link's frame.
    pub link_from_visual: Isometry3<f64>,
    /// The shape.
    pub shape: VisualShape,
    /// Colour as RGBA in 0..1 (the material's, or a light grey).
    pub rgba: [f64; 4],
}

/// The immutable Robossis model, compiled from a URDF (the `mjModel` of this project).
#[derive(Debug, Clone, Serialize)]
pub struct RobotModel {
    /// The URDF robot name.
    pub name: String,
    /// The fixed ring's link name (the base frame).
    pub fixed_ring_link: String,
    /// The moving ring's link name.
    pub moving_ring_link: String,
    /// The fixed ring's mass properties, in the base frame.
    pub fixed_ring_inertial: Inertial,
    /// The moving ring's mass properties, in the moving-ring frame.
    pub moving_ring_inertial: Inertial,
    /// The moving ring's pose at home (all joint values zero), `base_from_ring`.
    pub base_from_ring_home: Isometry3<f64>,
    /// The three arms, in the file's loop-closure order.
    pub arms: [ArmModel; ARM_COUNT],
    /// Length that makes rotations and translations commensurable in the conditioning
    /// measure: the mean distance of the ball centres from the moving ring's origin, m.
    pub characteristic_length_m: f64,
    /// Each link's `<visual>` elements (boxes, cylinders, spheres; meshes are left out), by
    /// link name, sorted.
    pub visuals: Vec<(String, Vec<Visual>)>,
}

impl RobotModel {
    /// The six actuated joints in actuator order: arm 1 swing, arm 1 extend, arm 2 swing, ...
    pub fn actuators(&self) -> [&JointSpec; ACTUATOR_COUNT] {
        let a = &self.arms;
        [
            &a[0].swing,
            &a[0].extend,
            &a[1].swing,
            &a[1].extend,
            &a[2].swing,
            &a[2].extend,
        ]
    }

    /// Total mass of the moving parts (moving ring and arms), kg.
    pub fn moving_mass_kg(&self) -> f64 {
        self.moving_ring_inertial.mass_kg
            + self
                .arms
                .iter()
                .flat_map(|arm| arm.links.inertials.iter())
                .map(|i| i.mass_kg)
                .sum::<f64>()
    }
}
