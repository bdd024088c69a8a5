//! `robossis robot info`: a human-readable and JSON summary of a robot model.

use std::fmt::Write;

use robot_model::{JointKind, KinematicsError, RobotModel, WorkspaceOptions};
use serde::Serialize;

/// One actuator, in display units.
#[derive(Debug, Serialize)]
pub struct ActuatorReport {
    /// URDF joint name.
    pub joint: String,
    /// `revolute` or `prismatic`.
    pub kind: JointKind,
    /// Joint range: deg for revolute, mm of extension for prismatic.
    pub range: [f64; 2],
    /// Unit of `range`.
    pub range_unit: &'static str,
    /// Rating: N·m for revolute, N for prismatic.
    pub rating: f64,
    /// Unit of `rating`.
    pub rating_unit: &'static str,
    /// Speed rating: deg/s or mm/s.
    pub speed: f64,
    /// Unit of `speed`.
    pub speed_unit: &'static str,
}

/// One arm's geometry.
#[derive(Debug, Serialize)]
pub struct ArmReport {
    /// The arm's loop closure (ball joint).
    pub ball: String,
    /// Universal-joint centre in the base frame, mm.
    pub universal_mm: [f64; 3],
    /// Ball centre in the moving-ring frame, mm.
    pub ball_in_ring_mm: [f64; 3],
    /// Arm length at home, mm.
    pub length_at_home_mm: f64,
    /// Arm length range (the stroke), mm.
    pub stroke_mm: [f64; 2],
    /// Tilt (passive revolute) range, deg.
    pub tilt_range_deg: [f64; 2],
    /// Ball cone half-angle, deg.
    pub cone_half_angle_deg: f64,
}

/// Workspace extents from home.
#[derive(Debug, Serialize)]
pub struct WorkspaceReport {
    /// Translation along base x, y, z: [min, max], mm.
    pub translation_mm: [[f64; 2]; 3],
    /// Rotation about base x, y, z through the ring's home origin: [min, max], deg.
    pub rotation_deg: [[f64; 2]; 3],
    /// The conditioning floor that bounds the workspace (inverse condition number).
    pub min_inverse_condition: f64,
}

/// Everything `robot info` reports.
#[derive(Debug, Serialize)]
pub struct RobotReport {
    /// URDF robot name.
    pub name: String,
    /// Where the model came from.
    pub source: String,
    /// Moving-ring home pose: translation, mm.
    pub home_translation_mm: [f64; 3],
    /// Moving-ring home pose: roll, pitch, yaw, deg.
    pub home_rpy_deg: [f64; 3],
    /// Mean ball-centre radius on the moving ring, mm.
    pub characteristic_length_mm: f64,
    /// Moving ring mass, kg.
    pub moving_ring_mass_kg: f64,
    /// Moving ring plus arms, kg.
    pub moving_mass_kg: f64,
    /// The arms.
    pub arms: Vec<ArmReport>,
    /// The six actuators.
    pub actuators: Vec<ActuatorReport>,
    /// Inverse condition number of the homogenised Jacobian at home.
    pub inverse_condition_at_home: f64,
    /// Workspace extents from home.
    pub workspace: WorkspaceReport,
}

fn mm(v: &nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x * 1e3, v.y * 1e3, v.z * 1e3]
}

impl RobotReport {
    /// Evaluate the model at home and sample its workspace.
    pub fn new(model: &RobotModel, source: &str) -> Result<Self, KinematicsError> {
        let home = model.base_from_ring_home;
        let ik = model.inverse_kinematics(&home)?;
        let (roll, pitch, yaw) = home.rotation.euler_angles();
        let options = WorkspaceOptions::default();
        let extents = model.workspace_extents(&options);
        let arms = model
            .arms
            .iter()
            .zip(&ik.joints.arms)
            .map(|(arm, j)| ArmReport {
                ball: arm.ball.name.clone(),
                universal_mm: mm(&arm.p_universal_in_base.coords),
                ball_in_ring_mm: mm(&arm.p_ball_in_ring.coords),
                length_at_home_mm: j.length_m * 1e3,
                stroke_mm: [
                    (arm.length_at_zero_extension_m + arm.extend.lower) * 1e3,
                    (arm.length_at_zero_extension_m + arm.extend.upper) * 1e3,
                ],
                tilt_range_deg: [arm.tilt.lower.to_degrees(), arm.tilt.upper.to_degrees()],
                cone_half_angle_deg: arm.ball.cone_half_angle_rad.to_degrees(),
            })
            .collect();
        let actuators = model
            .actuators()
            .iter()
            .map(|j| {
                let (scale, range_unit, rating_unit, speed_unit) = match j.kind {
                    JointKind::Revolute => (1f64.to_degrees(), "deg", "N m", "deg/s"),
                    JointKind::Prismatic => (1e3, "mm", "N", "mm/s"),
                };
                ActuatorReport {
                    joint: j.name.clone(),
                    kind: j.kind,
                    range: [j.lower * scale, j.upper * scale],
                    range_unit,
                    rating: j.effort_rating,
                    rating_unit,
                    speed: j.velocity_rating * scale,
                    speed_unit,
                }
            })
            .collect();
        let deg = |pair: [f64; 2]| [pair[0].to_degrees(), pair[1].to_degrees()];
        Ok(Self {
            name: model.name.clone(),
            source: source.to_string(),
            home_translation_mm: mm(&home.translation.vector),
            home_rpy_deg: [roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()],
            characteristic_length_mm: model.characteristic_length_m * 1e3,
            moving_ring_mass_kg: model.moving_ring_inertial.mass_kg,
            moving_mass_kg: model.moving_mass_kg(),
            arms,
            actuators,
            inverse_condition_at_home: model.inverse_condition(&ik),
            workspace: WorkspaceReport {
                translation_mm: extents.translation_m.map(|p| [p[0] * 1e3, p[1] * 1e3]),
                rotation_deg: extents.rotation_rad.map(deg),
                min_inverse_condition: options.min_inverse_condition,
            },
        })
    }

