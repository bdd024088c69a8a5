//! Stage 3, estimate by registration: each fragment's mesh as the patient's CT gives it (the
//! scenario's fragment resampled on `imaging.ct_voxel_mm` voxels and segmented again), its
//! anatomical frame defined on that CT mesh as the anatomy defines it, and both posed jointly
//! against both views from the edge method's frames; and what each input's uncertainty (the
//! coins' poses, the registration's own fit) does to the fragments' frames.

use std::sync::Arc;

use imaging::register::{RegistrationView, RigidBody, Solved, SolverOptions};
use imaging::{Detection, ViewGeometry};
use nalgebra::{Isometry3, Matrix3, SMatrix, Translation3, UnitQuaternion, Vector3};

use crate::error::{Error, Result};
use crate::pipeline::consequence::FragmentFrames;
use crate::pipeline::prepare::Prepared;

/// Pixels kept clear around the coin and each pin, beyond their own extent (the detector's blur
/// and the fits' uncertainty spread them by a pixel or two).
const MASK_MARGIN_PX: f64 = 3.0;

/// The fragments as the CT gives them.
pub struct CtFragments {
    /// Proximal then distal: bone (cortical over muscle) and canal (marrow over bone), in the
    /// CT frame, at the CT's voxel.
    pub bodies: [RigidBody; 2],
    /// The same for each level of the registration's pyramid: the CT's surfaces resampled on
    /// voxels of half the level's pixel at the isocentre where that is coarser than the CT.
    pub by_level: Vec<[RigidBody; 2]>,
    /// Each fragment's anatomical frame in its CT frame.
    pub ct_from_fragment: [Isometry3<f64>; 2],
}

/// A frame with z along `axis` and x along `anterior` made orthogonal to it, at `origin`.
fn frame(origin: &Vector3<f64>, axis: &Vector3<f64>, anterior: &Vector3<f64>) -> Isometry3<f64> {
    let z = axis.normalize();
    let x = (anterior - z * z.dot(anterior)).normalize();
    Isometry3::from_parts(
        Translation3::from(*origin),
        UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, z.cross(&x), z])),
    )
}

/// Both fragments resampled as a CT would give them, each with its anatomical frame fitted on
/// the CT mesh: the shaft axis through the outline centroids over `femur.axis_fit_length_mm`
/// from the fracture (clear of the fracture face's own extent), its origin where it meets the
/// fracture level, x towards the CT's anterior.
pub fn ct_fragments(prep: &Prepared) -> Result<CtFragments> {
    let s = &prep.scenario;
    let c = &s.carm;
    let pixel = 1e-3 * c.pixel_pitch_mm * c.source_to_isocenter_mm / c.source_to_detector_mm;
    if let Some(meshes) = &prep.fragment_meshes {
        // The fit leaves out the fracture face as the scenario describes it, as the
        // anatomy's own frames do (below).
        let face = prep.anatomy.face_reach_m() + 1e-3 * s.imaging.ct_voxel_mm;
        let named = |k: usize| {
            format!(
                "acquisition.fragment_meshes[{k}] = \"{}\"",
                s.acquisition.fragment_meshes[k]
            )
        };
        return segmented_fragments(
            [&meshes[0], &meshes[1]],
            (1e-3 * s.femur.axis_fit_length_mm, Some(face)),
            (1e-3 * s.imaging.ct_voxel_mm, pixel),
            (&named, "the meshes are read in mm"),
        );
    }
    let voxel = 1e-3 * s.imaging.ct_voxel_mm;
    let model = &prep.anatomy.model;
    let fit = 1e-3 * s.femur.axis_fit_length_mm;
    // The fracture face spans this far along the axis either side of the fracture level.
    let face = prep.anatomy.face_reach_m() + voxel;
    let bone_weight =
        imaging::Attenuator::displacing(imaging::Material::CorticalBone, imaging::Material::Muscle)
            .mu_per_m();
    let canal_weight =
        imaging::Attenuator::displacing(imaging::Material::Marrow, imaging::Material::CorticalBone)
            .mu_per_m();
    let mut bodies = Vec::new();
    let mut frames = Vec::new();
    for (name, fragment, side) in [
        ("proximal", &model.proximal, -1.0),
        ("distal", &model.distal, 1.0),
    ] {
        let origin = format!("the {name} fragment's CT");
        let bone = imaging::register::ct::resample(&fragment.mesh, voxel, &origin)
            .map_err(|e| Error::bad_input(e.to_string()))?;
        let mut parts = Vec::new();
        if !fragment.canal.triangles.is_empty() {
            let canal = imaging::register::ct::resample(
                &fragment.canal,
                voxel,
                &format!("the {name} canal's CT"),
            )
            .map_err(|e| Error::bad_input(e.to_string()))?;
            parts.push((Arc::new(canal), canal_weight));
        }
        let along = Vector3::z();
        let (lo, hi) = bone.extent_along(&along);
        let (a, b) = if side < 0.0 {
            (-fit, -face)
        } else {
            (face, fit)
        };
        let fraction = |h: f64| ((h - lo) / (hi - lo)).clamp(0.0, 1.0);
        let (point, axis) = bone
            .shaft_axis(&along, fraction(a), fraction(b))
            .ok_or_else(|| {
                Error::bad_input(format!(
                    "{origin}: no shaft axis could be fitted near the fracture"
                ))
            })?;
        let at_level = point.coords - axis * (point.z / axis.z);
        frames.push(frame(&at_level, &axis, &Vector3::x()));
        parts.insert(0, (Arc::new(bone), bone_weight));
        bodies.push(RigidBody { parts });
    }
    let [p, d]: [RigidBody; 2] = bodies
        .try_into()
        .map_err(|_| Error::check_failed("two fragments"))?;
    let bodies = [p, d];
    let by_level = pyramid(&bodies, voxel, pixel)?;
    Ok(CtFragments {
        by_level,
        bodies,
        ct_from_fragment: [frames[0], frames[1]],
    })
}

