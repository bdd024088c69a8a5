//! The URDF compiled into a `RobotModel`: urdf-rs's reading joined with the XML pass's extras,
//! the 3-RRPS structure validated (every error naming its element and line).

use std::collections::{HashMap, HashSet};
use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Point3, Unit, Vector3};

use crate::error::ModelError;
use crate::load::xml::{ClosureXml, Extras, invalid, pose_from};
use crate::model::{
    ARM_COUNT, ArmLinks, ArmModel, BallClosure, Inertial, JointKind, JointSpec, RobotModel,
};

/// Largest gap, m, allowed between an arm's ball centre and the moving ring's at home.
const CLOSURE_GAP_TOLERANCE_M: f64 = 1e-6;
/// Largest |cos| between axes that must be perpendicular.
const PERPENDICULAR_TOLERANCE: f64 = 1e-6;

impl RobotModel {
    /// Load and compile a URDF file; errors carry the file's path.
    pub fn from_urdf(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_urdf_str(&text).map_err(|e| ModelError::InFile {
            path: path.to_path_buf(),
            source: Box::new(e),
        })
    }

    /// Compile a URDF given as text.
    pub fn from_urdf_str(text: &str) -> Result<Self, ModelError> {
        let doc = roxmltree::Document::parse(text).map_err(|e| {
            let pos = e.pos();
            ModelError::Xml {
                line: pos.row,
                column: pos.col,
                message: e.to_string(),
            }
        })?;
        let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Urdf {
            message: e.to_string(),
        })?;
        let extras = Extras::read(&doc)?;
        Compiler::new(&robot, &extras)?.compile()
    }
}

struct Compiler<'a> {
    robot: &'a urdf_rs::Robot,
    extras: &'a Extras,
    links: HashMap<&'a str, &'a urdf_rs::Link>,
    joint_by_child: HashMap<&'a str, &'a urdf_rs::Joint>,
    /// The fixed ring: set once the moving ring's floating joint is found.
    root: &'a str,
}

impl<'a> Compiler<'a> {
    fn new(robot: &'a urdf_rs::Robot, extras: &'a Extras) -> Result<Self, ModelError> {
        let mut links = HashMap::new();
        for link in &robot.links {
            if links.insert(link.name.as_str(), link).is_some() {
                return Err(invalid(
                    format!("link \"{}\"", link.name),
                    extras.line("link", &link.name),
                    "is declared twice",
                ));
            }
        }
        let mut joint_by_child = HashMap::new();
        let mut joint_names = HashSet::new();
        for joint in &robot.joints {
            let element = format!("joint \"{}\"", joint.name);
            let line = extras.line("joint", &joint.name);
            if !joint_names.insert(joint.name.as_str()) {
                return Err(invalid(element, line, "is declared twice"));
            }
            for (role, link) in [("parent", &joint.parent.link), ("child", &joint.child.link)] {
                if !links.contains_key(link.as_str()) {
                    return Err(invalid(
                        element,
                        line,
                        format!("its {role} link \"{link}\" is not declared"),
                    ));
                }
            }
            if joint_by_child
                .insert(joint.child.link.as_str(), joint)
                .is_some()
            {
                return Err(invalid(
                    element,
                    line,
                    format!(
                        "link \"{}\" already has a parent joint: URDF is a tree; \
                         close loops with <loop_closure>",
                        joint.child.link
                    ),
                ));
            }
        }
        for (joint, line) in &extras.transmitted_joints {
            if !joint_names.contains(joint.as_str()) {
                return Err(invalid(
                    "transmission",
                    *line,
                    format!("drives joint \"{joint}\", which is not declared"),
                ));
            }
        }
        Ok(Self {
            robot,
            extras,
            links,
            joint_by_child,
            root: "",
        })
    }

    fn compile(mut self) -> Result<RobotModel, ModelError> {
        let closures = &self.extras.closures;
        if closures.len() != ARM_COUNT {
            return Err(invalid(
                "robot",
                1,
                format!(
                    "declares {} <loop_closure> elements; a 3-RRPS robot has exactly {ARM_COUNT} \
                     (one spherical joint per arm at the moving ring)",
                    closures.len()
                ),
            ));
        }
        let ring_link = closures[0].ring_link.as_str();
        let ring_joint = self.ring_joint(ring_link, &closures[0])?;
        // The fixed ring is the floating joint's parent; it must be the tree's root.
        let root = ring_joint.parent.link.as_str();
        if let Some(joint) = self.joint_by_child.get(root) {
            return Err(invalid(
                format!("joint \"{}\"", joint.name),
                self.extras.line("joint", &joint.name),
                format!(
                    "the fixed ring \"{root}\" (parent of the moving ring's floating joint) must \
                     be the root link, but this joint makes it a child of \"{}\"",
                    joint.parent.link
                ),
            ));
        }
        self.root = root;
        self.compile_from_root(ring_link, ring_joint)
    }

