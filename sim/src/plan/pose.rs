//! A rigid pose as it is written to JSON: translation in mm and a rotation vector in degrees,
//! plus the exact quaternion.

use nalgebra::Isometry3;
use serde::Serialize;

/// A pose for reports: readable units, and the exact rotation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseRecord {
    /// Translation, mm.
    pub translation_mm: [f64; 3],
    /// Rotation vector (axis times angle), deg.
    pub rotation_vector_deg: [f64; 3],
    /// Unit quaternion `[x, y, z, w]`.
    pub quaternion_xyzw: [f64; 4],
}

impl From<&Isometry3<f64>> for PoseRecord {
    fn from(pose: &Isometry3<f64>) -> Self {
        let t = pose.translation.vector * 1e3;
        let r = pose.rotation.scaled_axis().map(f64::to_degrees);
        let q = pose.rotation.coords;
        Self {
            translation_mm: [t.x, t.y, t.z],
            rotation_vector_deg: [r.x, r.y, r.z],
            quaternion_xyzw: [q.x, q.y, q.z, q.w],
        }
    }
}
