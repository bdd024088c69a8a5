//! Stage 3, estimate: detection in both views (after the intensifier's correction),
//! triangulation of the shaft axes, the fragments' poses with their axial rotation as the
//! scenario says, and what the views' uncertainty does to the alignment (`consequence`); and
//! the axes against the truth.

use imaging::image::attenuation::Attenuation;
use imaging::locate::{InputKind, MovedInput};
use imaging::{Detection, Triangulation, ViewGeometry};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use sim::scenario::{ImagingMethod, RotationReading};

use crate::error::{Error, Result, ResultExt};
use crate::pipeline::acquire::Acquired;
use crate::pipeline::consequence::{AlignmentUncertainty, FragmentFrames, alignment_uncertainty};
use crate::pipeline::prepare::Prepared;
use crate::pipeline::register;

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
    /// How the registration went (`imaging.method = "registration"`).
    pub registration: Option<RegistrationReport>,
}

/// How the registration went.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RegistrationReport {
    /// Triangles of each fragment's CT surface.
    pub triangles: [usize; 2],
    /// What the rotation about each axis was read from: `pins`, `bone`, `clinical` or
    /// `patient_position`.
    pub rotation_read_from: RotationReading,
    /// Per pyramid level, coarse to fine.
    pub levels: Vec<imaging::register::LevelReport>,
    /// How far the edge method's frames were from the registered ones: (axis angle deg,
    /// origin distance mm), proximal then distal.
    pub edges_from_registered: [[f64; 2]; 2],
    /// Per view, its C-arm angle as the coin read it and as the joint refinement with the bone
    /// leaves it, with both standard uncertainties (empty with `imaging.view_poses = "coin"`).
    pub refined_views: Vec<imaging::register::RefinedView>,
    /// Wall-clock seconds: the CT resampling, the registration's solve, the propagation of the
    /// inputs' uncertainty.
    pub seconds: RegistrationSeconds,
}

/// Wall-clock seconds of the registration's parts.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct RegistrationSeconds {
    /// Both fragments resampled as a CT.
    pub ct: f64,
    /// Both fragments registered in both views.
    pub solve: f64,
    /// Every input's uncertainty carried to the alignment.
    pub propagation: f64,
}

/// Stage 3: detect in both views, triangulate, and complete the axial rotation as the scenario
/// says.
pub fn estimate(prep: &Prepared, acq: &Acquired) -> Result<Estimated> {
    estimate_from(prep, acq, None)
}

