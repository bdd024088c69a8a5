//! Stage 3, estimate: detection in both views (after the intensifier's correction),
//! triangulation of the shaft axes, and the fragments' poses with their axial rotation as the
//! scenario says; and the axes against the truth.

use imaging::{Detection, Triangulation};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use sim::scenario::RotationSource;

use crate::error::{Error, Result, ResultExt};
use crate::pipeline::acquire::Acquired;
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
    let triangulation = imaging::triangulate(
        [
            (&views.geometries[0], &detections[0]),
            (&views.geometries[1], &detections[1]),
        ],
        prep.method,
    )
    // Views that cannot be triangulated (too close in angle) are degenerate input.
    .bad_input("triangulation")?;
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
        let pairs = [
            (&views.geometries[0], &detections[0]),
            (&views.geometries[1], &detections[1]),
        ];
        let [p, d] = imaging::pin_directions(pairs, &triangulation);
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
                let seen = |k: usize| detections[k].pins.iter().filter(|q| q.holder == holder).count();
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
    Ok(Estimated {
        views,
        detections,
        triangulation,
        marker_from_proximal,
        marker_from_distal,
    })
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