/// The fragments as segmented from the patient's CT, proximal then distal (closed surfaces in
/// the CT's patient coordinates, DICOM LPS, m): the bone alone (a segmentation has no canal),
/// each one's anatomical frame fitted on it (`imaging::register::frame::fragment_frame`, x the
/// patient's anterior, -y), over `axis_fit_m` from its fracture end leaving out `face_m` there
/// (`None`: a shaft's width). The pyramid as [`pyramid`] makes it for `voxel_m` and the
/// detector's pixel at the isocentre `pixel_m`. A mesh that cannot be framed is bad input
/// named by `named(index)` (its field or file), with `unit_hint` on the meshes' unit.
pub fn segmented_fragments(
    meshes: [&Arc<imaging::TriangleMesh>; 2],
    (axis_fit_m, face_m): (f64, Option<f64>),
    (voxel_m, pixel_m): (f64, f64),
    (named, unit_hint): (&dyn Fn(usize) -> String, &str),
) -> Result<CtFragments> {
    let weight =
        imaging::Attenuator::displacing(imaging::Material::CorticalBone, imaging::Material::Muscle)
            .mu_per_m();
    // DICOM patient coordinates (LPS): y runs posterior.
    let anterior = -Vector3::y();
    let mut frames = Vec::new();
    for (k, (mesh, holder)) in meshes
        .iter()
        .zip([imaging::Holder::Proximal, imaging::Holder::Distal])
        .enumerate()
    {
        let frame =
            imaging::register::frame::fragment_frame(mesh, holder, (axis_fit_m, face_m), &anterior)
            .ok_or_else(|| {
                Error::bad_input(format!(
                    "{}: no shaft axis found: the {} fragment's mesh needs a long axis at least twice the axis-fit length, {:.0} mm ({unit_hint})",
                    named(k),
                    holder.name(),
                    2e3 * axis_fit_m
                ))
            })?;
        frames.push(frame);
    }
    let bodies = meshes.map(|mesh| RigidBody {
        parts: vec![(Arc::clone(mesh), weight)],
    });
    let by_level = pyramid(&bodies, voxel_m, pixel_m)?;
    Ok(CtFragments {
        by_level,
        bodies,
        ct_from_fragment: [frames[0], frames[1]],
    })
}

