//! A fracture as a displacement of the distal fragment from anatomical alignment.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The displacement of the distal fragment relative to the proximal one, and where the break is.
///
/// Both fragment frames have their origin on the shaft axis at the fracture end and z along the
/// shaft pointing distally (DESIGN §4), so in alignment they coincide. SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fracture {
    /// Shortening: how far the distal fracture end sits proximal of the proximal one, along the
    /// proximal axis, m (positive = overlap).
    pub overlap_m: f64,
    /// Translation of the distal fracture end across the proximal axis (x anterior, y), m.
    pub translation_m: [f64; 2],
    /// Angulation of the distal fragment: rotations about the proximal x then y axis, rad.
    pub angulation_rad: [f64; 2],
    /// Axial rotation of the distal fragment about its own axis, rad.
    pub rotation_rad: f64,
    /// Where the break is: fraction of the hip-to-knee distance from the hip centre.
    pub level: f64,
    /// Tilt of the fracture plane's normal from the shaft axis, about the proximal x axis, rad
    /// (0 = transverse).
    pub obliquity_rad: f64,
}

impl Default for Fracture {
    /// A displaced transverse mid-shaft fracture with the fragments side by side.
    fn default() -> Self {
        Self {
            overlap_m: 0.020,
            translation_m: [0.010, 0.028],
            angulation_rad: [6f64.to_radians(), -4f64.to_radians()],
            rotation_rad: 12f64.to_radians(),
            level: 0.57,
            obliquity_rad: 0.0,
        }
    }
}

impl Fracture {
    /// `proximal_from_distal` of the displaced fragments:
    /// `Trans(tx, ty, -overlap) * Rx(angulation x) * Ry(angulation y) * Rz(rotation)`.
    pub fn proximal_from_distal(&self) -> Isometry3<f64> {
        self.displaced(&Isometry3::identity())
    }

    /// `proximal_from_distal` of the displaced fragments when the intact bone has the distal
    /// frame at `intact`: the axial rotation about the distal fragment's own axis, then the
    /// angulation and translation in the proximal frame,
    /// `Trans(tx, ty, -overlap) * Rx(angulation x) * Ry(angulation y) * intact * Rz(rotation)`.
    /// For a straight bone (`intact` the identity) this is [`Self::proximal_from_distal`].
    pub fn displaced(&self, intact: &Isometry3<f64>) -> Isometry3<f64> {
        let [tx, ty] = self.translation_m;
        let [ax, ay] = self.angulation_rad;
        let angulation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), ax)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), ay);
        let twist = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.rotation_rad);
        Isometry3::from_parts(Translation3::new(tx, ty, -self.overlap_m), angulation)
            * intact
            * Isometry3::from_parts(Translation3::identity(), twist)
    }

    /// Unit normal of the fracture plane in the proximal fragment's frame; the proximal fragment
    /// lies on the side where `normal . p <= 0`.
    pub fn plane_normal(&self) -> Vector3<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.obliquity_rad) * Vector3::z()
    }
}
