//! Every body of a scene as a closed triangle mesh in the marker frame, with its attenuation, and
//! STL output: what another X-ray renderer (the gVirtualXray cross-check in `tests/gvxr/`) needs
//! to render the same scene.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::error::ImagingError;
use crate::scene::assembly::Scene;
use crate::scene::bodies::Cylinder;
use crate::scene::materials::Attenuator;
use crate::scene::mesh::TriangleMesh;

/// Sides of a tessellated cylinder: the chord error is `r (1 - cos(pi / N))`, 0.7 um for the
/// 75 mm thigh, 0.1 um for the coin.
const FACETS: usize = 720;

/// One body as a mesh.
#[derive(Debug, Clone)]
pub struct SceneMesh {
    /// The body's name (as in the truth sidecar).
    pub name: String,
    /// The closed, outward-wound mesh in the marker frame, m.
    pub mesh_in_marker: TriangleMesh,
    /// What it adds over what it displaces (a canal holds marrow in place of bone).
    pub attenuation: Attenuator,
}

/// The solid cylinder of `radius` along the shape's axis, in the marker frame.
fn tessellate(shape: &Cylinder, radius: f64) -> TriangleMesh {
    let rotation =
        UnitQuaternion::rotation_between(&Vector3::z(), &shape.axis).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
    let marker_from_body = Isometry3::from_parts(Translation3::from(shape.base.coords), rotation);
    TriangleMesh::cylinder(radius, 0.0, shape.length, FACETS, 2).transformed(&marker_from_body)
}

/// Every body of `scene` as meshes: each analytic cylinder tessellated (a hollow one as its
/// outer solid and its hollow, with the hollow's attenuation over the shell's), each mesh body
/// posed in the marker frame. Cut bodies (the cylinder femur's fracture planes, cut meshes) are
/// refused: a plane cut is not a closed mesh here.
pub fn scene_meshes(scene: &Scene) -> Result<Vec<SceneMesh>, ImagingError> {
    let refuse = |name: &str| ImagingError::BadMesh {
        origin: name.to_string(),
        problem: "the body is cut by a plane (the cylinder femur's fracture); only uncut bodies \
                  can be written as meshes: use femur.shape = \"mesh\""
            .into(),
    };
    let mut out = Vec::new();
    for body in &scene.bodies {
        if !body.shape.cuts.is_empty() {
            return Err(refuse(&body.name));
        }
        out.push(SceneMesh {
            name: body.name.clone(),
            mesh_in_marker: tessellate(&body.shape, body.shape.radius),
            attenuation: body.attenuation,
        });
        if body.shape.inner_radius > 0.0 {
            out.push(SceneMesh {
                name: format!("{} hollow", body.name),
                mesh_in_marker: tessellate(&body.shape, body.shape.inner_radius),
                attenuation: body.inner_attenuation - body.attenuation,
            });
        }
    }
    for body in &scene.meshes {
        if !body.cuts.is_empty() {
            return Err(refuse(&body.name));
        }
        out.push(SceneMesh {
            name: body.name.clone(),
            mesh_in_marker: body.mesh.transformed(&body.marker_from_mesh),
            attenuation: body.attenuation,
        });
    }
    Ok(out)
}

/// A mesh as binary STL in millimetres (the unit other renderers expect).
pub fn stl_bytes_mm(mesh: &TriangleMesh) -> Result<Vec<u8>, ImagingError> {
    let to_mm = |p: &nalgebra::Point3<f64>| {
        stl_io::Vector::new([(p.x * 1e3) as f32, (p.y * 1e3) as f32, (p.z * 1e3) as f32])
    };
    let triangles: Vec<stl_io::Triangle> = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.vertices[i]);
            let n = (b - a)
                .cross(&(c - a))
                .try_normalize(0.0)
                .unwrap_or_default();
            stl_io::Triangle {
                normal: stl_io::Vector::new([n.x as f32, n.y as f32, n.z as f32]),
                vertices: [to_mm(&a), to_mm(&b), to_mm(&c)],
            }
        })
        .collect();
    let mut bytes = Vec::new();
    stl_io::write_stl(&mut bytes, triangles.iter()).map_err(|source| ImagingError::Io {
        path: "(STL in memory)".into(),
        source,
    })?;
    Ok(bytes)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::scene::bodies::Body;
    use crate::scene::materials::Material;
    use crate::scene::materials::mu;
    use nalgebra::Point3;

    #[test]
    fn a_tessellated_cylinder_has_the_cylinders_volume_and_axis() {
        let shape = Cylinder {
            base: Point3::new(0.01, 0.02, 0.03),
            axis: Vector3::new(1.0, 1.0, 0.0).normalize(),
            length: 0.1,
            radius: 0.02,
            inner_radius: 0.01,
            cuts: Vec::new(),
        };
        let scene = Scene {
            bodies: vec![Body {
                name: "shell".into(),
                shape: shape.clone(),
                attenuation: Attenuator::material(Material::CorticalBone),
                inner_attenuation: Attenuator::material(Material::Marrow),
            }],
            meshes: Vec::new(),
        };
        let meshes = scene_meshes(&scene).unwrap();
        assert_eq!(meshes.len(), 2);
        let exact = std::f64::consts::PI * 0.02f64.powi(2) * 0.1;
        // A regular N-gon's area is (N / 2) r^2 sin(2 pi / N).
        let polygon = 0.5 * FACETS as f64 * (std::f64::consts::TAU / FACETS as f64).sin()
            / std::f64::consts::PI;
        assert!((meshes[0].mesh_in_marker.volume_m3() / (exact * polygon) - 1.0).abs() < 1e-9);
        assert!(meshes[0].mesh_in_marker.is_closed());
        let (lo, hi) = meshes[0].mesh_in_marker.extent_along(&shape.axis);
        let base = shape.base.coords.dot(&shape.axis);
        assert!((lo - base).abs() < 1e-12 && (hi - base - 0.1).abs() < 1e-12);
        assert_eq!(
            meshes[1].attenuation.mu_per_m(),
            mu::MARROW - mu::CORTICAL_BONE
        );
        let stl = stl_bytes_mm(&meshes[0].mesh_in_marker).unwrap();
        let back = TriangleMesh::from_stl(&stl, "round trip").unwrap();
        let v = back.volume_m3() * 1e-9; // read as metres, written in mm
        assert!((v / meshes[0].mesh_in_marker.volume_m3() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn a_cut_body_is_refused_by_name() {
        let mut shape = Cylinder {
            base: Point3::origin(),
            axis: Vector3::z(),
            length: 0.1,
            radius: 0.02,
            inner_radius: 0.0,
            cuts: Vec::new(),
        };
        shape.cuts.push(crate::scene::bodies::HalfSpace {
            point: Point3::new(0.0, 0.0, 0.05),
            normal: Vector3::z(),
        });
        let scene = Scene {
            bodies: vec![Body {
                name: "proximal fragment".into(),
                shape,
                attenuation: Attenuator::flat(1.0),
                inner_attenuation: Attenuator::NONE,
            }],
            meshes: Vec::new(),
        };
        let message = scene_meshes(&scene).unwrap_err().to_string();
        assert!(
            message.contains("proximal fragment") && message.contains("cut"),
            "{message}"
        );
    }
}