    fn compile_from_root(
        &self,
        ring_link: &str,
        ring_joint: &urdf_rs::Joint,
    ) -> Result<RobotModel, ModelError> {
        let closures = &self.extras.closures;
        let base_from_ring_home = pose_from(ring_joint.origin.xyz.0, ring_joint.origin.rpy.0);

        let mut arms = Vec::with_capacity(ARM_COUNT);
        for (index, closure) in closures.iter().enumerate() {
            arms.push(self.arm(index + 1, closure, ring_link, &base_from_ring_home)?);
        }
        for (used, arm) in arms.iter().enumerate() {
            if let Some(other) = arms[..used]
                .iter()
                .position(|a| a.swing.name == arm.swing.name)
            {
                return Err(invalid(
                    format!("loop_closure \"{}\"", arm.ball.name),
                    closures[used].line,
                    format!(
                        "closes the same arm as loop_closure \"{}\"",
                        arms[other].ball.name
                    ),
                ));
            }
        }
        let arms: [ArmModel; ARM_COUNT] = arms
            .try_into()
            .map_err(|_| invalid("robot", 1, "could not assemble three arms"))?;
        let attached: HashSet<&str> = std::iter::once(self.root)
            .chain(std::iter::once(ring_link))
            .chain(
                arms.iter()
                    .flat_map(|a| a.links.names.iter().map(String::as_str)),
            )
            .collect();
        if let Some(stray) = self.robot.links.iter().find(|l| {
            !attached.contains(l.name.as_str())
                && !self.joint_by_child.contains_key(l.name.as_str())
        }) {
            return Err(invalid(
                format!("link \"{}\"", stray.name),
                self.extras.line("link", &stray.name),
                "is attached to nothing: it is a second root of the URDF tree",
            ));
        }
        let characteristic_length_m = arms
            .iter()
            .map(|a| a.p_ball_in_ring.coords.norm())
            .sum::<f64>()
            / ARM_COUNT as f64;
        if characteristic_length_m <= 1e-6 {
            return Err(invalid(
                format!("link \"{ring_link}\""),
                self.extras.line("link", ring_link),
                "all ball centres sit at the ring's origin: the mechanism is degenerate",
            ));
        }
        Ok(RobotModel {
            name: self.robot.name.clone(),
            fixed_ring_link: self.root.to_string(),
            moving_ring_link: ring_link.to_string(),
            fixed_ring_inertial: self.inertial(self.root)?,
            moving_ring_inertial: self.inertial(ring_link)?,
            base_from_ring_home,
            arms,
            characteristic_length_m,
            visuals: self.visuals(),
        })
    }

