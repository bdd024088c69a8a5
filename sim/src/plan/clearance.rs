//! How far step 1 must distract: the least gap, along the shaft's axis, between the two fracture
//! faces wherever they overlap across the shaft while steps 2 to 4 move the distal fragment.
//!
//! The faces are one plane in the intact bone: through the fracture's point on the axis (the
//! origin of both fragment frames once reduced), bounded by a disc about the axis that holds the
//! whole face (`FemurModel::face_extent_m`). The
//! proximal fragment lies on the side `n . p <= 0` of its face, the distal one on the side
//! `n . p >= 0` of its own. A lateral move along the face's slope closes the gap by the slope
//! times the move, a lateral move across it leaves it, and an axial rotation of an oblique face
//! tips it: so how much the ends must part depends on the path, not only on the obliquity.
//! Parting them by both faces' whole reach (the shaft's radius times the slope, twice) is the
//! worst case of every path, and stretches the muscles by up to 16 mm more than a path needs.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// The fracture faces as the planner sees them (from the CT or the views).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Faces {
    /// Unit normal of the fracture plane in the proximal frame (the distal frame's, too, once
    /// reduced); the proximal fragment lies where `normal . p <= 0`.
    pub normal_in_proximal: Vector3<f64>,
    /// The radius of the disc about the proximal axis that holds the whole face, m (the face's
    /// greatest distance from the axis: the real section is neither round nor centred on it).
    pub radius_m: f64,
}

impl Default for Faces {
    /// A transverse fracture with no extent across the shaft: the gap is the ends' distance.
    fn default() -> Self {
        Self {
            normal_in_proximal: Vector3::z(),
            radius_m: 0.0,
        }
    }
}

/// Points taken round each face's rim: the gap between two planes over the lens where the
/// faces overlap is least on the lens's rim, which is made of the two faces' rims. At one
/// degree apart a sample misses the lens's corner by at most the radius times 1 deg along the
/// rim, so the gap is found to within that times the slope (0.14 mm on a 14 mm shaft at 30 deg).
const RIM_POINTS: usize = 360;

/// Poses taken along each of steps 2 to 4 (both ends included): 30 mm of translation is
/// sampled every 0.12 mm, so the gap is found to within that times the slope.
pub const POSES_PER_STEP: usize = 256;

impl Faces {
    /// How far each face reaches along the axis beyond the fracture's point on it, m: the
    /// radius times the tangent of the obliquity.
    pub fn reach_m(&self) -> f64 {
        let n = self.normal_in_proximal;
        self.radius_m * n.xy().norm() / n.z
    }

    /// The face plane's height along the axis at `(x, y)` across it, m.
    fn height_at(&self, x: f64, y: f64) -> f64 {
        let n = self.normal_in_proximal;
        -(n.x * x + n.y * y) / n.z
    }

    /// Whether `(x, y)` lies across the shaft within the face's rim.
    fn covers(&self, x: f64, y: f64) -> bool {
        let r = self.radius_m;
        x * x + y * y <= r * r * (1.0 + 1e-9) + 1e-18
    }

    /// The face's rim (and its centre) in its own fragment's frame.
    fn rim(&self) -> impl Iterator<Item = Point3<f64>> + '_ {
        let centre = std::iter::once(Point3::origin());
        centre.chain((0..RIM_POINTS).map(move |k| {
            let phi = std::f64::consts::TAU * k as f64 / RIM_POINTS as f64;
            let (x, y) = (self.radius_m * phi.cos(), self.radius_m * phi.sin());
            Point3::new(x, y, self.height_at(x, y))
        }))
    }

    /// The least axial gap between the faces with the distal fragment at
    /// `proximal_from_distal` (its frame at the fracture, as it is once reduced), m, over the
    /// points where they overlap across the shaft; `None` where they do not overlap. Each
    /// gap is measured along the axis of the fragment whose face is under the point.
    pub fn least_gap_m(&self, proximal_from_distal: &Isometry3<f64>) -> Option<f64> {
        let distal_from_proximal = proximal_from_distal.inverse();
        let mut least: Option<f64> = None;
        let mut keep = |gap: f64| least = Some(least.map_or(gap, |l: f64| l.min(gap)));
        for p in self.rim() {
            // The distal face's rim over the proximal face: its height above the proximal one.
            let q = proximal_from_distal * p;
            if self.covers(q.x, q.y) {
                keep(q.z - self.height_at(q.x, q.y));
            }
            // The proximal face's rim under the distal face: its depth below the distal one.
            let q = distal_from_proximal * p;
            if self.covers(q.x, q.y) {
                keep(self.height_at(q.x, q.y) - q.z);
            }
        }
        least
    }

    /// How much further along +z (proximal frame) the path `poses` must be moved so that the
    /// faces keep `clearance_m` apart wherever they overlap, m (negative: it could be moved
    /// back by that much); `None` where they never overlap. Moving the distal fragment along
    /// the proximal axis raises each gap over the proximal face by the move, and each gap under
    /// the distal face by the move times the cosine of the fragments' relative tilt, so the
    /// answer is exact for the first and slightly short for the second: iterate.
    pub fn lift_needed_m(
        &self,
        poses: impl Iterator<Item = Isometry3<f64>>,
        clearance_m: f64,
    ) -> Option<f64> {
        poses
            .filter_map(|pose| self.least_gap_m(&pose))
            .map(|gap| clearance_m - gap)
            .reduce(f64::max)
    }
}
