//! The compiled anatomy (immutable, shared): femur fragments (closed meshes cut from the
//! femur, with their mass properties), their intact and true displaced poses, and the muscles
//! that span the fracture.

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::anatomy::femur::{FemurModel, FemurShape, FemurSpec, FragmentModel};
use crate::anatomy::fracture::Fracture;
use crate::anatomy::muscles::{MuscleSet, MuscleSpec};
use crate::anatomy::penetration::MeshContact;
use crate::error::AnatomyError;

/// The femur's dimensions (DESIGN §7). SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FemurGeometry {
    /// Proximal end (top of the head) to the far end of the condyles, m; a mesh is scaled to it.
    pub length_m: f64,
    /// Outer (periosteal) radius of the parametric shaft, m (a mesh has its own).
    pub outer_radius_m: f64,
    /// Radius of the medullary canal, m.
    pub canal_radius_m: f64,
    /// Length of diaphysis each side of the fracture over which a fragment's local shaft axis
    /// is fitted, m (the anatomical frames, and the images' axis fits).
    pub axis_fit_length_m: f64,
}

impl Default for FemurGeometry {
    fn default() -> Self {
        Self {
            length_m: 0.45,
            outer_radius_m: 0.0135,
            canal_radius_m: 0.0055,
            axis_fit_length_m: 0.06,
        }
    }
}

/// A half-pin holding the distal fragment to the moving ring.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PinSpec {
    /// Where it enters the bone: distance from the fracture end along the distal axis, m.
    pub distance_from_fracture_m: f64,
    /// Lateral bending stiffness of the pin between bone and ring clamp, N/m (a 5 mm steel
    /// half-pin with 100 mm free length: 3 E I / L^3, about 18 N/mm).
    pub stiffness_n_per_m: f64,
}

/// The default distal pins: two, 120 and 160 mm from the fracture (either side of the moving
/// ring's plane at home), 18 N/mm each.
pub fn default_distal_pins() -> Vec<PinSpec> {
    [0.12, 0.16]
        .into_iter()
        .map(|d| PinSpec {
            distance_from_fracture_m: d,
            stiffness_n_per_m: 18_000.0,
        })
        .collect()
}

/// Everything needed to build an [`Anatomy`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnatomySpec {
    /// The femur's dimensions.
    pub femur: FemurGeometry,
    /// The femur's shape (not serialized: a mesh is read from its file).
    #[serde(skip)]
    pub shape: FemurShape,
    /// The fracture.
    pub fracture: Fracture,
    /// The muscle model.
    pub muscles: MuscleSpec,
    /// The proximal fragment's frame in the base frame (it is pinned to the fixed ring).
    pub base_from_proximal: Isometry3<f64>,
    /// Gravity in the base frame, m/s² (supine patient: anterior, base +x, points up).
    pub gravity_in_base: Vector3<f64>,
    /// The half-pins of the distal fragment.
    pub distal_pins: Vec<PinSpec>,
}

impl Default for AnatomySpec {
    fn default() -> Self {
        Self {
            femur: FemurGeometry::default(),
            shape: FemurShape::Cylinder,
            fracture: Fracture::default(),
            muscles: MuscleSpec::default(),
            // The fracture midway between the rings (0.28 m apart at home), on the ring axis.
            base_from_proximal: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 0.14),
                nalgebra::UnitQuaternion::identity(),
            ),
            gravity_in_base: Vector3::new(-9.81, 0.0, 0.0),
            distal_pins: default_distal_pins(),
        }
    }
}

/// A femur fragment's rigid-body figures, in its anatomical frame (origin at the fracture site
/// on its local shaft axis, z distal): it reaches from there to the hip (proximal, towards -z)
/// or the knee (distal, towards +z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Fragment {
    /// Length along the axis from the fracture site, m.
    pub length_m: f64,
    /// Mass (cortex and marrow), kg.
    pub mass_kg: f64,
    /// Centre of mass in the fragment frame, m.
    pub p_com_in_fragment: Point3<f64>,
    /// Inertia about the centre of mass, fragment-frame axes, kg·m².
    pub inertia_about_com_kg_m2: Matrix3<f64>,
}

