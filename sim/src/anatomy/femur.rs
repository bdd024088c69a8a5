//! The femur as the twin models it: a closed surface mesh (the gait2392 femur by default, or
//! the parametric cylinder), the anatomical frames of the two fragments fixed to the intact bone
//! (DESIGN §4), and the fracture plane's cut into two closed fragment meshes, each with its
//! medullary canal and its mass properties. Every stage uses these same meshes.

use std::sync::Arc;

use imaging::TriangleMesh;
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::anatomy::mass::MassProperties;
use crate::error::AnatomyError;

/// Cortical bone density, kg/m³.
pub const CORTICAL_DENSITY_KG_PER_M3: f64 = 1900.0;
/// Marrow density, kg/m³.
pub const MARROW_DENSITY_KG_PER_M3: f64 = 1000.0;
/// The share of each fragment's length, from the fracture, that the medullary canal runs
/// (the diaphysis; the metaphyses are cancellous bone, modelled as cortex).
pub const CANAL_SHARE_OF_FRAGMENT: f64 = 0.6;
/// Facets of the parametric cylinder's mesh.
const CYLINDER_FACETS: usize = 96;
/// A femur this long, along its shaft, is taken to be in metres; outside it the units are wrong.
const FEMUR_LENGTH_RANGE_M: (f64, f64) = (0.2, 0.8);

/// The gait2392 right femur (OpenSim femur_r frame, metres; credited in `sim/data/README.md`).
pub const GAIT2392_FEMUR_STL: &[u8] = include_bytes!("../../data/femur_r.stl");

/// The shape a femur is built from.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum FemurShape {
    /// A straight hollow cylinder of the [`FemurGeometry`](crate::FemurGeometry) radii.
    #[default]
    Cylinder,
    /// A closed surface mesh of the whole femur in the OpenSim `femur_r` frame (x anterior,
    /// y up the shaft, metres), scaled to the femur's length.
    Mesh {
        /// The mesh as read.
        mesh: Arc<TriangleMesh>,
        /// Where it came from, for messages.
        origin: String,
    },
}

impl FemurShape {
    /// The built-in gait2392 femur.
    pub fn gait2392() -> Result<Self, AnatomyError> {
        let mesh = TriangleMesh::from_stl(GAIT2392_FEMUR_STL, "the built-in gait2392 femur")
            .map_err(|e| AnatomyError::Mesh {
                origin: "the built-in gait2392 femur".into(),
                problem: e.to_string(),
            })?;
        Ok(Self::Mesh {
            mesh: Arc::new(mesh),
            origin: "the built-in gait2392 femur".into(),
        })
    }
}

/// One fragment as compiled: its closed mesh and canal in its anatomical frame, and its mass.
#[derive(Debug, Clone, PartialEq)]
pub struct FragmentModel {
    /// The fragment's outer surface, closed by the fracture cap, in its own frame, m.
    pub mesh: Arc<TriangleMesh>,
    /// Its medullary canal (marrow), closed, in its own frame, m.
    pub canal: Arc<TriangleMesh>,
    /// Length from the fracture site along the axis to the far end, m.
    pub length_m: f64,
    /// Bone and marrow.
    pub mass: MassProperties,
}

/// The compiled femur: the intact bone, its anatomical frames, and the two fragments.
#[derive(Debug, Clone, PartialEq)]
pub struct FemurModel {
    /// Which shape it was built from (true for the surface mesh, false for the cylinder).
    pub is_mesh: bool,
    /// The intact femur in the femur's own frame, scaled, m.
    pub intact: Arc<TriangleMesh>,
    /// The proximal anatomical frame (origin at the fracture site on the proximal fragment's
    /// local shaft axis, z distal along it, x anterior) in the femur frame.
    pub femur_from_proximal: Isometry3<f64>,
    /// The distal anatomical frame relative to the proximal one in the intact bone (identity
    /// for a straight shaft, a small bend for a bowed one).
    pub proximal_from_distal_intact: Isometry3<f64>,
    /// The femur frame's scale from the mesh as read (1 for the cylinder).
    pub scale: f64,
    /// Proximal (hip side) fragment.
    pub proximal: FragmentModel,
    /// Distal (knee side) fragment.
    pub distal: FragmentModel,
    /// The mean outer radius of the shaft at the fracture, m (the cylinder's radius).
    pub shaft_radius_m: f64,
    /// The fracture face's greatest distance from the proximal fragment's axis, m: the
    /// radius of the disc about the axis that holds the whole face (the real section is not
    /// round, nor centred on the fitted axis).
    pub face_extent_m: f64,
}

