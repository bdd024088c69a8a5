//! Stage 3, estimate: detection in both views (after the intensifier's correction),
//! triangulation of the shaft axes, the fragments' poses with their axial rotation as the
//! scenario says, and what the views' uncertainty does to the alignment (`consequence`); and
//! the axes against the truth.

use imaging::{Detection, Triangulation, ViewGeometry};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use sim::scenario::RotationSource;

use crate::error::{Error, Result, ResultExt};
use crate::pipeline::acquire::Acquired;
use crate::pipeline::consequence::{AlignmentUncertainty, FragmentFrames, alignment_uncertainty};
use crate::pipeline::prepare::Prepared;

/// Stage 3's output.
pub struct Estimated {
    /// The views as detection saw them (corrected for the intensifier's distortion).
    pub views: crate::pipeline::intensifier::DetectorViews,
    /// Per view.
    pub detections: Vec<Detection>,
    /// Both axes.
    pub triangulation: Triangulation,
    /// The estimated fragment poses handed to the planner (marker frame).
    pub marker_from_proximal: Isometry3<f64>,
    /// The estimated fragment poses handed to the planner (marker frame).
    pub marker_from_distal: Isometry3<f64>,
    /// What the views' uncertainty does to the alignment the plan leaves.
    pub alignment_uncertainty: AlignmentUncertainty,
}

/// Stage 3: detect in both views, triangulate, and complete the axial rotation as the scenario
/// says.
pub fn estimate(prep: &Prepared, acq: &Acquired) -> Result<Estimated> {
    let views = crate::pipeline::intensifier::detector_views(prep, acq)?;
    let mut detections = Vec::new();
    for (k, (image, geometry)) in views.images.iter().zip(&views.geometries).enumerate() {
        detections.push(
            imaging::detect_with(
                image,
                geometry,
                &imaging::DetectOptions {
                    axis_fit_length_mm: prep.scenario.femur.axis_fit_length_mm,
                    ..imaging::DetectOptions::default()
                },
            )
            .check_failed(if acq.intensifier.is_some() && views.calibration.is_none() {
                format!(
                    "view {} (left uncorrected for the intensifier's distortion: carm.distortion_correction = \"uncorrected\")",
                    k + 1
                )
            } else {
                format!("view {}", k + 1)
            })?,
        );
    }
    let pairs = [
        (&views.geometries[0], &detections[0]),
        (&views.geometries[1], &detections[1]),
    ];
    // Views that cannot be triangulated (too close in angle) are degenerate input.
    let triangulation = imaging::triangulate(pairs, prep.method).bad_input("triangulation")?;
    let (marker_from_proximal, marker_from_distal) =
        fragment_frames(prep, acq, pairs, &triangulation)?;
    let alignment_uncertainty = consequence(
        prep,
        acq,
        pairs,
        (&marker_from_proximal, &marker_from_distal),
    )?;
    Ok(Estimated {
        views,
        detections,
        triangulation,
        marker_from_proximal,
        marker_from_distal,
        alignment_uncertainty,
    })
}

