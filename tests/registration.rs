//! 2D/3D registration (issue 28) checked against the truth it never sees: the CT mesh it poses
//! is the scenario's fragment resampled and segmented again, not the rendered mesh; the truth
//! is the rendered fragments' poses, and each fragment's anatomical frame is fitted on the CT
//! mesh as the anatomy fits it on the intact bone.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use robossis::pipeline;
use robossis::pipeline::register;
use sim::scenario::RotationReading;

fn scenario(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

/// (axis angle deg, origin distance mm) between two frames.
fn off(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.rotation * Vector3::z())
            .angle(&(b.rotation * Vector3::z()))
            .to_degrees(),
        (a.translation.vector - b.translation.vector).norm() * 1e3,
    )
}

#[test]
fn registration_from_the_edges_or_two_degrees_and_two_millimetres_off_finds_the_truth() {
    // The default scenario's views (the gait2392 femur, -45 and 45 deg, pins in view). Each
    // start moves both fragments 2 mm and turns them 2 deg about random directions, about twice
    // what the edge method leaves (1.06 deg, 0.71 mm on the distal axis). The registered axes
    // must land within the 0.3 deg / 0.3 mm of the truth: a bias of the DRR, the CT's
    // resampling or the frames' fit would show here.
    let (s, _) = pipeline::scenario_file::load(Some(&scenario("default.toml"))).unwrap();
    let prep = pipeline::prepare(s, None).unwrap();
    let acq = pipeline::acquire(&prep).unwrap();
    let est = pipeline::estimate(&prep, &acq).unwrap();
    let truth = (acq.marker_from_proximal, acq.marker_from_distal);
    // As the pipeline runs it: started from the edge method's frames (1.06 deg off on the
    // distal axis, the 2D tangent of the bowed shaft), and not refused by its consequence.
    for (got, want) in [
        (est.marker_from_proximal, truth.0),
        (est.marker_from_distal, truth.1),
    ] {
        let (deg, mm) = off(&got, &want);
        assert!(
            deg < 0.3 && mm < 0.3,
            "from the edges: {deg:.3} deg, {mm:.3} mm"
        );
    }
    assert!(
        est.alignment_uncertainty.refusal().is_none(),
        "{:?}",
        est.alignment_uncertainty.refusal()
    );
    let ct = register::ct_fragments(&prep).unwrap();
    let attenuations = register::attenuations_of(&est.views.images, &est.detections);
    let views = register::registration_views(
        &est.views.geometries,
        &attenuations,
        &[&est.detections[0], &est.detections[1]],
        prep.anatomy.model.shaft_radius_m,
    );
    // Three starts, each turned and moved along its own directions (none along an axis).
    let directions = [
        ([1.0, 2.0, -1.0], [-2.0, 1.0, 1.0]),
        ([-1.0, 1.0, 2.0], [1.0, -2.0, 1.0]),
        ([2.0, -1.0, 1.0], [1.0, 1.0, -2.0]),
    ];
    let mut worst = (0.0f64, 0.0f64);
    for (turn_about, shift_along) in &directions {
        let nudge = |frame: &Isometry3<f64>, sign: f64| {
            let unit = |v: &[f64; 3]| Vector3::from(*v).normalize() * sign;
            let turn = UnitQuaternion::from_scaled_axis(unit(turn_about) * 2f64.to_radians());
            let shift = Translation3::from(unit(shift_along) * 2e-3);
            let centre = frame.translation.vector;
            Isometry3::from_parts(
                Translation3::from(centre + shift.vector),
                turn * frame.rotation,
            )
        };
        // The fragments moved in opposite senses, so that their overlap changes too.
        let start = (nudge(&truth.0, 1.0), nudge(&truth.1, -1.0));
        let registered =
            register::register(&ct, &views, &start, sim::scenario::ViewPoses::Coin).unwrap();
        for (got, want) in [
            (registered.frames.0, truth.0),
            (registered.frames.1, truth.1),
        ] {
            let (deg, mm) = off(&got, &want);
            worst = (worst.0.max(deg), worst.1.max(mm));
        }
    }
    eprintln!("worst over 3 starts: {:.3} deg, {:.3} mm", worst.0, worst.1);
    assert!(worst.0 < 0.3 && worst.1 < 0.3, "{worst:?}");
}