/// What a femur model is built from. SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct FemurSpec<'a> {
    /// The shape.
    pub shape: &'a FemurShape,
    /// Hip centre to the far end of the condyles, m (the mesh is scaled to it).
    pub length_m: f64,
    /// The cylinder's outer radius, m.
    pub outer_radius_m: f64,
    /// The medullary canal's radius, m.
    pub canal_radius_m: f64,
    /// Fracture level: fraction of the length from the proximal end.
    pub level: f64,
    /// Tilt of the fracture plane's normal from the shaft axis about the proximal x axis, rad.
    pub obliquity_rad: f64,
    /// Length of diaphysis on each side of the fracture over which the local shaft axis is
    /// fitted, m.
    pub axis_fit_length_m: f64,
}

/// A frame with z along `axis` and x along `anterior` made orthogonal to it, at `origin`.
fn frame(origin: &Point3<f64>, axis: &Vector3<f64>, anterior: &Vector3<f64>) -> Isometry3<f64> {
    let z = axis.normalize();
    let x = (anterior - z * z.dot(anterior)).normalize();
    let y = z.cross(&x);
    Isometry3::from_parts(
        Translation3::from(origin.coords),
        UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, y, z])),
    )
}

impl FemurModel {
    /// Build the femur, its frames and its fragments.
    pub fn new(spec: &FemurSpec<'_>) -> Result<Self, AnatomyError> {
        let FemurSpec {
            length_m,
            level,
            canal_radius_m,
            ..
        } = *spec;
        let (intact, scale, femur_from_proximal, femur_from_distal, origin) = match spec.shape {
            FemurShape::Cylinder => {
                let mesh = TriangleMesh::cylinder(
                    spec.outer_radius_m,
                    -level * length_m,
                    (1.0 - level) * length_m,
                    CYLINDER_FACETS,
                    2,
                );
                (
                    mesh,
                    1.0,
                    Isometry3::identity(),
                    Isometry3::identity(),
                    "the cylinder".to_string(),
                )
            }
            FemurShape::Mesh { mesh, origin } => {
                let bad = |problem: String| AnatomyError::Mesh {
                    origin: origin.clone(),
                    problem,
                };
                // OpenSim femur_r: y is up the shaft, so distal is -y; x is anterior.
                let distal = -Vector3::y();
                let (lo, hi) = mesh.extent_along(&distal);
                let native = hi - lo;
                if !(FEMUR_LENGTH_RANGE_M.0..=FEMUR_LENGTH_RANGE_M.1).contains(&native) {
                    return Err(bad(format!(
                        "it is {} long along y; a femur in metres is {} to {} m long (are its units mm, or the wrong axis up?)",
                        describe_length(native),
                        FEMUR_LENGTH_RANGE_M.0,
                        FEMUR_LENGTH_RANGE_M.1
                    )));
                }
                let scale = length_m / native;
                let scaled = mesh.scaled(scale);
                let (lo, hi) = (lo * scale, hi * scale);
                let fit = spec.axis_fit_length_m / (hi - lo);
                let axis = |from: f64, to: f64, side: &str| {
                    scaled.shaft_axis(&distal, from, to).ok_or_else(|| {
                        bad(format!(
                            "no shaft axis could be fitted on the {side} side of the fracture"
                        ))
                    })
                };
                let height = lo + level * (hi - lo);
                let on_axis = |(point, direction): (Point3<f64>, Vector3<f64>)| {
                    let s = (height - point.coords.dot(&distal)) / direction.dot(&distal);
                    (point + direction * s, direction)
                };
                let (p_origin, p_axis) = on_axis(axis((level - fit).max(0.0), level, "proximal")?);
                let (d_origin, d_axis) = on_axis(axis(level, (level + fit).min(1.0), "distal")?);
                (
                    scaled,
                    scale,
                    frame(&p_origin, &p_axis, &Vector3::x()),
                    frame(&d_origin, &d_axis, &Vector3::x()),
                    origin.clone(),
                )
            }
        };
        let proximal_from_femur = femur_from_proximal.inverse();
        let proximal_from_distal_intact = proximal_from_femur * femur_from_distal;
        let normal =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), spec.obliquity_rad) * Vector3::z();
        let in_proximal = intact.transformed(&proximal_from_femur);
        let (proximal_mesh, distal_in_proximal) = in_proximal
            .split_by_plane(&Point3::origin(), &normal)
            .map_err(|e| AnatomyError::FractureMissesBone {
                origin: origin.clone(),
                problem: e.to_string(),
            })?;
        let distal_from_proximal = proximal_from_distal_intact.inverse();
        let distal_mesh = distal_in_proximal.transformed(&distal_from_proximal);
        let shaft_radius_m = section_radius(&in_proximal);
        let face_extent_m = face_extent(&proximal_mesh, &normal);
        if canal_radius_m >= shaft_radius_m {
            return Err(AnatomyError::OutOfRange {
                field: "femur canal radius".into(),
                value: canal_radius_m,
                allowed: format!(
                    "smaller than the shaft's radius at the fracture ({:.1} mm)",
                    shaft_radius_m * 1e3
                ),
            });
        }
        let proximal = fragment(
            proximal_mesh,
            -1.0,
            &normal,
            canal_radius_m,
            spec.shape == &FemurShape::Cylinder,
        )?;
        let distal_normal = distal_from_proximal.rotation * normal;
        let distal = fragment(
            distal_mesh,
            1.0,
            &distal_normal,
            canal_radius_m,
            spec.shape == &FemurShape::Cylinder,
        )?;
        Ok(Self {
            is_mesh: !matches!(spec.shape, FemurShape::Cylinder),
            intact: Arc::new(intact),
            femur_from_proximal,
            proximal_from_distal_intact,
            scale,
            proximal,
            distal,
            shaft_radius_m,
            face_extent_m,
        })
    }
}