impl Fragment {
    fn of(model: &FragmentModel) -> Self {
        Self {
            length_m: model.length_m,
            mass_kg: model.mass.mass_kg,
            p_com_in_fragment: model.mass.p_com,
            inertia_about_com_kg_m2: model.mass.inertia_about_com_kg_m2,
        }
    }
}

/// The compiled anatomy.
#[derive(Debug, Clone, Serialize)]
pub struct Anatomy {
    /// The femur's dimensions.
    pub femur: FemurGeometry,
    /// The femur's meshes and anatomical frames (serialized as its summary only).
    #[serde(skip)]
    pub model: FemurModel,
    /// The fracture.
    pub fracture: Fracture,
    /// Proximal fragment (hip side), fixed to the fixed ring.
    pub proximal: Fragment,
    /// Distal fragment (knee side), fixed to the moving ring.
    pub distal: Fragment,
    /// The proximal fragment's frame in the base frame.
    pub base_from_proximal: Isometry3<f64>,
    /// The distal fragment's pose in the proximal frame in the intact bone: where a perfect
    /// reduction puts it.
    pub proximal_from_distal_intact: Isometry3<f64>,
    /// The true displaced pose of the distal fragment before reduction.
    pub proximal_from_distal_start: Isometry3<f64>,
    /// The spanning muscles.
    pub muscles: MuscleSet,
    /// Gravity in the base frame, m/s².
    pub gravity_in_base: Vector3<f64>,
    /// The distal fragment's half-pins.
    pub distal_pins: Vec<PinSpec>,
    /// The fragments' meshes for the interpenetration check.
    #[serde(skip)]
    contact: MeshContact,
}

impl Anatomy {
    /// How far each fracture face reaches along the shaft axis beyond the fracture's point on
    /// the axis, m: the shaft's outer radius times the tangent of the obliquity (0 for a
    /// transverse fracture).
    pub fn face_reach_m(&self) -> f64 {
        self.model.shaft_radius_m * self.fracture.obliquity_rad.tan().abs()
    }

