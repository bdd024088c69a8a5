//! `xray locate --fragment-mesh P.stl --fragment-mesh D.stl`: the user's own views and the
//! fragments' meshes as segmented from the patient's CT, in its patient coordinates (DICOM LPS:
//! x to the patient's left, y posterior, z superior; anywhere in it): each mesh's anatomical
//! frame fitted on it, its rotation about the axis in the views searched, both registered
//! jointly, and the correction the robot executes (the rigid motion, in the marker frame, that
//! takes the distal fragment as the views show it to its target against the proximal one).

use std::path::Path;
use std::sync::Arc;

use imaging::image::attenuation::Attenuation;
use nalgebra::{Isometry3, Vector3};
use serde_json::json;
use sim::PoseRecord;

use crate::error::{Error, Result};
use crate::pipeline::register;

/// What the meshes are and where the target comes from.
pub struct FragmentMeshes<'a> {
    /// The proximal then the distal fragment's closed surface (STL).
    pub meshes: [&'a Path; 2],
    /// Metres per unit of the STL files (1e-3 for millimetres).
    pub metres_per_unit: f64,
    /// The CT's voxel, m: a pyramid level whose pixel is coarser gets the meshes resampled.
    pub ct_voxel_m: f64,
    /// Length of diaphysis from the fracture over which each mesh's shaft axis is fitted, m.
    pub axis_fit_m: f64,
    /// The intact (contralateral) femur that fixes the target, as a scenario's
    /// `plan.template_mesh`; `None`: the default scenario's target.
    pub template: Option<&'a Path>,
    /// Registration's views' poses: refined with the fragments, or the coins' readings.
    pub view_poses: sim::scenario::ViewPoses,
}

impl FragmentMeshes<'_> {
    /// The distal fragment's frame in the proximal one's that the reduction aims for: the
    /// template's intact relation at the default scenario's fracture level.
    pub fn target(&self) -> Result<Isometry3<f64>> {
        let mut scenario = sim::scenario::Scenario::default();
        scenario.plan.template_mesh = self.template.map(|p| p.display().to_string());
        Ok(crate::pipeline::prepare(scenario, None)
            .map_err(|e| match self.template {
                Some(path) => {
                    Error::bad_input(format!("--template {}: {}", path.display(), e.chain()))
                }
                None => e,
            })?
            .proximal_from_distal_target)
    }
}

fn read_mesh(path: &Path, metres_per_unit: f64) -> Result<imaging::TriangleMesh> {
    let bytes = std::fs::read(path)
        .map_err(|e| Error::bad_input(format!("{}: cannot read the mesh: {e}", path.display())))?;
    let mesh = imaging::TriangleMesh::from_stl_closed(&bytes, &path.display().to_string())
        .map_err(|e| Error::bad_input(e.to_string()))?;
    Ok(mesh.scaled(metres_per_unit))
}

fn correction_json(marker_from_motion: &Isometry3<f64>) -> serde_json::Value {
    let r = marker_from_motion.rotation.to_rotation_matrix();
    let m = r.matrix();
    let t = marker_from_motion.translation.vector * 1e3;
    json!({
        "rotation_matrix": [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]],
        "translation_mm": [t.x, t.y, t.z],
        "angle_deg": marker_from_motion.rotation.angle().to_degrees(),
        "frame": "marker: applied to the distal fragment as the views show it (p' = R p + t)",
    })
}

/// Register the user's fragment meshes in two detected views; `edges` are the edge method's
/// frames (axes and fracture ends, marker frame), `target` the distal fragment's anatomical
/// frame in the proximal one's that the reduction aims for. Returns the JSON's `registration`
/// and `correction` parts.
pub fn register_meshes(
    views: [(
        &imaging::ViewGeometry,
        &imaging::Detection,
        &imaging::Image16,
    ); 2],
    edges: &(Isometry3<f64>, Isometry3<f64>),
    meshes: &FragmentMeshes<'_>,
    target: &Isometry3<f64>,
) -> Result<serde_json::Value> {
    let mut read = Vec::new();
    for path in meshes.meshes {
        read.push(Arc::new(read_mesh(path, meshes.metres_per_unit)?));
    }
    let ct = register::segmented_fragments(
        [&read[0], &read[1]],
        // The fracture is not described: leave out a shaft's width at each end.
        (meshes.axis_fit_m, None),
        (
            meshes.ct_voxel_m,
            views[0].0.pitch_m() / views[0].0.magnification(),
        ),
        (
            &|k| meshes.meshes[k].display().to_string(),
            "is --mesh-unit right?",
        ),
    )?;
    let attenuations: Vec<Attenuation> = views
        .iter()
        .map(|(_, d, image)| Attenuation::new(image, d.field))
        .collect();
    let geometries = [views[0].0.clone(), views[1].0.clone()];
    // Half-pins cross the shaft: mask each a shaft's half-width past the centreline.
    let reach =
        views[0].1.proximal.half_width_px * views[0].0.pitch_m() / views[0].0.magnification();
    let rviews =
        register::registration_views(&geometries, &attenuations, &[views[0].1, views[1].1], reach);
    // The CT's frame says nothing of how the fragment turns in the views: search it.
    let turned = register::with_twist_searched(&ct, &rviews, edges)?;
    let registered = register::register(&ct, &rviews, &turned, meshes.view_poses)?;
    let (proximal, distal) = registered.frames;
    let marker_from_motion = proximal * target * distal.inverse();
    let frame = |f: &Isometry3<f64>| {
        let p = f.translation.vector * 1e3;
        let z = f.rotation * Vector3::z();
        json!({ "origin_mm": [p.x, p.y, p.z], "axis": [z.x, z.y, z.z], "pose_in_marker": PoseRecord::from(f) })
    };
    Ok(json!({
        "registration": {
            "proximal": frame(&proximal),
            "distal": frame(&distal),
            "levels": registered.solved.levels,
            "covariance": registered.solved.covariance.iter().copied().collect::<Vec<f64>>(),
        },
        "target": PoseRecord::from(target),
        "correction": correction_json(&marker_from_motion),
    }))
}