    /// The links' visual elements that are primitives, with their materials' colours.
    fn visuals(&self) -> Vec<(String, Vec<crate::model::Visual>)> {
        use crate::model::{Visual, VisualShape};
        let named: HashMap<&str, [f64; 4]> = self
            .robot
            .materials
            .iter()
            .filter_map(|m| Some((m.name.as_str(), m.color.as_ref()?.rgba.0)))
            .collect();
        let mut out: Vec<(String, Vec<Visual>)> = self
            .robot
            .links
            .iter()
            .map(|link| {
                let visuals = link
                    .visual
                    .iter()
                    .filter_map(|v| {
                        let shape = match &v.geometry {
                            urdf_rs::Geometry::Box { size } => VisualShape::Box(size.0),
                            urdf_rs::Geometry::Cylinder { radius, length } => {
                                VisualShape::Cylinder {
                                    radius_m: *radius,
                                    length_m: *length,
                                }
                            }
                            urdf_rs::Geometry::Sphere { radius } => VisualShape::Sphere(*radius),
                            _ => return None,
                        };
                        let rgba = v
                            .material
                            .as_ref()
                            .and_then(|m| {
                                m.color
                                    .as_ref()
                                    .map(|c| c.rgba.0)
                                    .or_else(|| named.get(m.name.as_str()).copied())
                            })
                            .unwrap_or([0.8, 0.8, 0.8, 1.0]);
                        Some(Visual {
                            link_from_visual: pose_from(v.origin.xyz.0, v.origin.rpy.0),
                            shape,
                            rgba,
                        })
                    })
                    .collect();
                (link.name.clone(), visuals)
            })
            .collect();
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    fn ring_joint(
        &self,
        ring_link: &str,
        first: &ClosureXml,
    ) -> Result<&'a urdf_rs::Joint, ModelError> {
        for closure in &self.extras.closures {
            let element = format!("loop_closure \"{}\"", closure.name);
            if closure.kind != "spherical" {
                return Err(invalid(
                    element,
                    closure.line,
                    format!(
                        "type is \"{}\"; only type=\"spherical\" is supported",
                        closure.kind
                    ),
                ));
            }
            for link in [&closure.rod_link, &closure.ring_link] {
                if !self.links.contains_key(link.as_str()) {
                    return Err(invalid(
                        element,
                        closure.line,
                        format!("names link \"{link}\", which is not declared"),
                    ));
                }
            }
            if closure.ring_link != ring_link {
                return Err(invalid(
                    element,
                    closure.line,
                    format!(
                        "closes on link \"{}\" but loop_closure \"{}\" on \"{ring_link}\": all \
                         three must close on the moving ring",
                        closure.ring_link, first.name
                    ),
                ));
            }
        }
        let element = format!("link \"{ring_link}\"");
        let line = self.extras.line("link", ring_link);
        let Some(joint) = self.joint_by_child.get(ring_link) else {
            return Err(invalid(
                element,
                line,
                "the moving ring has no parent joint; attach it to the fixed ring with a \
                 floating joint",
            ));
        };
        if joint.joint_type != urdf_rs::JointType::Floating {
            return Err(invalid(
                format!("joint \"{}\"", joint.name),
                self.extras.line("joint", &joint.name),
                format!(
                    "the moving ring must hang off the fixed ring by a floating joint \
                     (found a {:?} joint from \"{}\")",
                    joint.joint_type, joint.parent.link
                ),
            ));
        }
        Ok(joint)
    }

