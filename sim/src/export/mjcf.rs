//! Export of the twin's model to MuJoCo (MJCF), for the independent cross-check: the robot and
//! the fragments from the same [`TwinModel`] (never a hand-written copy), with the controller
//! and muscle parameters in a JSON sidecar that the Python driver reads.
//!
//! The mapping: each URDF link is a body with the URDF's mass and full inertia (no geom adds
//! mass); the swing and tilt joints are hinges, the extend joints slides, nested as in the URDF
//! with all joint values zero at home; the moving ring is a free body, the distal fragment a
//! child body without a joint (welded: rigid pins); the three ball closures are
//! `<equality><connect>`; the actuated joints have position actuators with the twin's servo
//! stiffness (`kp`), damping (`kv`) and force limits (the ratings), the swings the twin's
//! armature, and each an inactive `<equality><joint>` lock (`<joint>_lock`) that a driver
//! turns on to seize it (the stall fault). Muscle origins and insertions are sites.

use nalgebra::{Isometry3, Point3};
use robot_model::{ACTUATOR_COUNT, Inertial, JointKind, JointSpec};
use serde::Serialize;
use std::fmt::Write as _;

use crate::twin::model::TwinModel;

/// Why a model cannot be exported.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExportError {
    /// A feature of the model has no MJCF counterpart here.
    #[error("cannot export to MJCF: {feature}")]
    Unsupported {
        /// What and what to do instead.
        feature: String,
    },
}

/// One actuator as the driver needs it.
#[derive(Debug, Clone, Serialize)]
pub struct ActuatorRecord {
    /// The joint (and actuator) name.
    pub name: String,
    /// `"revolute"` or `"prismatic"`.
    pub kind: JointKind,
    /// Servo stiffness, N·m/rad or N/m.
    pub kp: f64,
    /// Servo damping, N·m·s/rad or N·s/m.
    pub kv: f64,
    /// Force limit (the rating), N·m or N.
    pub force_limit: f64,
}

/// One muscle as the driver needs it.
#[derive(Debug, Clone, Serialize)]
pub struct MuscleRecord {
    /// Name in the gait2392 table.
    pub name: String,
    /// Site of the origin (on the proximal fragment).
    pub origin_site: String,
    /// Site of the insertion (on the distal fragment).
    pub insertion_site: String,
    /// m.
    pub rest_length_m: f64,
    /// N/m.
    pub stiffness_n_per_m: f64,
    /// N.
    pub pretension_n: f64,
    /// N·s/m.
    pub damping_n_s_per_m: f64,
    /// N.
    pub max_force_n: f64,
}

/// The sidecar of an exported model: the controller, the start, and the muscle law.
#[derive(Debug, Clone, Serialize)]
pub struct MjcfSidecar {
    /// The MuJoCo time step, s.
    pub timestep_s: f64,
    /// The twin's control step, s.
    pub control_dt_s: f64,
    /// Physics steps per control step.
    pub substeps: usize,
    /// Settling hold before t = 0, s.
    pub settle_s: f64,
    /// Integral action of the servos, 1/s.
    pub integral_rate_per_s: f64,
    /// The servo integrators at the start (the statics of the start pose over `kp`): rad or m.
    pub initial_integral: [f64; ACTUATOR_COUNT],
    /// In actuator order.
    pub actuators: Vec<ActuatorRecord>,
    /// The muscles spanning the fracture; tension `clamp(pre + k (L - L0) + c dL/dt, 0, max)`.
    pub muscles: Vec<MuscleRecord>,
    /// Body names: the moving ring and the distal fragment.
    pub moving_ring_body: String,
    /// The body the muscles pull on.
    pub distal_body: String,
    /// A brake or a jammed joint holds with this times its servo's stiffness...
    pub lock_stiffness_scale: f64,
    /// ... and this times its servo's damping.
    pub lock_damping_scale: f64,
    /// A brake holds this times its drive's rating.
    pub brake_holding_ratio: f64,
    /// A brake's holding effort rises linearly from the power cut over this, s.
    pub brake_engage_s: f64,
}

fn v3(p: &nalgebra::Vector3<f64>) -> String {
    format!("{} {} {}", p.x, p.y, p.z)
}