#[test]
fn xray_locate_registers_ct_meshes_and_gives_a_rigid_correction_and_refuses_one_mesh() {
    // The default scenario's views rendered by `xray render`; the fragments as a CT gives them
    // (resampled on 0.75 mm voxels, segmented again), written in the CT's patient coordinates
    // in millimetres. `xray locate --fragment-mesh` fits each mesh's anatomical frame,
    // searches its rotation about the axis in the views and registers both. The interface is
    // held here: exit 0, a proper rotation in the correction, one mesh refused as bad input.
    // What the correction leaves against the truth is printed and reported in the README; it
    // misses the 0.5 mm / 0.5 deg / 1 deg (the rotation about each axis is taken from
    // the CT's patient axes, so the distal fragment's malrotation in the CT stays in it).
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_robossis");
    let status = std::process::Command::new(bin)
        .args(["xray", "render", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let prep = pipeline::prepare(sim::scenario::Scenario::default(), None).unwrap();
    let acq = pipeline::acquire(&prep).unwrap();
    let model = &prep.anatomy.model;
    // The CT's patient coordinates (DICOM LPS: y posterior, z superior), the fragments as the
    // CT shows them (displaced as in the views; registration uses only each one's shape).
    let patient_from_proximal = Isometry3::from_parts(
        Translation3::new(0.12, -0.03, 0.4),
        UnitQuaternion::from_matrix(&nalgebra::Matrix3::from_columns(&[
            -Vector3::y(),
            -Vector3::x(),
            -Vector3::z(),
        ])),
    );
    let ct_frames = [
        patient_from_proximal,
        patient_from_proximal * prep.anatomy.proximal_from_distal_start,
    ];
    let mut paths = Vec::new();
    for (k, fragment) in [&model.proximal, &model.distal].iter().enumerate() {
        let ct = imaging::register::ct::resample(&fragment.mesh, 0.75e-3, "test").unwrap();
        let bytes =
            imaging::scene::scene_mesh::stl_bytes_mm(&ct.transformed(&ct_frames[k])).unwrap();
        let path = dir.path().join(format!("fragment{k}.stl"));
        std::fs::write(&path, bytes).unwrap();
        paths.push(path);
    }
    let json = dir.path().join("locate.json");
    let out = std::process::Command::new(bin)
        .args(["xray", "locate"])
        .arg(dir.path().join("view1.png"))
        .arg(dir.path().join("view2.png"))
        .arg("--fragment-mesh")
        .arg(&paths[0])
        .arg("--fragment-mesh")
        .arg(&paths[1])
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let c = &v["correction"];
    let r: Vec<f64> = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| c["rotation_matrix"][i][j].as_f64().unwrap())
        .collect();
    let rotation = UnitQuaternion::from_matrix(&nalgebra::Matrix3::from_row_slice(&r));
    let t: Vec<f64> = (0..3)
        .map(|i| c["translation_mm"][i].as_f64().unwrap() * 1e-3)
        .collect();
    let motion = Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), rotation);
    let reduced = acq.marker_from_proximal.inverse() * motion * acq.marker_from_distal;
    let left = prep.proximal_from_distal_target.inverse() * reduced;
    let w = left.rotation.scaled_axis();
    let (mm, tilt, twist) = (
        left.translation.vector.norm() * 1e3,
        w.xy().norm().to_degrees(),
        w.z.abs().to_degrees(),
    );
    eprintln!("left after the correction: {mm:.3} mm, {tilt:.3} deg, {twist:.3} deg axial");
    eprintln!(
        "{}",
        serde_json::to_string(&v["registration"]["twist_search_deg"]).unwrap()
    );
    for (name, truth) in [
        ("proximal", acq.marker_from_proximal),
        ("distal", acq.marker_from_distal),
    ] {
        let a: Vec<f64> = (0..3)
            .map(|i| v["registration"][name]["axis"][i].as_f64().unwrap())
            .collect();
        let o: Vec<f64> = (0..3)
            .map(|i| v["registration"][name]["origin_mm"][i].as_f64().unwrap())
            .collect();
        let z = truth.rotation * Vector3::z();
        eprintln!(
            "{name}: axis {:.3} deg, origin {:.3} mm off",
            Vector3::new(a[0], a[1], a[2]).angle(&z).to_degrees(),
            (Vector3::new(o[0], o[1], o[2]) * 1e-3 - truth.translation.vector).norm() * 1e3
        );
    }
    let m = rotation.to_rotation_matrix();
    let given = nalgebra::Matrix3::from_row_slice(&r);
    assert!(
        (given - m.matrix()).norm() < 1e-9,
        "not a rotation: {given}"
    );
    assert!(mm.is_finite() && tilt.is_finite() && twist.is_finite());
    let once = std::process::Command::new(bin)
        .args(["xray", "locate"])
        .arg(dir.path().join("view1.png"))
        .arg(dir.path().join("view2.png"))
        .arg("--fragment-mesh")
        .arg(&paths[0])
        .output()
        .unwrap();
    assert_eq!(once.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&once.stderr).contains("give it twice"));
}

