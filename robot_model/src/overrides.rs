//! Overrides of a compiled model, the robot parameters that force-budget studies vary: actuator
//! ratings and speeds, the extend stroke, and the ring radius.

use nalgebra::{Point3, Vector3};

use crate::error::ModelError;
use crate::model::{Inertial, RobotModel};

/// What to change; `None` keeps the URDF's value. SI units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotOverrides {
    /// Rating of every swing actuator, N·m.
    pub swing_rating_n_m: Option<f64>,
    /// Rating of every extend actuator, N.
    pub extend_rating_n: Option<f64>,
    /// Speed rating of every swing actuator, rad/s.
    pub swing_speed_rad_per_s: Option<f64>,
    /// Speed rating of every extend actuator, m/s.
    pub extend_speed_m_per_s: Option<f64>,
    /// Range of every extend joint (lower, upper), m from the home length.
    pub extend_range_m: Option<[f64; 2]>,
    /// Radius of both rings (the distance of the universal joints and the ball centres from the
    /// ring axis), m. The arms stay parallel at home and keep their length; each ring keeps its
    /// cross-section, so its mass scales with the radius and its inertia with the cube.
    pub ring_radius_m: Option<f64>,
}

fn positive(field: &'static str, value: Option<f64>) -> Result<Option<f64>, ModelError> {
    match value {
        Some(v) if !(v.is_finite() && v > 0.0) => Err(ModelError::Override {
            field,
            value: v,
            allowed: "must be a number > 0",
        }),
        other => Ok(other),
    }
}

/// A ring's inertial with its radius scaled by `s` (same cross-section): centre of mass moved
/// out radially (about the ring axis z), mass times `s`, inertia times `s^3`.
fn scaled_ring(i: &Inertial, s: f64) -> Inertial {
    let c = i.p_com_in_link;
    Inertial {
        mass_kg: i.mass_kg * s,
        p_com_in_link: Point3::new(c.x * s, c.y * s, c.z),
        inertia_kg_m2: i.inertia_kg_m2 * s.powi(3),
    }
}

fn radial(v: &Vector3<f64>, s: f64) -> Vector3<f64> {
    Vector3::new(v.x * s, v.y * s, v.z)
}

impl RobotModel {
    /// This model with `overrides` applied; every value is checked.
    pub fn with_overrides(&self, overrides: &RobotOverrides) -> Result<Self, ModelError> {
        let o = overrides;
        let mut model = self.clone();
        let swing_rating = positive("swing_rating_n_m", o.swing_rating_n_m)?;
        let extend_rating = positive("extend_rating_n", o.extend_rating_n)?;
        let swing_speed = positive("swing_speed_rad_per_s", o.swing_speed_rad_per_s)?;
        let extend_speed = positive("extend_speed_m_per_s", o.extend_speed_m_per_s)?;
        let radius = positive("ring_radius_m", o.ring_radius_m)?;
        if let Some([lower, upper]) = o.extend_range_m
            && !(lower.is_finite() && upper.is_finite() && lower < 0.0 && upper > 0.0)
        {
            return Err(ModelError::Override {
                field: "extend_range_m",
                value: if lower.is_finite() && lower < 0.0 {
                    upper
                } else {
                    lower
                },
                allowed: "must be [lower, upper] with lower < 0 < upper (home inside the stroke)",
            });
        }
        for arm in &mut model.arms {
            if let Some(r) = swing_rating {
                arm.swing.effort_rating = r;
            }
            if let Some(v) = swing_speed {
                arm.swing.velocity_rating = v;
            }
            if let Some(r) = extend_rating {
                arm.extend.effort_rating = r;
            }
            if let Some(v) = extend_speed {
                arm.extend.velocity_rating = v;
            }
            if let Some([lower, upper]) = o.extend_range_m {
                arm.extend.lower = lower;
                arm.extend.upper = upper;
            }
        }
        if let Some(r) = radius {
            let s = r / self.characteristic_length_m;
            for arm in &mut model.arms {
                let t = &mut arm.swing.parent_from_joint.translation.vector;
                *t = radial(t, s);
                arm.p_universal_in_base = Point3::from(*t);
                let b = &mut arm.ball.ring_from_ball.translation.vector;
                *b = radial(b, s);
                arm.p_ball_in_ring = Point3::from(*b);
            }
            model.characteristic_length_m *= s;
            model.fixed_ring_inertial = scaled_ring(&self.fixed_ring_inertial, s);
            model.moving_ring_inertial = scaled_ring(&self.moving_ring_inertial, s);
        }
        Ok(model)
    }
}