/// Stage 3 with the registration started from `expected` (the fragments' frames, marker frame,
/// where the robot has put them: a check shot's), not from the edge method's.
pub fn estimate_from(
    prep: &Prepared,
    acq: &Acquired,
    expected: Option<&FragmentFrames>,
) -> Result<Estimated> {
    let views = crate::pipeline::intensifier::detector_views(prep, acq)?;
    let options = imaging::DetectOptions {
        axis_fit_length_mm: prep.scenario.femur.axis_fit_length_mm,
        ..imaging::DetectOptions::default()
    };
    // Both views together: a view whose fragments overlap in projection takes its fracture
    // ends' rows from the other view (`imaging::detect::both_views`).
    let found = imaging::detect::both_views::detect_both_expecting(
        [
            (&views.images[0], &views.geometries[0]),
            (&views.images[1], &views.geometries[1]),
        ],
        &options,
        expected.map(|(p, d)| [p, d].map(|f| nalgebra::Point3::from(f.translation.vector))),
    );
    let mut detections = Vec::new();
    for (k, detection) in found.into_iter().enumerate() {
        detections.push(detection.check_failed(
            if acq.intensifier.is_some() && views.calibration.is_none() {
                format!(
                    "view {} (left uncorrected for the intensifier's distortion: carm.distortion_correction = \"uncorrected\")",
                    k + 1
                )
            } else {
                format!("view {}", k + 1)
            },
        )?);
    }
    let pairs = [
        (&views.geometries[0], &detections[0]),
        (&views.geometries[1], &detections[1]),
    ];
    // Views that cannot be triangulated (too close in angle) are degenerate input.
    let triangulation = imaging::triangulate(pairs, prep.method).bad_input("triangulation")?;
    let reading = rotation_reading(prep, pairs, &triangulation);
    let edges = fragment_frames(prep, acq, pairs, &triangulation, reading)?;
    let (frames, alignment_uncertainty, registration) = match prep.scenario.imaging.method {
        ImagingMethod::Edges => (
            edges,
            consequence(prep, acq, pairs, (&edges.0, &edges.1), reading)?,
            None,
        ),
        ImagingMethod::Registration => {
            let clock = std::time::Instant::now();
            let ct = register::ct_fragments(prep)?;
            let ct_s = clock.elapsed().as_secs_f64();
            let attenuations = register::attenuations_of(&views.images, &detections);
            let reach = prep.anatomy.model.shaft_radius_m;
            let rviews = register::registration_views(
                &views.geometries,
                &attenuations,
                &[&detections[0], &detections[1]],
                reach,
            );
            let clock = std::time::Instant::now();
            // Where the bone gives the rotation about the axis, the edge frames' (the patient's
            // position) is only a guess: search it first. So too for the patient's own CT
            // meshes, whose frame says nothing of how each fragment turns in the views.
            let start = match expected {
                Some(frames) => *frames,
                None if reading == RotationReading::Bone || prep.fragment_meshes.is_some() => {
                    register::with_twist_searched(&ct, &rviews, &edges)?
                }
                None => edges,
            };
            let registered =
                register::register(&ct, &rviews, &start, prep.scenario.imaging.view_poses)?;
            let solve_s = clock.elapsed().as_secs_f64();
            let clock = std::time::Instant::now();
            let frames = registered_frames(prep, acq, &registered.frames, &edges, reading);
            let uncertainty = registered_consequence(
                prep,
                acq,
                (pairs, reading),
                &ct,
                &registered,
                &edges,
                (&attenuations, reach),
            )?;
            let propagation_s = clock.elapsed().as_secs_f64();
            let report = RegistrationReport {
                seconds: RegistrationSeconds {
                    ct: ct_s,
                    solve: solve_s,
                    propagation: propagation_s,
                },
                triangles: [0, 1].map(|k| ct.bodies[k].parts[0].0.triangles.len()),
                rotation_read_from: reading,
                levels: registered.solved.levels.clone(),
                refined_views: registered.solved.refined_views.clone(),
                edges_from_registered: [
                    pose_difference(&frames.0, &edges.0),
                    pose_difference(&frames.1, &edges.1),
                ],
            };
            (frames, uncertainty, Some(report))
        }
    };
    let (marker_from_proximal, marker_from_distal) = frames;
    Ok(Estimated {
        views,
        detections,
        triangulation,
        marker_from_proximal,
        marker_from_distal,
        alignment_uncertainty,
        registration,
    })
}

/// What the rotation about the axes is read from, now that the views are seen: with
/// `plan.rotation_from = "images"` and registration, the pins where both views pair a pin of
/// each fragment, the bone where they do not (the edge method keeps the pins, and says why it
/// cannot when they are not paired).
fn rotation_reading(
    prep: &Prepared,
    pairs: [(&ViewGeometry, &Detection); 2],
    triangulation: &Triangulation,
) -> RotationReading {
    let plan = &prep.scenario.plan;
    let reading = plan.rotation_from.reading(prep.scenario.pins.in_view);
    let paired = || {
        imaging::pin_directions(pairs, triangulation)
            .iter()
            .all(Option::is_some)
    };
    if plan.rotation_from == sim::scenario::RotationSource::Images
        && reading == RotationReading::Pins
        && prep.scenario.imaging.method == ImagingMethod::Registration
        && !paired()
    {
        RotationReading::Bone
    } else {
        reading
    }
}

/// How far one frame is from another: (axis angle, deg; origin distance, mm).
fn pose_difference(a: &Isometry3<f64>, b: &Isometry3<f64>) -> [f64; 2] {
    [
        (a.rotation * Vector3::z())
            .angle(&(b.rotation * Vector3::z()))
            .to_degrees(),
        (a.translation.vector - b.translation.vector).norm() * 1e3,
    ]
}