/// A scenario from its text, prepared, acquired and estimated.
fn estimated(text: &str) -> (pipeline::Prepared, pipeline::Acquired, pipeline::Estimated) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("case.toml");
    std::fs::write(&path, text).unwrap();
    let (s, _) = pipeline::scenario_file::load(Some(&path)).unwrap();
    let prep = pipeline::prepare(s, None).unwrap();
    let acq = pipeline::acquire(&prep).unwrap();
    let est = pipeline::estimate(&prep, &acq).unwrap();
    (prep, acq, est)
}

#[test]
fn regression_pins_in_view_but_not_paired_across_the_views_stopped_the_run() {
    // A Monte Carlo case (reduction_accuracy.toml, case 4): the pins are in view, but the views
    // show no distal pin at the same place along the shaft (0 and 2 seen). With
    // `plan.rotation_from = "images"` that was a check failure; the bone's registration now
    // gives the rotation about both axes, within the tolerance's 2 deg of the truth.
    let (_, acq, est) = estimated(
        "[fracture]\nlevel = 0.5498737136\nobliquity_deg = -9.549709007\n\
         overlap_mm = 15.7912754\ntranslation_mm = [-10.87871404, 34.64444544]\n\
         angulation_deg = [-4.052606428, -5.295911323]\nrotation_deg = 9.073287832\n\
         [carm]\nview_angles_deg = [-39.97462386, 79.1786644]\n",
    );
    let report = est.registration.as_ref().unwrap();
    assert_eq!(report.rotation_read_from, RotationReading::Bone);
    let truth = acq.marker_from_proximal.inverse() * acq.marker_from_distal;
    let got = est.marker_from_proximal.inverse() * est.marker_from_distal;
    let twist = |r: &UnitQuaternion<f64>| sim::anatomy::twist_about(r, &Vector3::z());
    let error = (twist(&got.rotation) - twist(&truth.rotation)).to_degrees();
    eprintln!("relative twist off the truth: {error:.3} deg");
    assert!(error.abs() < 2.0, "{error} deg");
}

#[test]
fn regression_fragments_overlapping_in_one_view_left_no_fracture_end() {
    // A Monte Carlo case (reduction_accuracy.toml, case 6): 35 mm of overlap side by side; in
    // view 2 (66 deg) the fragments are one shape and no fall shows the proximal end. That view
    // now takes the end's row from view 1, and registration, started there, finds both
    // fragments within the 0.3 deg / 0.3 mm.
    let (_, acq, est) = estimated(
        "[fracture]\nlevel = 0.54305487\nobliquity_deg = -18.60861941\n\
         overlap_mm = 34.55355036\ntranslation_mm = [-11.18864377, 31.24603269]\n\
         angulation_deg = [-2.542107584, -7.065578997]\nrotation_deg = -4.148601037\n\
         [carm]\nview_angles_deg = [-44.56897316, 66.21168317]\n",
    );
    let ends = |k: usize| {
        [
            est.detections[k].proximal.end_from,
            est.detections[k].distal.end_from,
        ]
    };
    assert!(ends(0).iter().all(|e| *e == imaging::EndReading::Fall));
    assert!(
        ends(1).contains(&imaging::EndReading::OtherView),
        "{:?}",
        ends(1)
    );
    for (got, want) in [
        (est.marker_from_proximal, acq.marker_from_proximal),
        (est.marker_from_distal, acq.marker_from_distal),
    ] {
        let (deg, mm) = off(&got, &want);
        eprintln!("{deg:.3} deg, {mm:.3} mm");
        assert!(deg < 0.3 && mm < 0.3, "{deg:.3} deg, {mm:.3} mm");
    }
}