/// A template femur for the plan's target: a shape (the contralateral bone, already mirrored
/// into the patient's side), its scale relative to the patient's femur, and a bow added to it.
#[derive(Debug, Clone, PartialEq)]
pub struct TemplateSpec<'a> {
    /// The template's shape, in the patient's side's frame.
    pub shape: &'a FemurShape,
    /// Its length relative to the patient's femur.
    pub scale: f64,
    /// Anterior bow added: the local axes turn by this much more over the axis-fit length
    /// either side of the fracture, rad.
    pub extra_bow_rad: f64,
}

impl FemurModel {
    /// The plan's template target: the intact relation of the two local shaft axes
    /// (`proximal_from_distal`) of a template femur built like the patient's (`spec`: the same
    /// level, obliquity and axis-fit length), scaled and bowed as `template` says.
    pub fn template_relation(
        spec: &FemurSpec<'_>,
        template: &TemplateSpec<'_>,
    ) -> Result<Isometry3<f64>, AnatomyError> {
        let shape = match template.shape {
            FemurShape::Mesh { mesh, origin } if template.extra_bow_rad != 0.0 => {
                // A parabolic anterior bend about the fracture height: the slope dx/dy grows by
                // kappa per metre, so two axes fitted over `fit` either side differ by kappa fit.
                let (lo, hi) = mesh.extent_along(&-Vector3::y());
                let y_fracture = -(lo + spec.level * (hi - lo));
                let fit = spec.axis_fit_length_m / (spec.length_m * template.scale) * (hi - lo);
                let kappa = template.extra_bow_rad / fit;
                FemurShape::Mesh {
                    mesh: Arc::new(mesh.deformed(|p| {
                        Point3::new(p.x + 0.5 * kappa * (p.y - y_fracture).powi(2), p.y, p.z)
                    })),
                    origin: origin.clone(),
                }
            }
            other => other.clone(),
        };
        let model = Self::new(&FemurSpec {
            shape: &shape,
            length_m: spec.length_m * template.scale,
            outer_radius_m: spec.outer_radius_m * template.scale,
            canal_radius_m: spec.canal_radius_m * template.scale,
            ..*spec
        })?;
        Ok(model.proximal_from_distal_intact)
    }
}

fn describe_length(m: f64) -> String {
    if m < 1e-2 {
        format!("{:.3} mm", m * 1e3)
    } else {
        format!("{m:.3} m")
    }
}