/// The registered frames with their rotation about the axis as the scenario says: the bone's
/// own (the registration's), or, from the edge method's frames turned onto the registered
/// axes, the pins' or the patient's position; or measured clinically.
fn registered_frames(
    prep: &Prepared,
    acq: &Acquired,
    registered: &FragmentFrames,
    edges: &FragmentFrames,
    reading: RotationReading,
) -> FragmentFrames {
    let mut frames = *registered;
    match reading {
        RotationReading::Bone => {}
        RotationReading::Pins | RotationReading::PatientPosition => {
            frames.0 = twist_like(&frames.0, &edges.0);
            frames.1 = twist_like(&frames.1, &edges.1);
        }
        RotationReading::Clinical => frames.1 = clinical_twist(prep, acq, &frames),
    }
    frames
}

/// `frame` turned about its own z so that its x lies as near `reference`'s x as it can.
fn twist_like(frame: &Isometry3<f64>, reference: &Isometry3<f64>) -> Isometry3<f64> {
    let x = frame.rotation.inverse() * (reference.rotation * Vector3::x());
    let turn = x.y.atan2(x.x);
    let mut out = *frame;
    out.rotation *= UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn);
    out
}

/// The distal frame given the true relative twist (plus the stated measurement error) against
/// the proximal one: the clinical measurement of the rotation.
fn clinical_twist(prep: &Prepared, acq: &Acquired, frames: &FragmentFrames) -> Isometry3<f64> {
    let truth = acq.marker_from_proximal.inverse() * acq.marker_from_distal;
    let estimated = frames.0.inverse() * frames.1;
    let wanted = sim::anatomy::twist_about(&truth.rotation, &Vector3::z())
        + prep.scenario.plan.rotation_error_deg.to_radians();
    let have = sim::anatomy::twist_about(&estimated.rotation, &Vector3::z());
    let mut distal = frames.1;
    distal.rotation *= UnitQuaternion::from_axis_angle(&Vector3::z_axis(), wanted - have);
    distal
}

/// What the inputs' uncertainty does to the registered alignment: each coin's pose moved in
/// turn (its view's pose with it; the fragments follow to first order, and the pins' rotation
/// with the moved detection), and the registration's own fit along each principal direction
/// of its covariance.
fn registered_consequence(
    prep: &Prepared,
    acq: &Acquired,
    (pairs, reading): ([(&ViewGeometry, &Detection); 2], RotationReading),
    ct: &register::CtFragments,
    registered: &register::Registered,
    edges: &FragmentFrames,
    (attenuations, reach): (&[Attenuation], f64),
) -> Result<AlignmentUncertainty> {
    // Registration reads the views' poses from the coins and the fragments from the bone: the
    // edge method's inputs (centrelines, fracture ends) are only its start.
    let coin = |kind: InputKind| {
        matches!(
            kind,
            InputKind::CoinAngle | InputKind::CoinPlace | InputKind::CoinDepth
        )
    };
    let moved = match imaging::locate::moved_inputs_of(pairs, &coin) {
        Ok(moved) => moved,
        Err(e) => return Ok(AlignmentUncertainty::unbounded(e.to_string())),
    };
    let geometries = [pairs[0].0.clone(), pairs[1].0.clone()];
    let mut carried = Vec::new();
    for input in moved {
        let views = register::registration_views(
            &geometries,
            attenuations,
            &[&input.detections[0], &input.detections[1]],
            reach,
        );
        let poses = registered.solved.with_views_moved(&views);
        let frames = match moved_edge_frames(prep, acq, pairs, &input, reading) {
            Ok(edges) => {
                registered_frames(prep, acq, &register::frames_of(ct, &poses), &edges, reading)
            }
            Err(e) => {
                return Ok(AlignmentUncertainty::unbounded(format!(
                    "view {}'s coin moved by its standard uncertainty: {}",
                    input.view + 1,
                    e.chain()
                )));
            }
        };
        if !frames
            .0
            .translation
            .vector
            .iter()
            .chain(frames.1.translation.vector.iter())
            .all(|v| v.is_finite())
        {
            return Ok(AlignmentUncertainty::unbounded(format!(
                "view {}'s coin moved by its standard uncertainty changes which pixels registration compares",
                input.view + 1
            )));
        }
        carried.push((input, frames));
    }
    let lever = imaging::register::SolverOptions::default().lever_m;
    for (frames, size, fragment) in register::fit_moves(ct, &registered.solved, lever) {
        // The pins fix the rotation whatever the fit does: the fit's moves keep the pins' twist.
        let frames = registered_frames(prep, acq, &frames, edges, reading);
        carried.push((
            MovedInput {
                view: 0,
                kind: InputKind::BoneRegistration,
                fragment: Some([imaging::Holder::Proximal, imaging::Holder::Distal][fragment]),
                sigma: 1e3 * size,
                detections: [pairs[0].1.clone(), pairs[1].1.clone()],
            },
            frames,
        ));
    }
    let nominal = registered_frames(prep, acq, &registered.frames, edges, reading);
    Ok(alignment_uncertainty(
        (&nominal.0, &nominal.1),
        &carried,
        &prep.proximal_from_distal_target,
        &prep.scenario.tolerance,
        [pairs[0].1.marker.theta_deg, pairs[1].1.marker.theta_deg],
    ))
}