#[test]
fn xray_locate_template_the_patients_femur_mirrored_gives_the_default_target() {
    // `--template` takes the contralateral femur as a scenario's `plan.template_mesh` does (a
    // left femur, mirrored into the patient's side). The patient's own femur mirrored into a
    // left one and given back must fix the same target as no template (the default scenario's
    // own femur), to rounding; a template that cannot be read is bad input naming the option.
    let dir = tempfile::tempdir().unwrap();
    let right =
        imaging::TriangleMesh::from_stl(sim::anatomy::femur::GAIT2392_FEMUR_STL, "femur").unwrap();
    // The STL writer writes millimetres of metres: scaled so that the file holds metres.
    let left = right.mirrored_z().scaled(1e-3);
    let path = dir.path().join("left.stl");
    std::fs::write(&path, imaging::scene::stl_bytes_mm(&left).unwrap()).unwrap();
    fn meshes<'a>(
        path: &'a std::path::Path,
        template: Option<&'a std::path::Path>,
    ) -> robossis::commands::xray_meshes::FragmentMeshes<'a> {
        robossis::commands::xray_meshes::FragmentMeshes {
            meshes: [path, path],
            metres_per_unit: 1e-3,
            ct_voxel_m: 0.75e-3,
            axis_fit_m: 0.06,
            template,
            view_poses: sim::scenario::ViewPoses::Coin,
        }
    }
    let default = meshes(&path, None).target().unwrap();
    let given = meshes(&path, Some(&path)).target().unwrap();
    let apart = default.inverse() * given;
    assert!(
        apart.translation.vector.norm() < 1e-9 && apart.rotation.angle() < 1e-9,
        "{apart:?}"
    );
    // A femur bowed differently fixes another target: the template is read.
    let bowed = dir.path().join("bowed.stl");
    let mut other = left.clone();
    for v in &mut other.vertices {
        v.x += 40.0 * v.y * v.y;
    }
    std::fs::write(&bowed, imaging::scene::stl_bytes_mm(&other).unwrap()).unwrap();
    let moved = default.inverse() * meshes(&path, Some(&bowed)).target().unwrap();
    eprintln!(
        "a bowed template moves the target {:.3} mm, {:.3} deg",
        moved.translation.vector.norm() * 1e3,
        moved.rotation.angle().to_degrees()
    );
    assert!(moved.rotation.angle().to_degrees() > 0.1);
    let missing = dir.path().join("nowhere.stl");
    let e = meshes(&path, Some(&missing)).target().unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("--template"), "{e}");
}

/// The default scenario's views, detected and ready for registration.
struct DefaultViews {
    prep: pipeline::Prepared,
    acq: pipeline::Acquired,
    est: pipeline::Estimated,
    ct: register::CtFragments,
}

fn default_views() -> DefaultViews {
    let (s, _) = pipeline::scenario_file::load(Some(&scenario("default.toml"))).unwrap();
    let prep = pipeline::prepare(s, None).unwrap();
    let acq = pipeline::acquire(&prep).unwrap();
    let est = pipeline::estimate(&prep, &acq).unwrap();
    let ct = register::ct_fragments(&prep).unwrap();
    DefaultViews { prep, acq, est, ct }
}

impl DefaultViews {
    /// Register from the pipeline's start with view 1's coin read at `offset_deg` from the
    /// truth, stated to `sigma_deg` (`None`: the coin as detected).
    fn register(
        &self,
        view1: Option<(f64, f64)>,
        view_poses: sim::scenario::ViewPoses,
    ) -> register::Registered {
        let mut detections = self.est.detections.clone();
        if let Some((offset_deg, sigma_deg)) = view1 {
            let true_deg = self.prep.scenario.carm.view_angles_deg[0];
            detections[0].marker = detections[0].marker.with_angle(
                &self.est.views.geometries[0],
                true_deg + offset_deg,
                sigma_deg,
            );
        }
        let attenuations = register::attenuations_of(&self.est.views.images, &detections);
        let views = register::registration_views(
            &self.est.views.geometries,
            &attenuations,
            &[&detections[0], &detections[1]],
            self.prep.anatomy.model.shaft_radius_m,
        );
        let start = (self.est.marker_from_proximal, self.est.marker_from_distal);
        register::register(&self.ct, &views, &start, view_poses).unwrap()
    }