/// The bodies for each level of the registration's pyramid (`SolverOptions::default()`):
/// resampled on voxels of half the level's pixel at the isocentre (`pixel_m` is the detector's
/// pixel there) where that is coarser than the CT's `voxel_m`, else as they are. Vertices half
/// a pixel apart hold everything the level's pixels can show (Nyquist).
pub fn pyramid(bodies: &[RigidBody; 2], voxel_m: f64, pixel_m: f64) -> Result<Vec<[RigidBody; 2]>> {
    let mut out = Vec::new();
    for &factor in &SolverOptions::default().levels {
        let level_voxel = 0.5 * pixel_m * f64::from(factor);
        if level_voxel <= voxel_m {
            out.push(bodies.clone());
            continue;
        }
        let coarser = |body: &RigidBody| -> Result<RigidBody> {
            let mut parts = Vec::new();
            for (mesh, weight) in &body.parts {
                let mesh = imaging::register::ct::resample(mesh, level_voxel, "a CT surface")
                    .map_err(|e| Error::bad_input(e.to_string()))?;
                parts.push((Arc::new(mesh), *weight));
            }
            Ok(RigidBody { parts })
        };
        out.push([coarser(&bodies[0])?, coarser(&bodies[1])?]);
    }
    Ok(out)
}

/// Each view's attenuation image `-ln(I / I0)` inside its detected field: what registration
/// compares its DRRs with.
pub fn attenuations_of(
    images: &[imaging::Image16],
    detections: &[imaging::Detection],
) -> Vec<imaging::image::attenuation::Attenuation> {
    images
        .iter()
        .zip(detections)
        .map(|(image, d)| imaging::image::attenuation::Attenuation::new(image, d.field))
        .collect()
}

/// Registration's views from the detector views and their detections (the coin's pose gives
/// each view's pose, and its fit's covariance the prior that the joint refinement holds it
/// to); a pin is masked from its free end to `reach_m` past the shaft's
/// centreline (a half-pin crosses the far cortex: the shaft's radius).
pub fn registration_views<'a>(
    geometries: &'a [ViewGeometry],
    attenuations: &'a [imaging::image::attenuation::Attenuation],
    detections: &[&Detection],
    reach_m: f64,
) -> Vec<RegistrationView<'a>> {
    geometries
        .iter()
        .zip(attenuations)
        .zip(detections)
        .map(|((geometry, attenuation), d)| {
            let through = reach_m * geometry.magnification() / geometry.pitch_m();
            RegistrationView {
                geometry,
                pose: d.marker.pose,
                attenuation,
                masked: imaging::register::masked_from(d, MASK_MARGIN_PX, through),
                prior: Some(imaging::register::ViewPrior::from_marker(
                    &d.marker, geometry,
                )),
            }
        })
        .collect()
}

/// The registration's result, with what the propagation needs.
pub struct Registered {
    /// The solve.
    pub solved: Solved,
    /// Each fragment's anatomical frame in the marker frame.
    pub frames: FragmentFrames,
}

/// Rotations about the axis tried before the registration when nothing else gives them.
const TWIST_STEPS: usize = 24;

/// `edges` (the fragments' frames, marker frame) each turned about its own axis to where its
/// CT fragment best matches the views on the registration's finest level
/// (`imaging::register::solve::search_twist`): the start when the rotation about the axis is
/// the bone's to give (nothing in the views or the CT's frame gives it).
pub fn with_twist_searched(
    ct: &CtFragments,
    views: &[RegistrationView<'_>],
    edges: &FragmentFrames,
) -> Result<FragmentFrames> {
    let start = marker_from_ct(ct, edges);
    let axes = [edges.0, edges.1].map(|f| {
        (
            nalgebra::Point3::from(f.translation.vector),
            f.rotation * Vector3::z(),
        )
    });
    // On the finest level: the coarse one's mesh and pixels blur the bone's own asymmetry.
    let levels = SolverOptions::default().levels;
    let finest = levels.len() - 1;
    let twist = imaging::register::solve::search_twist(
        views,
        &ct.by_level[finest],
        start,
        axes,
        levels[finest],
        TWIST_STEPS,
    )
    .ok_or_else(|| Error::check_failed("registration: a view has no pixel to compare"))?;
    let turned = [0, 1].map(|b| {
        let (point, axis) = axes[b];
        let rotation =
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), twist[b]);
        let about = Translation3::from(point.coords - rotation * point.coords);
        Isometry3::from_parts(about, rotation) * [edges.0, edges.1][b]
    });
    Ok((turned[0], turned[1]))
}

