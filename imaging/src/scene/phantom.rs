//! A femur phantom for the renderer: two hollow cortical fragments with plane-cut fracture ends,
//! the soft tissue of the thigh, the coin and steel half-pins, in the marker frame.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::Serialize;

use crate::geometry::view::MarkerSize;
use crate::scene::assembly::Scene;
use crate::scene::bodies::{Body, Cylinder, HalfSpace};
use crate::scene::materials::{Attenuator, Material};
use crate::scene::mesh::{MeshBody, TriangleMesh};

/// One fragment: its axis from the fracture end, and the fracture plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FragmentShape {
    /// The fracture end on the axis, marker frame, m.
    pub end_in_marker: Point3<f64>,
    /// Unit axis pointing away from the fracture, into the fragment.
    pub into_fragment: Vector3<f64>,
    /// Length, m.
    pub length_m: f64,
    /// Normal of the fracture plane, pointing out of the fragment (unit).
    pub cut_normal: Vector3<f64>,
}

/// Everything the renderer needs, in the marker frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Phantom {
    /// Proximal and distal fragments.
    pub fragments: [FragmentShape; 2],
    /// Outer radius of the shaft, m.
    pub outer_radius_m: f64,
    /// Canal radius, m.
    pub canal_radius_m: f64,
    /// The thigh as a cylinder around the anatomical axis: a point on it and its direction.
    pub thigh_axis: (Point3<f64>, Vector3<f64>),
    /// Thigh radius, m.
    pub thigh_radius_m: f64,
    /// Thigh length, m.
    pub thigh_length_m: f64,
    /// The coin (centred at the marker origin, normal along marker Z).
    pub marker: MarkerSize,
    /// Half-pins: from a point at the bone to a point outside, and the radius, m.
    pub pins: Vec<(Point3<f64>, Point3<f64>, f64)>,
    /// Closed fragment meshes to render instead of the cylinders (proximal, distal).
    #[serde(skip)]
    pub mesh: Option<[MeshFragment; 2]>,
}

/// One fragment as closed meshes (the fracture cap included) and where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshFragment {
    /// The bone's outer surface, in the fragment's frame.
    pub bone: std::sync::Arc<TriangleMesh>,
    /// The medullary canal (marrow), in the fragment's frame; may be empty.
    pub canal: std::sync::Arc<TriangleMesh>,
    /// `marker_from_fragment`.
    pub marker_from_fragment: Isometry3<f64>,
}

impl Phantom {
    /// The bodies, with attenuation net of what each displaces (bone and pins displace muscle).
    pub fn scene(&self) -> Scene {
        let mut bodies = Vec::new();
        let (tp, td) = self.thigh_axis;
        bodies.push(Body {
            name: "thigh".into(),
            shape: Cylinder {
                base: tp - td * (0.5 * self.thigh_length_m),
                axis: td,
                length: self.thigh_length_m,
                radius: self.thigh_radius_m,
                inner_radius: 0.0,
                cuts: Vec::new(),
            },
            attenuation: Attenuator::material(Material::Muscle),
            inner_attenuation: Attenuator::NONE,
        });
        let mut meshes = Vec::new();
        for (k, (name, f)) in ["proximal", "distal"]
            .iter()
            .zip(&self.fragments)
            .enumerate()
        {
            let cut = HalfSpace {
                point: f.end_in_marker,
                normal: f.cut_normal,
            };
            // The cylinder runs from a little beyond the cut so the plane does the cutting.
            let base = f.end_in_marker - f.into_fragment * (2.0 * self.outer_radius_m);
            match &self.mesh {
                None => bodies.push(Body {
                    name: format!("{name} fragment"),
                    shape: Cylinder {
                        base,
                        axis: f.into_fragment,
                        length: f.length_m + 2.0 * self.outer_radius_m,
                        radius: self.outer_radius_m,
                        inner_radius: self.canal_radius_m,
                        cuts: vec![cut],
                    },
                    attenuation: Attenuator::displacing(Material::CorticalBone, Material::Muscle),
                    inner_attenuation: Attenuator::displacing(Material::Marrow, Material::Muscle),
                }),
                Some(m) => {
                    let m = &m[k];
                    meshes.push(MeshBody {
                        name: format!("{name} fragment (mesh)"),
                        mesh: m.bone.clone(),
                        marker_from_mesh: m.marker_from_fragment,
                        cuts: Vec::new(),
                        attenuation: Attenuator::displacing(
                            Material::CorticalBone,
                            Material::Muscle,
                        ),
                    });
                    if !m.canal.triangles.is_empty() {
                        // The canal, marrow in place of bone.
                        meshes.push(MeshBody {
                            name: format!("{name} canal (mesh)"),
                            mesh: m.canal.clone(),
                            marker_from_mesh: m.marker_from_fragment,
                            cuts: Vec::new(),
                            attenuation: Attenuator::displacing(
                                Material::Marrow,
                                Material::CorticalBone,
                            ),
                        });
                    }
                }
            }
        }
        bodies.push(Body {
            name: "coin".into(),
            shape: Cylinder::coin(&self.marker),
            attenuation: Attenuator::material(Material::Cupronickel),
            inner_attenuation: Attenuator::NONE,
        });
        for (k, (a, b, r)) in self.pins.iter().enumerate() {
            let span = b - a;
            bodies.push(Body {
                name: format!("pin {k}"),
                shape: Cylinder {
                    base: *a,
                    axis: span.normalize(),
                    length: span.norm(),
                    radius: *r,
                    inner_radius: 0.0,
                    cuts: Vec::new(),
                },
                attenuation: Attenuator::displacing(Material::Steel, Material::Muscle),
                inner_attenuation: Attenuator::NONE,
            });
        }
        Scene { bodies, meshes }
    }
}