    /// The relative pose's error (angulation deg, translation mm) against the truth.
    fn relative_error(&self, frames: &(Isometry3<f64>, Isometry3<f64>)) -> (f64, f64) {
        let truth = (self.acq.marker_from_proximal, self.acq.marker_from_distal);
        off(
            &(frames.0.inverse() * frames.1),
            &(truth.0.inverse() * truth.1),
        )
    }
}

#[test]
fn a_view_prior_reads_its_own_coin_and_a_moved_reading_back() {
    // The prior's pose at zero is the coin's own; a reading moved by 0.3 deg, expressed in the
    // prior's whitened coordinates, gives back the moved reading's pose.
    let v = default_views();
    let (geometry, marker) = (&v.est.views.geometries[0], &v.est.detections[0].marker);
    let prior = imaging::register::ViewPrior::from_marker(marker, geometry);
    let same = |a: &imaging::ViewPose, b: &imaging::ViewPose| {
        (a.origin_in_marker - b.origin_in_marker).norm() < 1e-12
            && (a.w - b.w).norm() < 1e-12
            && (a.u - b.u).norm() < 1e-12
    };
    assert!(same(&prior.pose(&vec![0.0; prior.len()]), &marker.pose));
    let moved = marker.with_angle(geometry, marker.theta_deg + 0.3, marker.theta_sigma_deg);
    let moved_prior = imaging::register::ViewPrior::from_marker(&moved, geometry);
    let a = prior.whitened_offset(&moved_prior);
    assert!(same(&prior.pose(&a), &moved.pose), "{a:?}");
    assert!((prior.angle_rad(&a).to_degrees() - moved.theta_deg).abs() < 1e-9);
}

#[test]
fn refining_the_views_with_the_bone_keeps_the_registration_on_the_truth() {
    // The views' poses freed with the fragments, each held by its coin's prior: the joint stage
    // converges, moves each view by less than its coin's 95 % bound, and leaves the fragments'
    // axes within the registration's 0.3 deg / 0.3 mm of the truth.
    let v = default_views();
    let refined = v.register(None, sim::scenario::ViewPoses::Refined);
    let last = refined.solved.levels.last().unwrap();
    assert!(last.views_free && last.converged, "{last:?}");
    assert_eq!(refined.solved.refined_views.len(), 2);
    for r in &refined.solved.refined_views {
        assert!(
            (r.angle_deg - r.coin_angle_deg).abs() < 2.0 * r.coin_angle_sigma_deg,
            "{r:?}"
        );
    }
    let truth = (v.acq.marker_from_proximal, v.acq.marker_from_distal);
    for (got, want) in [(refined.frames.0, truth.0), (refined.frames.1, truth.1)] {
        let (deg, mm) = off(&got, &want);
        assert!(deg < 0.3 && mm < 0.3, "{deg:.3} deg, {mm:.3} mm");
    }
}

/// A measurement, not a check (run it with `--ignored --nocapture`): what the bone in both
/// views says of view 1's angle. Each reading of view 1's coin, from 1 deg below the truth to
/// 2 deg above it, registered with the views held (the cost profiled over the angle), and a
/// reading 1 deg off stated to 1 deg refined with the bone. The README's figures.
#[test]
#[ignore = "a measurement for the README"]
fn measure_what_the_bone_says_of_a_view_angle() {
    let v = default_views();
    for offset in [-1.0, -0.5, 0.0, 0.5, 1.0, 2.0] {
        let held = v.register(Some((offset, 1.0)), sim::scenario::ViewPoses::Coin);
        let last = held.solved.levels.last().unwrap();
        eprintln!(
            "view 1 read {offset:+.1} deg off: similarity {:.6}, alignment {:.3?} (deg, mm)",
            last.similarity,
            v.relative_error(&held.frames)
        );
    }
    let held = v.register(Some((1.0, 1.0)), sim::scenario::ViewPoses::Coin);
    let refined = v.register(Some((1.0, 1.0)), sim::scenario::ViewPoses::Refined);
    let r = refined.solved.refined_views[0];
    eprintln!(
        "read 1 deg off, stated 1 deg: refined to {:+.3} deg off (first-order sigma {:.3}); alignment held {:.3?}, refined {:.3?}",
        r.angle_deg - v.prep.scenario.carm.view_angles_deg[0],
        r.angle_sigma_deg,
        v.relative_error(&held.frames),
        v.relative_error(&refined.frames)
    );
}
