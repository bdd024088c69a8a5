//! Outcome metrics: the alignment error of the distal fragment against the true proximal one.

use nalgebra::{Isometry3, Vector3};
use serde::Serialize;

/// The angle of a rotation about a unit axis (the twist of its swing-twist split), rad, in
/// (-pi, pi].
pub fn twist_about(rotation: &nalgebra::UnitQuaternion<f64>, axis: &Vector3<f64>) -> f64 {
    let q = rotation.quaternion();
    let angle = 2.0 * q.imag().dot(axis).atan2(q.w);
    (angle + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// How far the fragments are from anatomical alignment (DESIGN §9), from the distal fragment's
/// pose in the proximal fragment's frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct AlignmentError {
    /// Offset of the distal fracture end from the proximal axis, m.
    pub translation_m: f64,
    /// Angle between the two shaft axes, rad.
    pub angulation_rad: f64,
    /// Axial rotation (the twist about the proximal axis), rad, signed.
    pub rotation_rad: f64,
    /// Distal fracture end along the proximal axis, m: negative is shortening (overlap),
    /// positive a gap.
    pub length_m: f64,
}

impl AlignmentError {
    /// The error of the distal fragment at `proximal_from_distal` against its pose `target`
    /// (both in the proximal anatomical frame): the offset of the distal fracture-site point
    /// from its target across the proximal axis and along it, the angle between the distal
    /// axis and its target direction, and the twist of the relative rotation about that target
    /// direction. For the identity target this is [`Self::of`].
    pub fn against(proximal_from_distal: &Isometry3<f64>, target: &Isometry3<f64>) -> Self {
        let d = proximal_from_distal.translation.vector - target.translation.vector;
        let delta = proximal_from_distal.rotation * target.rotation.inverse();
        let axis = proximal_from_distal.rotation * Vector3::z();
        let target_axis = target.rotation * Vector3::z();
        Self {
            translation_m: d.x.hypot(d.y),
            angulation_rad: axis.dot(&target_axis).clamp(-1.0, 1.0).acos(),
            rotation_rad: twist_about(&delta, &target_axis),
            length_m: d.z,
        }
    }

    /// The error of the distal fragment at `proximal_from_distal`.
    pub fn of(proximal_from_distal: &Isometry3<f64>) -> Self {
        let p = proximal_from_distal.translation.vector;
        let r = proximal_from_distal.rotation;
        let axis = r * Vector3::z();
        // Swing-twist decomposition about z: the twist is the rotation left once the axis is
        // swung back onto z.
        let rotation_rad = twist_about(&r, &Vector3::z());
        Self {
            translation_m: p.x.hypot(p.y),
            angulation_rad: axis.z.clamp(-1.0, 1.0).acos(),
            rotation_rad,
            length_m: p.z,
        }
    }
}
