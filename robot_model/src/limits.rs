//! Joint limits: stroke, revolute ranges and ball cones, and the violations of a joint state.

use serde::Serialize;

use crate::ik::JointState;
use crate::model::{JointSpec, RobotModel};

/// One joint outside its range.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimitViolation {
    /// The joint's name (URDF joint or loop closure).
    pub joint: String,
    /// Which quantity: `"angle"`, `"extension"` or `"cone angle"`.
    pub quantity: &'static str,
    /// Its value, rad or m.
    pub value: f64,
    /// Allowed range, rad or m.
    pub lower: f64,
    /// Allowed range, rad or m.
    pub upper: f64,
    /// `"rad"` or `"m"`.
    pub unit: &'static str,
}

impl std::fmt::Display for LimitViolation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (scale, unit) = if self.unit == "rad" {
            (180.0 / std::f64::consts::PI, "deg")
        } else {
            (1000.0, "mm")
        };
        write!(
            f,
            "joint \"{}\": {} {:.3} {unit} is outside [{:.3}, {:.3}] {unit}",
            self.joint,
            self.quantity,
            self.value * scale,
            self.lower * scale,
            self.upper * scale
        )
    }
}

fn check(spec: &JointSpec, value: f64, out: &mut Vec<LimitViolation>) {
    if !(spec.lower..=spec.upper).contains(&value) {
        out.push(LimitViolation {
            joint: spec.name.clone(),
            quantity: match spec.kind {
                crate::JointKind::Revolute => "angle",
                crate::JointKind::Prismatic => "extension",
            },
            value,
            lower: spec.lower,
            upper: spec.upper,
            unit: spec.kind.unit(),
        });
    }
}

impl RobotModel {
    /// Every joint of `joints` that lies outside its range: swing and tilt angles, extension
    /// (the stroke), and the ball cones. Empty when the state is inside all limits.
    pub fn limit_violations(&self, joints: &JointState) -> Vec<LimitViolation> {
        let mut out = Vec::new();
        for (arm, j) in self.arms.iter().zip(&joints.arms) {
            check(&arm.swing, j.swing_rad, &mut out);
            check(&arm.tilt, j.tilt_rad, &mut out);
            check(&arm.extend, j.extend_m, &mut out);
            if j.cone_rad > arm.ball.cone_half_angle_rad {
                out.push(LimitViolation {
                    joint: arm.ball.name.clone(),
                    quantity: "cone angle",
                    value: j.cone_rad,
                    lower: 0.0,
                    upper: arm.ball.cone_half_angle_rad,
                    unit: "rad",
                });
            }
        }
        out
    }

    /// Whether every joint is inside its range (no allocation).
    pub fn within_limits(&self, joints: &JointState) -> bool {
        self.arms.iter().zip(&joints.arms).all(|(arm, j)| {
            (arm.swing.lower..=arm.swing.upper).contains(&j.swing_rad)
                && (arm.tilt.lower..=arm.tilt.upper).contains(&j.tilt_rad)
                && (arm.extend.lower..=arm.extend.upper).contains(&j.extend_m)
                && j.cone_rad <= arm.ball.cone_half_angle_rad
        })
    }
}