/// The solver's options with the views' poses as the scenario says.
pub fn solver_options(view_poses: sim::scenario::ViewPoses) -> SolverOptions {
    SolverOptions {
        refine_views: view_poses == sim::scenario::ViewPoses::Refined,
        ..SolverOptions::default()
    }
}

/// Register both CT fragments in both views, started from the edge method's frames, the views'
/// poses refined with them or held as `view_poses` says.
pub fn register(
    ct: &CtFragments,
    views: &[RegistrationView<'_>],
    edges: &FragmentFrames,
    view_poses: sim::scenario::ViewPoses,
) -> Result<Registered> {
    let start = marker_from_ct(ct, edges);
    let centre = |k: usize| {
        imaging::register::centre_in_view(&ct.bodies[k], &start[k], views).ok_or_else(|| {
            Error::check_failed(format!(
                "registration: no part of the {} fragment is in both views",
                ["proximal", "distal"][k]
            ))
        })
    };
    let centres = [centre(0)?, centre(1)?];
    let solved = imaging::register::solve(
        views,
        &ct.by_level,
        start,
        centres,
        &solver_options(view_poses),
    )
    .ok_or_else(|| {
        Error::check_failed(
            "registration: a view has no pixel to compare (the coin and pins cover the field)",
        )
    })?;
    let frames = frames_of(ct, &solved.marker_from_body);
    Ok(Registered { solved, frames })
}

/// The CT meshes' poses that put the fragments' anatomical frames at `frames`.
fn marker_from_ct(ct: &CtFragments, frames: &FragmentFrames) -> [Isometry3<f64>; 2] {
    [
        frames.0 * ct.ct_from_fragment[0].inverse(),
        frames.1 * ct.ct_from_fragment[1].inverse(),
    ]
}

/// The fragments' anatomical frames from their CT meshes' poses.
pub fn frames_of(ct: &CtFragments, marker_from_ct: &[Isometry3<f64>; 2]) -> FragmentFrames {
    (
        marker_from_ct[0] * ct.ct_from_fragment[0],
        marker_from_ct[1] * ct.ct_from_fragment[1],
    )
}

/// The registration's own uncertainty as moves of the fragments' frames: along each principal
/// direction of its covariance by its standard uncertainty, with that move's size as a
/// displacement (m, the larger of its translation and its rotation at `lever_m`) and the
/// fragment it moves most.
pub fn fit_moves(
    ct: &CtFragments,
    solved: &Solved,
    lever_m: f64,
) -> Vec<(FragmentFrames, f64, usize)> {
    let eigen = solved.covariance.symmetric_eigen();
    let mut out = Vec::new();
    for k in 0..12 {
        let lambda = eigen.eigenvalues[k];
        if lambda.is_nan() || lambda <= 0.0 {
            continue;
        }
        let delta: SMatrix<f64, 12, 1> = eigen.eigenvectors.column(k) * lambda.sqrt();
        let size = |b: usize| {
            let r = Vector3::new(delta[6 * b], delta[6 * b + 1], delta[6 * b + 2]).norm() * lever_m;
            let t = Vector3::new(delta[6 * b + 3], delta[6 * b + 4], delta[6 * b + 5]).norm();
            r.max(t)
        };
        let (a, b) = (size(0), size(1));
        out.push((
            frames_of(ct, &solved.moved_by(&delta)),
            a.max(b),
            usize::from(b > a),
        ));
    }
    out
}