    /// Validate and compile.
    pub fn new(spec: &AnatomySpec) -> Result<Self, AnatomyError> {
        let f = &spec.fracture;
        let femur = &spec.femur;
        let checks: [(&str, f64, bool, &str); 8] = [
            (
                "femur outer radius",
                femur.outer_radius_m,
                (0.005..=0.03).contains(&femur.outer_radius_m),
                "5 to 30 mm",
            ),
            (
                "femur canal radius",
                femur.canal_radius_m,
                femur.canal_radius_m >= 0.0 && femur.canal_radius_m < femur.outer_radius_m,
                "0 up to the outer radius",
            ),
            (
                "fracture overlap",
                f.overlap_m,
                (-0.05..=0.08).contains(&f.overlap_m),
                "-50 to 80 mm",
            ),
            (
                "fracture translation x",
                f.translation_m[0],
                f.translation_m[0].abs() <= 0.06,
                "-60 to 60 mm",
            ),
            (
                "fracture translation y",
                f.translation_m[1],
                f.translation_m[1].abs() <= 0.06,
                "-60 to 60 mm",
            ),
            (
                "fracture angulation",
                f.angulation_rad[0].hypot(f.angulation_rad[1]),
                f.angulation_rad[0].hypot(f.angulation_rad[1]) <= 45f64.to_radians(),
                "at most 45 deg in all",
            ),
            (
                "fracture rotation",
                f.rotation_rad,
                f.rotation_rad.abs() <= 90f64.to_radians(),
                "-90 to 90 deg",
            ),
            (
                "fracture obliquity",
                f.obliquity_rad,
                f.obliquity_rad.abs() <= 60f64.to_radians(),
                "-60 to 60 deg",
            ),
        ];
        for (field, value, ok, allowed) in checks {
            if !(value.is_finite() && ok) {
                return Err(AnatomyError::OutOfRange {
                    field: field.to_string(),
                    value,
                    allowed: allowed.to_string(),
                });
            }
        }
        if !spec.gravity_in_base.iter().all(|g| g.is_finite()) {
            return Err(AnatomyError::OutOfRange {
                field: "gravity".into(),
                value: spec.gravity_in_base.norm(),
                allowed: "finite".into(),
            });
        }
        let range = AnatomyError::check;
        range(
            "femur length",
            femur.length_m,
            (0.3..=0.6).contains(&femur.length_m),
            "0.3 to 0.6 m",
        )?;
        range(
            "fracture level",
            f.level,
            (0.2..=0.8).contains(&f.level),
            "0.2 to 0.8 of the femur's length (the shaft)",
        )?;
        range(
            "femur axis fit length",
            femur.axis_fit_length_m,
            (0.02..=0.15).contains(&femur.axis_fit_length_m),
            "20 to 150 mm",
        )?;
        let model = FemurModel::new(&FemurSpec {
            shape: &spec.shape,
            length_m: femur.length_m,
            outer_radius_m: femur.outer_radius_m,
            canal_radius_m: femur.canal_radius_m,
            level: f.level,
            obliquity_rad: f.obliquity_rad,
            axis_fit_length_m: femur.axis_fit_length_m,
        })?;
        let muscles = if model.is_mesh {
            MuscleSet::gait2392_on(&model, &spec.muscles)?
        } else {
            MuscleSet::gait2392(f.level, femur.length_m, &spec.muscles)?
        };
        let distal_length = model.distal.length_m;
        for (k, pin) in spec.distal_pins.iter().enumerate() {
            let ok_at =
                pin.distance_from_fracture_m > 0.0 && pin.distance_from_fracture_m < distal_length;
            let ok_k = pin.stiffness_n_per_m.is_finite() && pin.stiffness_n_per_m > 0.0;
            if !(ok_at && ok_k) {
                return Err(AnatomyError::OutOfRange {
                    field: format!("distal pin {k}"),
                    value: if ok_at {
                        pin.stiffness_n_per_m
                    } else {
                        pin.distance_from_fracture_m
                    },
                    allowed: format!(
                        "a positive stiffness, and a position inside the distal fragment (0 to {:.0} mm)",
                        distal_length * 1e3
                    ),
                });
            }
        }
        let intact = model.proximal_from_distal_intact;
        Ok(Self {
            femur: *femur,
            fracture: *f,
            proximal: Fragment::of(&model.proximal),
            distal: Fragment::of(&model.distal),
            base_from_proximal: spec.base_from_proximal,
            proximal_from_distal_intact: intact,
            proximal_from_distal_start: f.displaced(&intact),
            muscles,
            gravity_in_base: spec.gravity_in_base,
            distal_pins: spec.distal_pins.clone(),
            contact: MeshContact::new(&model, femur.axis_fit_length_m),
            model,
        })
    }

    /// The alignment error of the distal fragment at `proximal_from_distal` against its intact
    /// pose.
    pub fn alignment_error(&self, proximal_from_distal: &Isometry3<f64>) -> crate::AlignmentError {
        crate::AlignmentError::against(proximal_from_distal, &self.proximal_from_distal_intact)
    }