/// Each fragment's frame in the marker frame from its triangulated axis, with its rotation
/// about the axis as the scenario says: from the pins in both views, from the patient's
/// position, or measured clinically.
fn fragment_frames(
    prep: &Prepared,
    acq: &Acquired,
    pairs: [(&ViewGeometry, &Detection); 2],
    triangulation: &Triangulation,
) -> Result<FragmentFrames> {
    // Without the pins, each fragment's rotation about its axis is taken from the patient's
    // position: the proximal fragment is held by the fixed ring with its anterior side towards
    // the ring's open side (base +x), and so is the distal one before the clinical twist below.
    let anterior_in_marker = prep.base_from_marker.inverse().rotation * Vector3::x();
    let facing_anterior = |axis: &imaging::ShaftAxis| {
        let mut frame = axis.marker_from_fragment();
        let z = axis.direction.normalize();
        let x = (anterior_in_marker - z * z.dot(&anterior_in_marker)).normalize();
        frame.rotation =
            UnitQuaternion::from_matrix(&nalgebra::Matrix3::from_columns(&[x, z.cross(&x), z]));
        frame
    };
    let mut marker_from_proximal = facing_anterior(&triangulation.proximal);
    let mut marker_from_distal = facing_anterior(&triangulation.distal);
    if prep.scenario.plan.rotation_from == RotationSource::Pins {
        // Each fragment's frame from its axis and its pins' direction across it (the pins sit
        // at the same angle in each fragment's own frame).
        let [p, d] = imaging::pin_directions(pairs, triangulation);
        let a = prep.scenario.pins.direction_deg.to_radians();
        for (frame, pin, axis, holder) in [
            (
                &mut marker_from_proximal,
                p,
                &triangulation.proximal,
                imaging::Holder::Proximal,
            ),
            (
                &mut marker_from_distal,
                d,
                &triangulation.distal,
                imaging::Holder::Distal,
            ),
        ] {
            let pin = pin.ok_or_else(|| {
                let seen = |k: usize| pairs[k].1.pins.iter().filter(|q| q.holder == holder).count();
                let name = holder.name();
                Error::check_failed(format!(
                    "plan.rotation_from = \"pins\": no pin of the {name} fragment is seen in both views ({} and {} seen, none in the same place along the shaft)",
                    seen(0),
                    seen(1)
                ))
            })?;
            frame.rotation = imaging::fragment_frame(axis, &pin, a).rotation;
        }
    }
    if prep.scenario.plan.rotation_from == RotationSource::Clinical {
        // The images do not show the rotation about the shaft: take the true relative twist
        // (plus the stated measurement error) and give the distal estimate that twist relative
        // to the proximal estimate.
        let truth = acq.marker_from_proximal.inverse() * acq.marker_from_distal;
        let estimated = marker_from_proximal.inverse() * marker_from_distal;
        let wanted = sim::anatomy::twist_about(&truth.rotation, &Vector3::z())
            + prep.scenario.plan.rotation_error_deg.to_radians();
        let have = sim::anatomy::twist_about(&estimated.rotation, &Vector3::z());
        marker_from_distal.rotation *=
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), wanted - have);
    }
    Ok((marker_from_proximal, marker_from_distal))
}

/// What the views' uncertainty does to the alignment: every input moved in turn through the
/// triangulation and the fragments' frames (see `consequence`).
fn consequence(
    prep: &Prepared,
    acq: &Acquired,
    pairs: [(&ViewGeometry, &Detection); 2],
    nominal: (&Isometry3<f64>, &Isometry3<f64>),
) -> Result<AlignmentUncertainty> {
    let moved = match imaging::locate::moved_inputs(pairs) {
        Ok(moved) => moved,
        Err(e) => return Ok(AlignmentUncertainty::unbounded(e.to_string())),
    };
    let mut carried = Vec::with_capacity(moved.len());
    for input in moved {
        let moved_pairs = [
            (pairs[0].0, &input.detections[0]),
            (pairs[1].0, &input.detections[1]),
        ];
        let frames = imaging::triangulate(moved_pairs, prep.method)
            .map_err(|e| Error::check_failed(e.to_string()))
            .and_then(|t| fragment_frames(prep, acq, moved_pairs, &t));
        match frames {
            Ok(frames) => carried.push((input, frames)),
            Err(e) => {
                return Ok(AlignmentUncertainty::unbounded(format!(
                    "view {}'s input moved by its standard uncertainty: {}",
                    input.view + 1,
                    e.chain()
                )));
            }
        }
    }
    Ok(alignment_uncertainty(
        nominal,
        &carried,
        &prep.proximal_from_distal_target,
        &prep.scenario.tolerance,
        [pairs[0].1.marker.theta_deg, pairs[1].1.marker.theta_deg],
    ))
}

/// Each estimated shaft axis against the truth: (direction error deg, point distance from the
/// true fracture end mm), proximal then distal.
pub fn axis_errors(acq: &Acquired, est: &Estimated) -> [(f64, f64); 2] {
    let error = |axis: &imaging::ShaftAxis, truth: &Isometry3<f64>| {
        (
            axis.direction
                .angle(&(truth.rotation * Vector3::z()))
                .to_degrees(),
            (axis.point_in_marker.coords - truth.translation.vector).norm() * 1e3,
        )
    };
    [
        error(&est.triangulation.proximal, &acq.marker_from_proximal),
        error(&est.triangulation.distal, &acq.marker_from_distal),
    ]
}