/// Each fragment's frame in the marker frame from its triangulated axis, with its rotation
/// about the axis as the scenario says: from the pins in both views, from the patient's
/// position, or measured clinically.
fn fragment_frames(
    prep: &Prepared,
    acq: &Acquired,
    pairs: [(&ViewGeometry, &Detection); 2],
    triangulation: &Triangulation,
    reading: RotationReading,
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
    if reading == RotationReading::Pins {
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
                    "plan.rotation_from = {}: no pin of the {name} fragment is seen in both views ({} and {} seen, none in the same place along the shaft)",
                    serde_json::json!(prep.scenario.plan.rotation_from),
                    seen(0),
                    seen(1)
                ))
            })?;
            frame.rotation = imaging::fragment_frame(axis, &pin, a).rotation;
        }
    }
    if reading == RotationReading::Clinical {
        // The images do not show the rotation about the shaft.
        marker_from_distal = clinical_twist(prep, acq, &(marker_from_proximal, marker_from_distal));
    }
    Ok((marker_from_proximal, marker_from_distal))
}

/// The edge method's fragment frames with one input moved: its pair of detections
/// triangulated, the rotation about the axes as the scenario says.
fn moved_edge_frames(
    prep: &Prepared,
    acq: &Acquired,
    pairs: [(&ViewGeometry, &Detection); 2],
    input: &MovedInput,
    reading: RotationReading,
) -> Result<FragmentFrames> {
    let moved_pairs = [
        (pairs[0].0, &input.detections[0]),
        (pairs[1].0, &input.detections[1]),
    ];
    imaging::triangulate(moved_pairs, prep.method)
        .map_err(|e| Error::check_failed(e.to_string()))
        .and_then(|t| fragment_frames(prep, acq, moved_pairs, &t, reading))
}

/// What the views' uncertainty does to the alignment: every input moved in turn through the
/// triangulation and the fragments' frames (see `consequence`).
fn consequence(
    prep: &Prepared,
    acq: &Acquired,
    pairs: [(&ViewGeometry, &Detection); 2],
    nominal: (&Isometry3<f64>, &Isometry3<f64>),
    reading: RotationReading,
) -> Result<AlignmentUncertainty> {
    let moved = match imaging::locate::moved_inputs(pairs) {
        Ok(moved) => moved,
        Err(e) => return Ok(AlignmentUncertainty::unbounded(e.to_string())),
    };
    let mut carried = Vec::with_capacity(moved.len());
    for input in moved {
        match moved_edge_frames(prep, acq, pairs, &input, reading) {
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

/// Each estimated fragment frame handed to the planner against the truth: (axis direction
/// error deg, origin's distance from the true fracture end mm), proximal then distal. With the
/// edge method the frames' axes are the triangulated ones.
pub fn axis_errors(acq: &Acquired, est: &Estimated) -> [(f64, f64); 2] {
    let error = |frame: &Isometry3<f64>, truth: &Isometry3<f64>| {
        let [deg, mm] = pose_difference(frame, truth);
        (deg, mm)
    };
    [
        error(&est.marker_from_proximal, &acq.marker_from_proximal),
        error(&est.marker_from_distal, &acq.marker_from_distal),
    ]
}
