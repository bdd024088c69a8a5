//! Digitally reconstructed radiographs of posed closed meshes at a level of a resolution
//! pyramid: a view's geometry with `factor`-times coarser pixels, and the attenuation the
//! meshes add along each of its rays (their exact chord lengths, weighted).

use std::sync::Arc;

use nalgebra::Isometry3;

use crate::geometry::view::{ViewGeometry, ViewPose};
use crate::image::attenuation::Attenuation;
use crate::scene::materials::Attenuator;
use crate::scene::mesh::{MeshBody, TriangleMesh, mesh_line_integrals};

/// A body registered as one rigid piece: closed meshes in its own (CT) frame, each with the
/// attenuation it adds per metre of chord, 1/m (a canal's is negative: marrow in place of bone).
#[derive(Debug, Clone)]
pub struct RigidBody {
    /// Its meshes and their weights, 1/m.
    pub parts: Vec<(Arc<TriangleMesh>, f64)>,
}

impl RigidBody {
    /// The body with only the triangles that could shade the views' detectors while it stays
    /// within `margin_m` of `marker_from_body`: those with a vertex projecting onto a detector
    /// grown by the margin's shadow. A ray through a detector pixel crosses only triangles whose
    /// projection covers that pixel, so the DRR on every detector pixel is unchanged; the rest
    /// of the closed surface is left out (its triangles cost a projection each and shade
    /// nothing).
    pub fn seen_in(
        &self,
        marker_from_body: &Isometry3<f64>,
        views: &[(&ViewGeometry, &ViewPose)],
        margin_m: f64,
    ) -> Self {
        let parts = self
            .parts
            .iter()
            .map(|(mesh, weight)| {
                let shown: Vec<bool> = mesh
                    .vertices
                    .iter()
                    .map(|v| {
                        let p = marker_from_body * v;
                        views.iter().any(|(g, pose)| {
                            let grow = margin_m * g.magnification() / g.pitch_m();
                            pose.project(g, &p).is_some_and(|[x, y]| {
                                x > -grow
                                    && y > -grow
                                    && x < f64::from(g.width_px) + grow
                                    && y < f64::from(g.height_px) + grow
                            })
                        })
                    })
                    .collect();
                let mut index = vec![usize::MAX; mesh.vertices.len()];
                let mut vertices = Vec::new();
                let mut triangles = Vec::new();
                for t in mesh
                    .triangles
                    .iter()
                    .filter(|t| t.iter().any(|&i| shown[i]))
                {
                    triangles.push(t.map(|i| {
                        if index[i] == usize::MAX {
                            index[i] = vertices.len();
                            vertices.push(mesh.vertices[i]);
                        }
                        index[i]
                    }));
                }
                (
                    Arc::new(TriangleMesh {
                        vertices,
                        triangles,
                    }),
                    *weight,
                )
            })
            .collect();
        Self { parts }
    }
}

/// `geometry` with pixels `factor` times larger (the detector's extent and principal point
/// kept; a partial last block dropped).
pub fn coarse_geometry(geometry: &ViewGeometry, factor: u32) -> ViewGeometry {
    let f = f64::from(factor.max(1));
    ViewGeometry {
        pixel_pitch_mm: geometry.pixel_pitch_mm * f,
        width_px: geometry.width_px / factor.max(1),
        height_px: geometry.height_px / factor.max(1),
        principal_point_px: geometry.principal_point_px.map(|p| p / f),
        ..geometry.clone()
    }
}

/// The observed attenuation `-ln(I / I0)` at a pyramid level: block means over `factor` x
/// `factor` pixels (row-major, `width_px / factor` per row).
pub fn observed(attenuation: &Attenuation, factor: u32) -> Vec<f64> {
    let (_, _, values) = attenuation.downsample(factor.max(1) as usize);
    values.into_iter().map(f64::from).collect()
}

/// The attenuation `body` adds over each pixel of the coarse view (the mean over a 2 x 2 grid
/// of rays), posed at `marker_from_body`.
pub fn drr(
    body: &RigidBody,
    marker_from_body: &Isometry3<f64>,
    geometry: &ViewGeometry,
    pose: &ViewPose,
) -> Vec<f64> {
    let bodies: Vec<MeshBody> = body
        .parts
        .iter()
        .map(|(mesh, _)| MeshBody {
            name: String::new(),
            mesh: mesh.clone(),
            marker_from_mesh: *marker_from_body,
            cuts: Vec::new(),
            attenuation: Attenuator::NONE,
        })
        .collect();
    let weights: Vec<f64> = body.parts.iter().map(|(_, w)| *w).collect();
    // Two rays per pixel along each axis, averaged: the block means of the observed image are
    // box-filtered too, and a silhouette falls across a coarse pixel.
    let n = SAMPLES as usize;
    let fine = mesh_line_integrals(&bodies, &weights, geometry, pose, SAMPLES);
    let (w, h) = (geometry.width_px as usize, geometry.height_px as usize);
    let mut out = vec![0.0; w * h];
    for (k, value) in out.iter_mut().enumerate() {
        let (i, j) = (k % w, k / w);
        let mut sum = 0.0;
        for dy in 0..n {
            let row = (j * n + dy) * w * n;
            for dx in 0..n {
                sum += fine[row + i * n + dx];
            }
        }
        *value = sum / (n * n) as f64;
    }
    out
}

/// Rays per coarse pixel along each axis.
const SAMPLES: u32 = 2;

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::geometry::view::Projection;
    use nalgebra::{Point3, Translation3, UnitQuaternion};

    fn geometry() -> ViewGeometry {
        ViewGeometry {
            width_px: 256,
            height_px: 256,
            principal_point_px: [128.0, 128.0],
            ..ViewGeometry::example(Projection::Perspective)
        }
    }

    #[test]
    fn a_coarse_view_keeps_the_detector_and_its_rays() {
        // The coarse pixel (i, j) covers fine pixels factor*i .. factor*(i+1): its centre's ray
        // is the fine ray through the block's centre.
        let fine = geometry();
        let coarse = coarse_geometry(&fine, 4);
        let pose = ViewPose::from_angle(&fine, &Point3::origin(), 0.3);
        let (_, d_coarse) = pose.ray(&coarse, 10.5, 20.5);
        let (_, d_fine) = pose.ray(&fine, 42.0, 82.0);
        assert!((d_coarse - d_fine).norm() < 1e-12);
    }

    #[test]
    fn the_drr_of_a_slab_is_its_chord_times_its_weight() {
        // A 20 mm cube at the isocentre seen face-on in parallel projection: every ray through
        // it crosses 20 mm, so the DRR is 0.02 w inside its shadow and 0 outside.
        let mut g = geometry();
        g.projection = Projection::Parallel;
        let coarse = coarse_geometry(&g, 2);
        let body = RigidBody {
            parts: vec![(Arc::new(TriangleMesh::cuboid([0.02, 0.02, 0.02])), 50.0)],
        };
        let pose = ViewPose::from_angle(&coarse, &Point3::origin(), 0.0);
        let posed = Isometry3::from_parts(Translation3::identity(), UnitQuaternion::identity());
        let values = drr(&body, &posed, &coarse, &pose);
        let w = coarse.width_px as usize;
        // Coarse pixels are 0.6 mm: pixel 64 is centred on the axis, well inside.
        assert!((values[64 * w + 64] - 1.0).abs() < 1e-9);
        assert!(values[64 * w + 5].abs() < 1e-12);
    }
}