    /// The report as aligned plain-text tables.
    pub fn table(&self) -> String {
        let mut s = String::new();
        // Adding 0.0 turns -0.0 into 0.0 for display.
        let xyz = |v: [f64; 3]| format!("{:8.1} {:8.1} {:8.1}", v[0] + 0.0, v[1] + 0.0, v[2] + 0.0);
        // Writing to a String cannot fail.
        let _ = writeln!(s, "Robot \"{}\" from {}", self.name, self.source);
        let _ = writeln!(
            s,
            "Home pose of the moving ring: translation {} mm, rpy {} deg",
            xyz(self.home_translation_mm),
            xyz(self.home_rpy_deg)
        );
        let _ = writeln!(
            s,
            "Moving ring {:.2} kg, moving parts {:.2} kg, ball radius {:.1} mm",
            self.moving_ring_mass_kg, self.moving_mass_kg, self.characteristic_length_mm
        );
        let _ = writeln!(s, "\nArms");
        let _ = writeln!(
            s,
            "  {:<10} {:>26} {:>26} {:>9} {:>15} {:>13} {:>6}",
            "ball",
            "universal in base (mm)",
            "ball in ring (mm)",
            "home (mm)",
            "stroke (mm)",
            "tilt (deg)",
            "cone"
        );
        for a in &self.arms {
            let _ = writeln!(
                s,
                "  {:<10} {:>26} {:>26} {:>9.1} {:>7.1}..{:<6.1} {:>6.1}..{:<5.1} {:>5.1}°",
                a.ball,
                xyz(a.universal_mm),
                xyz(a.ball_in_ring_mm),
                a.length_at_home_mm,
                a.stroke_mm[0],
                a.stroke_mm[1],
                a.tilt_range_deg[0],
                a.tilt_range_deg[1],
                a.cone_half_angle_deg
            );
        }
        let _ = writeln!(s, "\nActuators");
        let _ = writeln!(
            s,
            "  {:<12} {:<10} {:>22} {:>14} {:>14}",
            "joint", "kind", "range", "rating", "speed"
        );
        for a in &self.actuators {
            let kind = match a.kind {
                JointKind::Revolute => "revolute",
                JointKind::Prismatic => "prismatic",
            };
            let _ = writeln!(
                s,
                "  {:<12} {:<10} {:>8.1} .. {:>6.1} {:<4} {:>8.0} {:<5} {:>8.1} {:<5}",
                a.joint,
                kind,
                a.range[0],
                a.range[1],
                a.range_unit,
                a.rating,
                a.rating_unit,
                a.speed,
                a.speed_unit
            );
        }
        let _ = writeln!(
            s,
            "\nConditioning at home (inverse condition number, homogenised Jacobian): {:.4}",
            self.inverse_condition_at_home
        );
        let w = &self.workspace;
        let _ = writeln!(
            s,
            "\nWorkspace from home (reachable, inside every limit, inverse condition >= {}):",
            w.min_inverse_condition
        );
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            let _ = writeln!(
                s,
                "  along {axis}: {:>7.1} .. {:>6.1} mm    about {axis}: {:>6.1} .. {:>5.1} deg",
                w.translation_mm[k][0],
                w.translation_mm[k][1],
                w.rotation_deg[k][0],
                w.rotation_deg[k][1]
            );
        }
        s
    }
}
