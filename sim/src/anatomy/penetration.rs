//! Interpenetration of the two fragment meshes (parry3d's oriented triangle meshes): how deep
//! the surface of one fragment near its fracture site reaches inside the other.

use nalgebra::{Isometry3, Point3, Vector3};
use rapier3d_f64::parry::math::Vector as PVector;
use rapier3d_f64::parry::query::PointQueryWithLocation;
use rapier3d_f64::parry::shape::{TriMesh, TriMeshFlags};

use crate::anatomy::femur::{FemurModel, FragmentModel};

/// Spacing of the surface samples near the fracture site, m.
const SAMPLE_SPACING_M: f64 = 0.004;

/// One fragment for the contact test: its mesh as a parry solid, the surface samples near its
/// fracture site and their bounding box, all in the fragment's frame.
#[derive(Clone)]
struct Side {
    solid: Option<TriMesh>,
    samples: Vec<Point3<f64>>,
    lo: Point3<f64>,
    hi: Point3<f64>,
}

impl std::fmt::Debug for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Side({} samples)", self.samples.len())
    }
}

/// The two fragments' meshes, ready for [`MeshContact::penetration_m`].
#[derive(Debug, Clone, Default)]
pub struct MeshContact {
    sides: Option<[Side; 2]>,
}

fn side(fragment: &FragmentModel, reach_m: f64) -> Side {
    let mesh = &fragment.mesh;
    let mut samples = Vec::new();
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i]);
        if [a, b, c].iter().all(|p| p.z.abs() > reach_m) {
            continue;
        }
        let longest = (b - a).norm().max((c - b).norm()).max((a - c).norm());
        let n = (longest / SAMPLE_SPACING_M).ceil().max(1.0) as usize;
        for i in 0..=n {
            for j in 0..=n - i {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                let p = a + (b - a) * u + (c - a) * v;
                if p.z.abs() <= reach_m {
                    samples.push(p);
                }
            }
        }
    }
    let (mut lo, mut hi) = (
        Point3::from(Vector3::repeat(f64::INFINITY)),
        Point3::from(Vector3::repeat(f64::NEG_INFINITY)),
    );
    for p in &samples {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| PVector::new(p.x, p.y, p.z))
        .collect();
    let indices = mesh.triangles.iter().map(|t| t.map(|i| i as u32)).collect();
    Side {
        solid: TriMesh::with_flags(vertices, indices, TriMeshFlags::ORIENTED).ok(),
        samples,
        lo,
        hi,
    }
}

impl MeshContact {
    /// The contact model of a femur's two fragments, sampling each surface within `reach_m`
    /// of its fracture site (along its axis).
    pub fn new(femur: &FemurModel, reach_m: f64) -> Self {
        if !femur.is_mesh {
            return Self { sides: None };
        }
        Self {
            sides: Some([side(&femur.proximal, reach_m), side(&femur.distal, reach_m)]),
        }
    }

    /// The deepest any sample of one fragment lies inside the other, m (0 when they do not
    /// interpenetrate), for the distal fragment at `proximal_from_distal`.
    pub fn penetration_m(&self, proximal_from_distal: &Isometry3<f64>) -> f64 {
        let Some([proximal, distal]) = &self.sides else {
            return 0.0;
        };
        let distal_from_proximal = proximal_from_distal.inverse();
        depth(distal, proximal, proximal_from_distal).max(depth(
            proximal,
            distal,
            &distal_from_proximal,
        ))
    }
}

/// How deep the samples of `from` reach inside `into`, with `into_from_from` mapping `from`'s
/// frame into `into`'s.
fn depth(from: &Side, into: &Side, into_from_from: &Isometry3<f64>) -> f64 {
    let Some(solid) = &into.solid else {
        return 0.0;
    };
    let mut worst: f64 = 0.0;
    for p in &from.samples {
        let q = into_from_from * p;
        // Only samples inside the other's sampled box can be inside its near-site part.
        if q.x < into.lo.x || q.y < into.lo.y || q.z < into.lo.z {
            continue;
        }
        if q.x > into.hi.x || q.y > into.hi.y || q.z > into.hi.z {
            continue;
        }
        let (projection, _) =
            solid.project_local_point_and_get_location(PVector::new(q.x, q.y, q.z), false);
        if projection.is_inside {
            let s = projection.point;
            worst = worst.max((Vector3::new(s.x, s.y, s.z) - q.coords).norm());
        }
    }
    worst
}