    /// How deep the two fragments interpenetrate, m (0 when they do not), for the distal
    /// fragment at `proximal_from_distal`. Points on each fragment's outer surface and end face
    /// within `reach_m` of its fracture end are tested against the other fragment's solid (the
    /// shaft cylinder cut by the fracture plane).
    /// For a femur mesh the fragments' meshes are tested against each other instead
    /// ([`MeshContact`]).
    pub fn penetration_m(&self, proximal_from_distal: &Isometry3<f64>, reach_m: f64) -> f64 {
        if self.model.is_mesh {
            return self.contact.penetration_m(proximal_from_distal);
        }
        let r = self.femur.outer_radius_m;
        let normal = self.fracture.plane_normal();
        // Quick rejection: each fragment's part within `reach_m` of its end lies inside a
        // capsule around its axis (the oblique cut adds r tan(obliquity) along the axis); two
        // capsules farther apart than their radii cannot touch.
        let cut = r * self.fracture.obliquity_rad.tan().abs();
        let capsule_radius = r.hypot(cut);
        let proximal_axis = (
            Point3::new(0.0, 0.0, -reach_m - cut),
            Point3::new(0.0, 0.0, cut),
        );
        let distal_axis = (
            proximal_from_distal * Point3::new(0.0, 0.0, -cut),
            proximal_from_distal * Point3::new(0.0, 0.0, reach_m + cut),
        );
        if segment_distance(proximal_axis, distal_axis) >= 2.0 * capsule_radius {
            return 0.0;
        }
        let distal_from_proximal = proximal_from_distal.inverse();
        // Depth of point p (fragment frame) inside a fragment: the solid is the cylinder of
        // radius r on the side `side * (n . p) >= 0` of the fracture plane, within its length.
        let depth = |p: &Point3<f64>, side: f64, length: f64| {
            let radial = r - p.x.hypot(p.y);
            let plane = side * normal.dot(&p.coords);
            let along = length - side * p.z;
            radial.min(plane).min(along).max(0.0)
        };
        let mut worst: f64 = 0.0;
        let rings = 12;
        let around = 24;
        for ring in 0..=rings {
            let offset = reach_m * ring as f64 / rings as f64;
            for k in 0..around {
                let angle = std::f64::consts::TAU * k as f64 / around as f64;
                for radius in [r, 0.5 * r] {
                    if radius < r && ring > 0 {
                        continue;
                    }
                    let (x, y) = (radius * angle.cos(), radius * angle.sin());
                    // A point on the distal fragment, `offset` distal of its fracture plane.
                    let z_d = offset - (normal.x * x + normal.y * y) / normal.z;
                    let p_d = Point3::new(x, y, z_d);
                    worst = worst.max(depth(
                        &(proximal_from_distal * p_d),
                        -1.0,
                        self.proximal.length_m,
                    ));
                    // A point on the proximal fragment, `offset` proximal of its fracture plane.
                    let z_p = -offset - (normal.x * x + normal.y * y) / normal.z;
                    let p_p = Point3::new(x, y, z_p);
                    worst = worst.max(depth(
                        &(distal_from_proximal * p_p),
                        1.0,
                        self.distal.length_m,
                    ));
                }
            }
        }
        worst
    }
}

/// Shortest distance between two segments `(a0, a1)` and `(b0, b1)`, m.
fn segment_distance(a: (Point3<f64>, Point3<f64>), b: (Point3<f64>, Point3<f64>)) -> f64 {
    let (d1, d2) = (a.1 - a.0, b.1 - b.0);
    let r = a.0 - b.0;
    let (aa, ee, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
    let (c, bb) = (d1.dot(&r), d1.dot(&d2));
    let denom = aa * ee - bb * bb;
    // Closest parameters on the infinite lines, clamped; then re-clamped (Ericson, 5.1.9).
    let mut s = if denom > 1e-18 {
        ((bb * f - c * ee) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (bb * s + f) / ee;
    if t < 0.0 {
        t = 0.0;
        s = (-c / aa).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((bb - c) / aa).clamp(0.0, 1.0);
    }
    ((a.0 + d1 * s) - (b.0 + d2 * t)).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_distance_cases() {
        let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
        // Crossing at right angles, 1 apart.
        assert!(
            (segment_distance(
                (p(-1.0, 0.0, 0.0), p(1.0, 0.0, 0.0)),
                (p(0.0, -1.0, 1.0), p(0.0, 1.0, 1.0))
            ) - 1.0)
                .abs()
                < 1e-15
        );
        // Parallel, overlapping, 2 apart.
        assert!(
            (segment_distance(
                (p(0.0, 0.0, 0.0), p(0.0, 0.0, 1.0)),
                (p(2.0, 0.0, 0.5), p(2.0, 0.0, 3.0))
            ) - 2.0)
                .abs()
                < 1e-15
        );
        // Collinear with a gap of 0.5.
        assert!(
            (segment_distance(
                (p(0.0, 0.0, 0.0), p(0.0, 0.0, 1.0)),
                (p(0.0, 0.0, 1.5), p(0.0, 0.0, 3.0))
            ) - 0.5)
                .abs()
                < 1e-15
        );
        // End to end at an angle: closest points are the endpoints (1,0,0) and (2,1,0).
        assert!(
            (segment_distance(
                (p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0)),
                (p(2.0, 1.0, 0.0), p(3.0, 3.0, 0.0))
            ) - 2f64.sqrt())
            .abs()
                < 1e-15
        );
    }
}
