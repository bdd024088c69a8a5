//! What the X-rays pass through: analytic bodies (capped, optionally hollow and plane-cut
//! cylinders) with their attenuators, and their exact line integrals.

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use crate::scene::materials::Attenuator;

/// A half-space `normal . (p - point) <= 0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HalfSpace {
    /// A point on the plane, m.
    pub point: Point3<f64>,
    /// Outward unit normal.
    pub normal: Vector3<f64>,
}

/// A cylinder from `base` along `axis` for `length`, radius `radius`, optionally hollow (an
/// inner cylinder of `inner_radius` with another material), and cut by half-spaces.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cylinder {
    /// Centre of the base cap, m.
    pub base: Point3<f64>,
    /// Unit axis.
    pub axis: Vector3<f64>,
    /// m.
    pub length: f64,
    /// Outer radius, m.
    pub radius: f64,
    /// Inner radius, m (0: solid).
    pub inner_radius: f64,
    /// Extra cuts (a fracture plane), each keeping its inside.
    pub cuts: Vec<HalfSpace>,
}

impl Cylinder {
    /// The marker coin in the marker frame: centred on the origin, its face normal
    /// [`MarkerSize::normal_in_marker`].
    pub fn coin(marker: &crate::geometry::view::MarkerSize) -> Self {
        let t = 1e-3 * marker.thickness_mm.max(1e-6);
        let axis = marker.normal_in_marker();
        Self {
            base: Point3::origin() - axis * (0.5 * t),
            axis,
            length: t,
            radius: 0.5e-3 * marker.diameter_mm,
            inner_radius: 0.0,
            cuts: Vec::new(),
        }
    }
}

/// A body: a shape and the attenuation it adds over what it displaces.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Body {
    /// Name, for the truth sidecar.
    pub name: String,
    /// Shape.
    pub shape: Cylinder,
    /// What the outer shell (or the whole solid) adds over the displaced medium.
    pub attenuation: Attenuator,
    /// What the hollow's filling adds over the displaced medium.
    pub inner_attenuation: Attenuator,
}

/// `[t0, t1]` where a ray `o + t d` (unit d) is inside the infinite cylinder.
fn cylinder_interval(
    q: &Vector3<f64>,
    d: &Vector3<f64>,
    axis: &Vector3<f64>,
    radius: f64,
) -> Option<(f64, f64)> {
    let q_perp = q - axis * q.dot(axis);
    let d_perp = d - axis * d.dot(axis);
    let a = d_perp.norm_squared();
    let c = q_perp.norm_squared() - radius * radius;
    if a < 1e-18 {
        return (c < 0.0).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    let b = q_perp.dot(&d_perp);
    let disc = b * b - a * c;
    if disc <= 0.0 {
        return None;
    }
    let root = disc.sqrt();
    Some(((-b - root) / a, (-b + root) / a))
}

/// Clip `[t0, t1]` to where `n . (o + t d - p) <= 0`.
fn clip(
    interval: (f64, f64),
    o: &Point3<f64>,
    d: &Vector3<f64>,
    half: &HalfSpace,
) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = interval;
    let s0 = half.normal.dot(&(o - half.point));
    let rate = half.normal.dot(d);
    if rate.abs() < 1e-18 {
        return (s0 <= 0.0).then_some((t0, t1));
    }
    let t = -s0 / rate;
    if rate > 0.0 {
        t1 = t1.min(t);
    } else {
        t0 = t0.max(t);
    }
    (t1 > t0).then_some((t0, t1))
}

impl Cylinder {
    /// Length of the ray `o + t d` (unit d, t >= 0) inside the cylinder of radius `radius`,
    /// within the caps and the cuts, m.
    pub(crate) fn chord(&self, o: &Point3<f64>, d: &Vector3<f64>, radius: f64) -> f64 {
        if radius <= 0.0 {
            return 0.0;
        }
        let q = o - self.base;
        let Some(mut span) = cylinder_interval(&q, d, &self.axis, radius) else {
            return 0.0;
        };
        span.0 = span.0.max(0.0);
        let caps = [
            HalfSpace {
                point: self.base,
                normal: -self.axis,
            },
            HalfSpace {
                point: self.base + self.axis * self.length,
                normal: self.axis,
            },
        ];
        for half in caps.iter().chain(&self.cuts) {
            match clip(span, o, d, half) {
                Some(s) => span = s,
                None => return 0.0,
            }
        }
        (span.1 - span.0).max(0.0)
    }

    /// Length of the ray inside the solid outer cylinder, m.
    pub fn chord_outer(&self, o: &Point3<f64>, d: &Vector3<f64>) -> f64 {
        self.chord(o, d, self.radius)
    }

    /// Distance from a line through `o` along unit `d` to the cylinder's bounding sphere centre,
    /// compared with its radius: a cheap rejection.
    pub(crate) fn may_hit(&self, o: &Point3<f64>, d: &Vector3<f64>) -> bool {
        let centre = self.base + self.axis * (0.5 * self.length);
        let bound = (0.5 * self.length).hypot(self.radius);
        let q = centre - o;
        let along = q.dot(d);
        (q - d * along).norm_squared() <= bound * bound
    }
}