    fn parent_joint(
        &self,
        arm: usize,
        link: &str,
        role: &str,
        expected: urdf_rs::JointType,
    ) -> Result<&'a urdf_rs::Joint, ModelError> {
        let structure = "each arm must be swing (revolute, actuated) -> tilt (revolute) -> \
                         extend (prismatic, actuated) from the fixed ring";
        let Some(joint) = self.joint_by_child.get(link) else {
            return Err(invalid(
                format!("link \"{link}\""),
                self.extras.line("link", link),
                format!(
                    "arm {arm}: has no parent joint (the {role} joint is missing); {structure}"
                ),
            ));
        };
        if joint.joint_type != expected {
            return Err(invalid(
                format!("joint \"{}\"", joint.name),
                self.extras.line("joint", &joint.name),
                format!(
                    "arm {arm}: the {role} joint is {:?}, expected {expected:?}; {structure}",
                    joint.joint_type
                ),
            ));
        }
        Ok(joint)
    }

    /// Compile one arm joint; `role_actuated` says whether the 3-RRPS structure drives it.
    fn joint_spec(
        &self,
        arm: usize,
        joint: &urdf_rs::Joint,
        kind: JointKind,
        role_actuated: bool,
    ) -> Result<JointSpec, ModelError> {
        let element = format!("joint \"{}\"", joint.name);
        let line = self.extras.line("joint", &joint.name);
        let actuated = self.extras.transmitted_joints.contains_key(&joint.name);
        if actuated != role_actuated {
            let problem = if role_actuated {
                "is an actuated joint of the 3-RRPS robot but no <transmission> drives it"
            } else {
                "is the passive tilt joint, but a <transmission> drives it"
            };
            return Err(invalid(element, line, format!("arm {arm}: {problem}")));
        }
        let axis = Vector3::from(joint.axis.xyz.0);
        let Some(axis) = Unit::try_new(axis, 1e-9) else {
            return Err(invalid(element, line, "axis has zero length"));
        };
        let limit = &joint.limit;
        if !(limit.lower.is_finite() && limit.upper.is_finite() && limit.lower < limit.upper) {
            return Err(invalid(
                element,
                line,
                format!(
                    "limit lower={} upper={}: both must be finite with lower < upper",
                    limit.lower, limit.upper
                ),
            ));
        }
        let (effort_rating, velocity_rating) = if actuated {
            if !(limit.effort > 0.0 && limit.velocity > 0.0) {
                return Err(invalid(
                    element,
                    line,
                    format!(
                        "actuated joint needs positive ratings, found effort={} velocity={}",
                        limit.effort, limit.velocity
                    ),
                ));
            }
            (limit.effort, limit.velocity)
        } else {
            (0.0, 0.0)
        };
        Ok(JointSpec {
            name: joint.name.clone(),
            kind,
            parent_from_joint: pose_from(joint.origin.xyz.0, joint.origin.rpy.0),
            axis,
            lower: limit.lower,
            upper: limit.upper,
            effort_rating,
            velocity_rating,
            actuated,
        })
    }

    fn inertial(&self, link: &str) -> Result<Inertial, ModelError> {
        let element = format!("link \"{link}\"");
        let line = self.extras.line("link", link);
        let Some(urdf_link) = self.links.get(link) else {
            return Err(invalid(element, line, "is not declared"));
        };
        let i = &urdf_link.inertial;
        let inertia = Matrix3::new(
            i.inertia.ixx,
            i.inertia.ixy,
            i.inertia.ixz,
            i.inertia.ixy,
            i.inertia.iyy,
            i.inertia.iyz,
            i.inertia.ixz,
            i.inertia.iyz,
            i.inertia.izz,
        );
        let mass = i.mass.value;
        if !(mass.is_finite() && mass > 0.0) {
            return Err(invalid(
                element,
                line,
                format!("needs an <inertial> with a positive mass, found {mass} kg"),
            ));
        }
        // Principal moments: positive and satisfying the triangle inequality, or the body is
        // not physical (MuJoCo and rapier would both reject or misbehave).
        let eig = inertia.symmetric_eigenvalues();
        let (a, b, c) = (eig[0], eig[1], eig[2]);
        let slack = 1e-9 * (a.abs() + b.abs() + c.abs());
        if !(a > 0.0
            && b > 0.0
            && c > 0.0
            && a + b + slack >= c
            && b + c + slack >= a
            && a + c + slack >= b)
        {
            return Err(invalid(
                element,
                line,
                format!(
                    "inertia has principal moments {a:.4e}, {b:.4e}, {c:.4e} kg m^2: they must be \
                     positive and each at most the sum of the other two"
                ),
            ));
        }
        let com = pose_from(i.origin.xyz.0, i.origin.rpy.0);
        let rot = com.rotation.to_rotation_matrix();
        Ok(Inertial {
            mass_kg: mass,
            p_com_in_link: Point3::from(com.translation.vector),
            inertia_kg_m2: rot.matrix() * inertia * rot.matrix().transpose(),
        })
    }

    fn arm(
        &self,
        arm: usize,
        closure: &ClosureXml,
        ring_link: &str,
        base_from_ring_home: &Isometry3<f64>,
    ) -> Result<ArmModel, ModelError> {
        use urdf_rs::JointType::{Prismatic, Revolute};
        let rod = closure.rod_link.as_str();
        let extend_joint = self.parent_joint(arm, rod, "extend", Prismatic)?;
        let cylinder = extend_joint.parent.link.as_str();
        let tilt_joint = self.parent_joint(arm, cylinder, "tilt", Revolute)?;
        let cardan = tilt_joint.parent.link.as_str();
        let swing_joint = self.parent_joint(arm, cardan, "swing", Revolute)?;
        if swing_joint.parent.link != self.root {
            return Err(invalid(
                format!("joint \"{}\"", swing_joint.name),
                self.extras.line("joint", &swing_joint.name),
                format!(
                    "arm {arm}: the swing joint's parent is \"{}\"; it must be the fixed ring \"{}\"",
                    swing_joint.parent.link, self.root
                ),
            ));
        }
        if cardan == ring_link || cylinder == ring_link || rod == ring_link {
            return Err(invalid(
                format!("loop_closure \"{}\"", closure.name),
                closure.line,
                "the arm chain runs through the moving ring",
            ));
        }
        let swing = self.joint_spec(arm, swing_joint, JointKind::Revolute, true)?;
        let tilt = self.joint_spec(arm, tilt_joint, JointKind::Revolute, false)?;
        let extend = self.joint_spec(arm, extend_joint, JointKind::Prismatic, true)?;
        let joint_err = |spec: &JointSpec, problem: String| {
            invalid(
                format!("joint \"{}\"", spec.name),
                self.extras.line("joint", &spec.name),
                format!("arm {arm}: {problem}"),
            )
        };
        for spec in [&tilt, &extend] {
            if spec.parent_from_joint.translation.vector.norm() > 1e-12 {
                return Err(joint_err(
                    spec,
                    "origin xyz must be 0 0 0: the tilt axis must intersect the swing axis, \
                     and the arm must run through the universal-joint centre"
                        .into(),
                ));
            }
        }
        let half_pi = std::f64::consts::FRAC_PI_2;
        if tilt.lower <= -half_pi || tilt.upper >= half_pi {
            return Err(joint_err(
                &tilt,
                format!(
                    "tilt range [{:.4}, {:.4}] rad must lie inside (-pi/2, pi/2)",
                    tilt.lower, tilt.upper
                ),
            ));
        }

        // Universal-joint frame U: the cylinder's frame at zero swing and tilt.
        let tilt_rotation = tilt.parent_from_joint.rotation;
        let base_from_universal = swing.parent_from_joint.rotation * tilt_rotation;
        let swing_axis = tilt_rotation.inverse() * swing.axis.into_inner();
        let tilt_axis = tilt.axis.into_inner();
        let arm_axis = extend.parent_from_joint.rotation * extend.axis.into_inner();
        let pairs = [
            (
                &swing,
                &tilt,
                swing_axis.dot(&tilt_axis),
                "swing and tilt axes",
            ),
            (
                &extend,
                &tilt,
                arm_axis.dot(&tilt_axis),
                "extend and tilt axes",
            ),
            (
                &extend,
                &swing,
                arm_axis.dot(&swing_axis),
                "extend and swing axes",
            ),
        ];
        for (spec, other, cos, what) in pairs {
            if cos.abs() > PERPENDICULAR_TOLERANCE {
                return Err(joint_err(
                    spec,
                    format!(
                        "the {what} must be perpendicular (with joint \"{}\"), found an angle of \
                         {:.4} deg",
                        other.name,
                        cos.clamp(-1.0, 1.0).acos().to_degrees()
                    ),
                ));
            }
        }
        let tilt_sign = tilt_axis.cross(&arm_axis).dot(&swing_axis).signum();
        let swing_normal = swing_axis.cross(&arm_axis);

        // The ball centre must lie on the extend axis, ahead of the universal joint.
        let p_tip_in_rod = closure.rod_from_ball.translation.vector;
        let length = p_tip_in_rod.dot(&extend.axis);
        if length <= 0.0 || (p_tip_in_rod - extend.axis.into_inner() * length).norm() > 1e-9 {
            return Err(invalid(
                format!("loop_closure \"{}\"", closure.name),
                closure.line,
                format!(
                    "arm {arm}: the ball centre (parent xyz {:?}) must lie on the extend axis of \
                     \"{}\", ahead of the universal joint",
                    p_tip_in_rod.as_slice(),
                    extend.name
                ),
            ));
        }
        let p_universal_in_base = Point3::from(swing.parent_from_joint.translation.vector);
        let p_ball_in_ring = Point3::from(closure.ring_from_ball.translation.vector);
        let tip_home = p_universal_in_base + base_from_universal * arm_axis * length;
        let socket_home = base_from_ring_home * p_ball_in_ring;
        let gap = (tip_home - socket_home).norm();
        if gap > CLOSURE_GAP_TOLERANCE_M {
            return Err(invalid(
                format!("loop_closure \"{}\"", closure.name),
                closure.line,
                format!(
                    "arm {arm} does not reach the moving ring at home: its ball centre is at \
                     {:?} m and the ring's socket at {:?} m, {:.3} mm apart (at most {:.0e} m)",
                    tip_home.coords.as_slice(),
                    socket_home.coords.as_slice(),
                    gap * 1e3,
                    CLOSURE_GAP_TOLERANCE_M
                ),
            ));
        }
        let cone_half_angle_rad = closure.cone_half_angle_rad.ok_or_else(|| {
            invalid(
                format!("loop_closure \"{}\"", closure.name),
                closure.line,
                "needs <limit cone=\"...\"/>: the ball's cone half-angle in rad",
            )
        })?;
        Ok(ArmModel {
            links: ArmLinks {
                names: [cardan.to_string(), cylinder.to_string(), rod.to_string()],
                inertials: [
                    self.inertial(cardan)?,
                    self.inertial(cylinder)?,
                    self.inertial(rod)?,
                ],
            },
            swing,
            tilt,
            extend,
            ball: BallClosure {
                name: closure.name.clone(),
                rod_from_ball: closure.rod_from_ball,
                ring_from_ball: closure.ring_from_ball,
                cone_half_angle_rad,
            },
            p_universal_in_base,
            p_ball_in_ring,
            base_from_universal,
            swing_axis_in_universal: swing_axis,
            tilt_axis_in_universal: tilt_axis,
            arm_axis_in_universal: arm_axis,
            swing_normal_in_universal: swing_normal,
            tilt_sign,
            length_at_zero_extension_m: length,
        })
    }
}