fn pose_attrs(pose: &Isometry3<f64>) -> String {
    let q = pose.rotation.quaternion();
    format!(
        "pos=\"{}\" quat=\"{} {} {} {}\"",
        v3(&pose.translation.vector),
        q.w,
        q.i,
        q.j,
        q.k
    )
}

fn inertial(out: &mut String, indent: &str, i: &Inertial) {
    let m = &i.inertia_kg_m2;
    let _ = writeln!(
        out,
        "{indent}<inertial pos=\"{}\" mass=\"{}\" fullinertia=\"{} {} {} {} {} {}\"/>",
        v3(&i.p_com_in_link.coords),
        i.mass_kg,
        m[(0, 0)],
        m[(1, 1)],
        m[(2, 2)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 2)]
    );
}

fn joint(out: &mut String, indent: &str, spec: &JointSpec, armature: f64) {
    let kind = match spec.kind {
        JointKind::Revolute => "hinge",
        JointKind::Prismatic => "slide",
    };
    let _ = writeln!(
        out,
        "{indent}<joint name=\"{}\" type=\"{kind}\" axis=\"{}\" armature=\"{armature}\" limited=\"false\"/>",
        spec.name,
        v3(&spec.axis)
    );
}

fn site(out: &mut String, indent: &str, name: &str, p: &Point3<f64>) {
    let _ = writeln!(
        out,
        "{indent}<site name=\"{name}\" pos=\"{}\" size=\"0.003\" rgba=\"0.8 0.2 0.2 1\"/>",
        v3(&p.coords)
    );
}

/// MuJoCo steps per 2 ms control step that an export takes by default: 20, a 0.1 ms step, the
/// one the cross-check's limits were measured at (tests/mujoco/test_mujoco.py), and well below
/// MuJoCo's largest step of that accuracy (0.5 ms, tests/mujoco/bench.py). MuJoCo is the
/// reference there, so its step does not follow the twin's.
pub const MUJOCO_SUBSTEPS: usize = 20;