/// The greatest distance from the z axis of `mesh`'s vertices on the plane through the origin
/// with `normal` (the cap that the split leaves), m.
fn face_extent(mesh: &TriangleMesh, normal: &Vector3<f64>) -> f64 {
    // The split puts the cap's vertices on the plane, moved by at most the 8 nm it shifts the
    // plane to keep vertices off it; a vertex of the mesh's own that near the plane is at the
    // face's edge anyway.
    const ON_PLANE_M: f64 = 1e-8;
    mesh.vertices
        .iter()
        .filter(|v| normal.dot(&v.coords).abs() <= ON_PLANE_M)
        .map(|v| v.coords.xy().norm())
        .fold(0.0, f64::max)
}

/// The mean radius of the mesh's outline in the plane z = 0 (its frame's fracture plane at
/// right angles to the axis): the square root of the enclosed area over pi, m.
fn section_radius(mesh: &TriangleMesh) -> f64 {
    // Each crossing triangle gives a segment of the outline, directed as the boundary of the
    // part below the plane runs (as in `split_by_plane`), so the shoelace sums consistently.
    let mut area = 0.0;
    for t in &mesh.triangles {
        let v = t.map(|i| mesh.vertices[i]);
        let below = v.map(|p| p.z < 0.0);
        let count = below.iter().filter(|b| **b).count();
        if count == 0 || count == 3 {
            continue;
        }
        let lone_below = count == 1;
        let r = (0..3).find(|&k| below[k] == lone_below).unwrap_or_default();
        let [a, b, c] = [v[r], v[(r + 1) % 3], v[(r + 2) % 3]];
        let at = |p: Point3<f64>, q: Point3<f64>| p + (q - p) * (p.z / (p.z - q.z));
        let (pab, pca) = (at(a, b), at(c, a));
        let (from, to) = if lone_below { (pab, pca) } else { (pca, pab) };
        area += 0.5 * (from.x * to.y - to.x * from.y);
    }
    (area.abs() / std::f64::consts::PI).sqrt()
}

/// A fragment from its closed mesh in its own frame: `side` is -1 for the proximal fragment
/// (it lies towards -z), +1 for the distal; `normal` is the fracture plane's normal in that
/// frame (pointing distally).
fn fragment(
    mesh: TriangleMesh,
    side: f64,
    normal: &Vector3<f64>,
    canal_radius_m: f64,
    full_canal: bool,
) -> Result<FragmentModel, AnatomyError> {
    let (lo, hi) = mesh.extent_along(&Vector3::z());
    let length_m = if side < 0.0 { -lo } else { hi };
    // The canal: a cylinder along the axis from beyond the cut (which the plane then trims)
    // into the fragment, over the diaphysis (the whole length for the parametric shaft).
    let share = if full_canal {
        1.0
    } else {
        CANAL_SHARE_OF_FRAGMENT
    };
    let beyond = 2.0 * canal_radius_m * (1.0 + normal.z.abs().recip());
    // The cylinder's canal stops a thousandth short of the far end cap, so that the two closed
    // surfaces never share a face.
    let far = side * share * length_m * if full_canal { 0.999 } else { 1.0 };
    let (z0, z1) = if side < 0.0 {
        (far, beyond)
    } else {
        (-beyond, far)
    };
    let canal = if canal_radius_m > 0.0 {
        let cylinder = TriangleMesh::cylinder(canal_radius_m, z0, z1, CYLINDER_FACETS, 2);
        let (below, above) = cylinder
            .split_by_plane(&Point3::origin(), normal)
            .map_err(|e| AnatomyError::OutOfRange {
                field: "femur canal".into(),
                value: canal_radius_m,
                allowed: format!("a canal the fracture plane cuts ({e})"),
            })?;
        if side < 0.0 { below } else { above }
    } else {
        TriangleMesh {
            vertices: Vec::new(),
            triangles: Vec::new(),
        }
    };
    let bone = MassProperties::of_mesh(&mesh, CORTICAL_DENSITY_KG_PER_M3);
    let marrow = MassProperties::of_mesh(
        &canal,
        MARROW_DENSITY_KG_PER_M3 - CORTICAL_DENSITY_KG_PER_M3,
    );
    Ok(FragmentModel {
        mesh: Arc::new(mesh),
        canal: Arc::new(canal),
        length_m,
        mass: bone.plus(&marrow),
    })
}