/// The MJCF text and its sidecar for `model` starting at the robot's home pose, MuJoCo stepping
/// `substeps` times per control step.
pub fn to_mjcf(model: &TwinModel, substeps: usize) -> Result<(String, MjcfSidecar), ExportError> {
    let options = &model.options;
    if options.pin_compliance.is_some() {
        return Err(ExportError::Unsupported {
            feature: "compliant pins (pins.compliant = true); export with rigid pins".into(),
        });
    }
    let robot = &model.robot;
    let anatomy = &model.anatomy;
    let substeps = substeps.max(1);
    let timestep = options.dt_s / substeps as f64;
    let mut x = String::new();
    let _ = writeln!(
        x,
        "<mujoco model=\"{}\">\n  <!-- Exported by robossis from the twin's model; do not edit. -->",
        robot.name
    );
    let _ = writeln!(
        x,
        "  <compiler angle=\"radian\" inertiafromgeom=\"false\" autolimits=\"true\"/>"
    );
    let _ = writeln!(
        x,
        "  <option timestep=\"{timestep}\" gravity=\"{}\" integrator=\"implicitfast\"/>",
        v3(&anatomy.gravity_in_base)
    );
    let _ = writeln!(
        x,
        "  <default><geom contype=\"0\" conaffinity=\"0\" group=\"1\"/><equality solref=\"{} 1\" solimp=\"0.99 0.999 0.0001\"/></default>",
        2.0 * timestep
    );
    x.push_str("  <worldbody>\n");
    // The fixed ring is the base frame (the world); the proximal fragment is fixed in it.
    let _ = writeln!(
        x,
        "    <body name=\"proximal_fragment\" {}>",
        pose_attrs(&anatomy.base_from_proximal)
    );
    for m in &anatomy.muscles.muscles {
        site(
            &mut x,
            "      ",
            &format!("{}_origin", m.name),
            &m.p_origin_in_proximal,
        );
    }
    x.push_str("    </body>\n");
    for arm in &robot.arms {
        let specs = [&arm.swing, &arm.tilt, &arm.extend];
        for (k, spec) in specs.iter().enumerate() {
            let indent = "  ".repeat(k + 2);
            let _ = writeln!(
                x,
                "{indent}<body name=\"{}\" {}>",
                arm.links.names[k],
                pose_attrs(&spec.parent_from_joint)
            );
            let armature = if k == 0 {
                options.swing_armature_kg_m2
            } else {
                0.0
            };
            joint(&mut x, &format!("{indent}  "), spec, armature);
            inertial(&mut x, &format!("{indent}  "), &arm.links.inertials[k]);
            let _ = writeln!(
                x,
                "{indent}  <geom type=\"sphere\" size=\"0.01\" pos=\"{}\"/>",
                v3(&arm.links.inertials[k].p_com_in_link.coords)
            );
        }
        for k in (0..3).rev() {
            let _ = writeln!(x, "{}</body>", "  ".repeat(k + 2));
        }
    }
    let _ = writeln!(
        x,
        "    <body name=\"{}\" {}>\n      <freejoint name=\"moving_ring_free\"/>",
        robot.moving_ring_link,
        pose_attrs(&robot.base_from_ring_home)
    );
    inertial(&mut x, "      ", &robot.moving_ring_inertial);
    let _ = writeln!(
        x,
        "      <geom type=\"sphere\" size=\"0.02\" pos=\"{}\"/>",
        v3(&robot.moving_ring_inertial.p_com_in_link.coords)
    );
    let _ = writeln!(
        x,
        "      <body name=\"distal_fragment\" {}>",
        pose_attrs(&model.ring_from_distal)
    );
    inertial(
        &mut x,
        "        ",
        &crate::twin::build::fragment_inertial(model),
    );
    for m in &anatomy.muscles.muscles {
        site(
            &mut x,
            "        ",
            &format!("{}_insertion", m.name),
            &m.p_insertion_in_distal,
        );
    }
    x.push_str("      </body>\n    </body>\n  </worldbody>\n  <equality>\n");
    for arm in &robot.arms {
        let _ = writeln!(
            x,
            "    <connect name=\"{}\" body1=\"{}\" body2=\"{}\" anchor=\"{}\"/>",
            arm.ball.name,
            arm.links.names[2],
            robot.moving_ring_link,
            v3(&arm.ball.rod_from_ball.translation.vector)
        );
    }
    for spec in robot.actuators() {
        let _ = writeln!(
            x,
            "    <joint name=\"{0}_lock\" joint1=\"{0}\" active=\"false\"/>",
            spec.name
        );
    }
    x.push_str("  </equality>\n  <actuator>\n");
    let mut actuators = Vec::new();
    for spec in robot.actuators() {
        let (kp, kv) = model.servo_gains(spec.kind);
        let _ = writeln!(
            x,
            "    <position name=\"{0}\" joint=\"{0}\" kp=\"{kp}\" kv=\"{kv}\" forcelimited=\"true\" forcerange=\"{1} {2}\"/>",
            spec.name, -spec.effort_rating, spec.effort_rating
        );
        actuators.push(ActuatorRecord {
            name: spec.name.clone(),
            kind: spec.kind,
            kp,
            kv,
            force_limit: spec.effort_rating,
        });
    }
    x.push_str("  </actuator>\n</mujoco>\n");
    let brakes = model.brakes();
    let sidecar = MjcfSidecar {
        lock_stiffness_scale: options.lock_stiffness_scale,
        lock_damping_scale: options.lock_damping_scale,
        brake_holding_ratio: brakes.holding_ratio,
        brake_engage_s: brakes.engage_s,
        timestep_s: timestep,
        control_dt_s: options.dt_s,
        substeps,
        settle_s: options.settle_s,
        integral_rate_per_s: options.integral_rate_per_s,
        initial_integral: model.servo_preload(&robot.base_from_ring_home),
        actuators,
        muscles: anatomy
            .muscles
            .muscles
            .iter()
            .map(|m| MuscleRecord {
                name: m.name.clone(),
                origin_site: format!("{}_origin", m.name),
                insertion_site: format!("{}_insertion", m.name),
                rest_length_m: m.rest_length_m,
                stiffness_n_per_m: m.stiffness_n_per_m,
                pretension_n: m.pretension_n,
                damping_n_s_per_m: m.damping_n_s_per_m,
                max_force_n: m.max_force_n,
            })
            .collect(),
        moving_ring_body: robot.moving_ring_link.clone(),
        distal_body: "distal_fragment".into(),
    };
    Ok((x, sidecar))
}
