//! `[acquisition] source = "files"`: a scenario's two views read from files, through the whole
//! chain. The views `xray render` writes, run back in as files, give the synthetic run's report
//! to the last digit, and `export trajectory` the synthetic setpoints; a pair whose coin is refused
//! is refused as such; a missing file, or one view, is bad input naming the field. (A DICOM pair
//! through `run`: tests/python/test_dicom.py, whose writer is pydicom.)
//!
//! `[acquisition] fragment_meshes`: the registration reads the patient's fragments as segmented
//! from a CT (closed STL surfaces in mm, DICOM patient coordinates) in place of the scenario's
//! fragments. The segmentation here is the scenario's fragments resampled on the CT's voxel (so
//! not the mesh the views were rendered from: no canal, a voxel's steps), each posed anywhere in
//! an LPS frame and the distal one turned and moved as a fracture CT would hold it; the run must
//! reach the scenario's tolerance from them. Bad input names the field.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

fn robossis() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robossis"))
}

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

/// `robossis run SCENARIO --quiet` with its report `<stem>.json` and recording in `dir`.
fn run(scenario: &Path, dir: &Path, stem: &str) -> Output {
    robossis()
        .arg("run")
        .arg(scenario)
        .args(["--quiet", "--report"])
        .arg(dir.join(format!("{stem}.json")))
        .arg("--rrd")
        .arg(dir.join(format!("{stem}.rrd")))
        .output()
        .unwrap()
}

/// Run `command`, which must succeed (else its standard error is the failure).
fn succeeded(command: &mut Command) {
    let out = command.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `xray render SCENARIO --out DIR`: its two views, `view1.png` and `view2.png`, in `dir`.
fn render_views(scenario: &Path, dir: &Path) {
    succeeded(
        robossis()
            .args(["xray", "render"])
            .arg(scenario)
            .arg("--out")
            .arg(dir),
    );
}

/// `scenario`'s text with its views taken from `view1.png` and `view2.png` beside it.
fn from_files(scenario: &Path, dir: &Path) -> PathBuf {
    render_views(scenario, dir);
    let text = std::fs::read_to_string(scenario).unwrap();
    let path = dir.join("files.toml");
    std::fs::write(
        &path,
        text + "\n[acquisition]\nsource = \"files\"\nviews = [\"view1.png\", \"view2.png\"]\n",
    )
    .unwrap();
    path
}

/// The report without what differs between two runs of the same work: the wall-clock times, the
/// scenario's own name and text.
fn comparable(dir: &Path, stem: &str) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join(format!("{stem}.json"))).unwrap()).unwrap();
    let o = v.as_object_mut().unwrap();
    // And the check shots: the twin takes them from its own render; views read from files
    // have none (checked below).
    for key in [
        "timings_s",
        "scenario",
        "scenario_name",
        "check_shots",
        "check_shots_skipped",
        "exposures",
        "reduction_confirmed",
        "final_error_before_corrections",
    ] {
        o.remove(key);
    }
    if let Some(seconds) = v.pointer_mut("/imaging/registration/seconds") {
        *seconds = serde_json::Value::Null;
    }
    v
}

#[test]
fn the_rendered_views_run_back_in_as_files_give_the_same_report_to_the_last_digit() {
    let dir = tempfile::tempdir().unwrap();
    let files = from_files(&shipped("default.toml"), dir.path());
    let synthetic = run(&shipped("default.toml"), dir.path(), "synthetic");
    let read = run(&files, dir.path(), "files");
    assert_eq!(synthetic.status.code(), Some(0));
    assert_eq!(
        read.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&read.stderr)
    );
    assert_eq!(
        comparable(dir.path(), "synthetic"),
        comparable(dir.path(), "files")
    );
}

#[test]
fn the_trajectory_of_a_plan_from_files_is_the_synthetic_one() {
    // `export trajectory` plans as `run` does, imaging included: from the files it gives the
    // joint setpoints of the plan made from them.
    let dir = tempfile::tempdir().unwrap();
    let files = from_files(&shipped("default.toml"), dir.path());
    let export = |scenario: &Path, name: &str| {
        let path = dir.path().join(name);
        succeeded(
            robossis()
                .args(["export", "trajectory"])
                .arg(scenario)
                .arg("--out")
                .arg(&path),
        );
        std::fs::read(path).unwrap()
    };
    let synthetic = export(&shipped("default.toml"), "synthetic.csv");
    assert!(synthetic.len() > 100_000, "a setpoint row per twin step");
    assert_eq!(export(&files, "files.csv"), synthetic);
}

#[test]
fn regression_check_shots_read_the_first_pair_again_from_files_and_corrected_a_done_reduction() {
    // From files the twin cannot take check views: reading the same files again showed the
    // fracture as it was, and two corrections turned a reduction 0.43 deg off to 20.9 deg off.
    let dir = tempfile::tempdir().unwrap();
    let files = from_files(&shipped("default.toml"), dir.path());
    let read = run(&files, dir.path(), "files");
    assert_eq!(read.status.code(), Some(0));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("files.json")).unwrap()).unwrap();
    assert!(r.get("check_shots").is_none(), "{}", r["check_shots"]);
    assert!(
        r["check_shots_skipped"]
            .as_str()
            .unwrap()
            .contains("read from files"),
        "{r}"
    );
}

#[test]
fn a_pair_whose_coin_is_refused_is_refused_from_files_too() {
    // The intensifier's distortion left in the views (the files are read as they are: no grid
    // shot comes with them): the coin's outline is bent off an ellipse in view 1.
    let dir = tempfile::tempdir().unwrap();
    let files = from_files(&shipped("intensifier_uncorrected.toml"), dir.path());
    let out = run(&files, dir.path(), "files");
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("view 1") && stderr.contains("coin"),
        "{stderr}"
    );
}

#[test]
fn a_missing_view_or_a_single_one_is_bad_input_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    for (views, expected) in [
        (
            "[\"nowhere1.png\", \"nowhere2.png\"]",
            "acquisition.views[0] = \"nowhere1.png\"",
        ),
        ("[\"view1.png\"]", "needs exactly two"),
    ] {
        let path = dir.path().join("bad.toml");
        std::fs::write(
            &path,
            format!("[acquisition]\nsource = \"files\"\nviews = {views}\n"),
        )
        .unwrap();
        let out = run(&path, dir.path(), "bad");
        assert_eq!(out.status.code(), Some(2));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(expected), "{stderr}");
    }
    let path = dir.path().join("render.toml");
    std::fs::write(&path, "[acquisition]\nviews = [\"a.png\", \"b.png\"]\n").unwrap();
    let out = run(&path, dir.path(), "render");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("source = \"files\""));
}

/// The default scenario's fragments as a CT segmentation of them: resampled on the scenario's
/// CT voxel, in LPS patient coordinates (the model's anterior x to -y, its distal z to -z,
/// inferior), the distal fragment turned 6 deg about the CT's left-right axis (through the CT's
/// origin, so also moved) and 8 mm left and 15 mm down. Returns the STL files' names in `dir`
/// and their triangle counts.
fn segmented(dir: &Path) -> ([String; 2], [usize; 2]) {
    let (scenario, _) =
        robossis::pipeline::scenario_file::load(Some(&shipped("default.toml"))).unwrap();
    let voxel_m = 1e-3 * scenario.imaging.ct_voxel_mm;
    let prep = robossis::pipeline::prepare(scenario, Some(&shipped(""))).unwrap();
    let model = &prep.anatomy.model;
    let lps_from_model = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        -Vector3::y(),
        -Vector3::x(),
        -Vector3::z(),
    ]));
    let proximal = Isometry3::from_parts(
        Translation3::new(0.12, -0.08, 0.90),
        UnitQuaternion::from_rotation_matrix(&lps_from_model),
    );
    let distal = Isometry3::from_parts(
        Translation3::new(0.008, 0.0, -0.015),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 6f64.to_radians()),
    ) * proximal;
    let mut names = Vec::new();
    let mut triangles = Vec::new();
    for (name, fragment, lps_from_fragment) in [
        ("proximal.stl", &model.proximal, proximal),
        ("distal.stl", &model.distal, distal),
    ] {
        let ct = imaging::register::ct::resample(&fragment.mesh, voxel_m, name).unwrap();
        let posed = ct.transformed(&lps_from_fragment);
        std::fs::write(
            dir.join(name),
            imaging::scene::stl_bytes_mm(&posed).unwrap(),
        )
        .unwrap();
        names.push(name.to_string());
        triangles.push(posed.triangles.len());
    }
    (
        [names[0].clone(), names[1].clone()],
        [triangles[0], triangles[1]],
    )
}

/// The default scenario with `[acquisition]` lines appended, written as `dir/seg.toml`.
fn scenario_with(dir: &Path, acquisition: &str) -> PathBuf {
    let text = std::fs::read_to_string(shipped("default.toml")).unwrap();
    let path = dir.join("seg.toml");
    std::fs::write(&path, format!("{text}\n[acquisition]\n{acquisition}\n")).unwrap();
    path
}

#[test]
fn the_users_views_and_segmented_fragments_reach_the_tolerance() {
    let dir = tempfile::tempdir().unwrap();
    let (names, triangles) = segmented(dir.path());
    // The user's own two views (here the default's renders) with the CT's meshes.
    succeeded(
        robossis()
            .args(["xray", "render"])
            .arg(shipped("default.toml"))
            .arg("--out")
            .arg(dir.path()),
    );
    let scenario = scenario_with(
        dir.path(),
        &format!(
            "source = \"files\"\nviews = [\"view1.png\", \"view2.png\"]\nfragment_meshes = [\"{}\", \"{}\"]",
            names[0], names[1]
        ),
    );
    let out = run(&scenario, dir.path(), "r");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("r.json")).unwrap()).unwrap();
    // The registration posed the segmented meshes, not the scenario's fragments.
    let used = &r["imaging"]["registration"]["triangles"];
    assert_eq!(used, &serde_json::json!(triangles), "{used}");
    // Each axis where the truth has it, and the reduction within the scenario's tolerance.
    eprintln!(
        "segmented meshes: axes {} / {}; final error {}",
        r["imaging"]["proximal_axis_error"], r["imaging"]["distal_axis_error"], r["final_error"]
    );
    for side in ["proximal_axis_error", "distal_axis_error"] {
        let e = &r["imaging"][side];
        assert!(e["direction_deg"].as_f64().unwrap() < 0.5, "{side} {e}");
        assert!(e["point_mm"].as_f64().unwrap() < 0.5, "{side} {e}");
    }
    assert_eq!(r["within_tolerance"], true, "{}", r["final_error"]);
}

#[test]
fn fragment_meshes_that_cannot_be_read_are_bad_input_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let (names, _) = segmented(dir.path());
    // A cube: no long axis.
    std::fs::write(
        dir.path().join("cube.stl"),
        imaging::scene::stl_bytes_mm(&imaging::TriangleMesh::cuboid([0.02, 0.02, 0.02])).unwrap(),
    )
    .unwrap();
    for (acquisition, expected) in [
        (
            format!("fragment_meshes = [\"{}\"]", names[0]),
            "give two, [PROXIMAL, DISTAL]",
        ),
        (
            format!("fragment_meshes = [\"{}\", \"nowhere.stl\"]", names[0]),
            "acquisition.fragment_meshes[1] = \"nowhere.stl\": cannot read",
        ),
        (
            format!("fragment_meshes = [\"cube.stl\", \"{}\"]", names[1]),
            "acquisition.fragment_meshes[0] = \"cube.stl\": no shaft axis found",
        ),
    ] {
        let out = run(&scenario_with(dir.path(), &acquisition), dir.path(), "r");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{acquisition}: {stderr}");
        assert!(stderr.contains(expected), "{acquisition}: {stderr}");
    }
    let edges = dir.path().join("edges.toml");
    std::fs::write(
        &edges,
        format!(
            "[imaging]\nmethod = \"edges\"\n[acquisition]\nfragment_meshes = [\"{}\", \"{}\"]\n",
            names[0], names[1]
        ),
    )
    .unwrap();
    let out = run(&edges, dir.path(), "r");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("read by the registration"));
}

/// `femur.size_from = "views"`: views of the template femur scaled by 1.1 (at -45 and 45 deg)
/// and by 0.9 (AP and 80 deg; length and canal: the rendered femur is the truth), read back with
/// the template at its own 450 mm.
/// The sized femur must have the rendered one's length, and with it the twin's masses and
/// muscle paths; the plan from it must reach the tolerance against the rendered femur's truth.
/// (A femur that is not the template scaled, its canal the template's: README, "Sizing the
/// femur to the views".)
#[test]
fn the_template_femur_is_sized_to_views_of_a_larger_and_a_smaller_femur() {
    use robossis::pipeline;
    // The larger femur in the default's views at -45 and 45 deg; the smaller one seen AP and at
    // 80 deg (the C-arm's reach either side of the usual pair).
    for (scale, base) in [
        (
            1.1,
            std::fs::read_to_string(shipped("default.toml")).unwrap(),
        ),
        (
            0.9,
            std::fs::read_to_string(shipped("ap_view.toml"))
                .unwrap()
                .replace(
                    "view_angles_deg = [0.0, 70.0]",
                    "view_angles_deg = [0.0, 80.0]",
                ),
        ),
    ] {
        assert!(scale > 1.0 || base.contains("view_angles_deg = [0.0, 80.0]"));
        let dir = tempfile::tempdir().unwrap();
        let truth_path = dir.path().join("truth.toml");
        std::fs::write(
            &truth_path,
            format!(
                "{base}\n[femur]\nlength_mm = {}\ncanal_diameter_mm = {}\n",
                450.0 * scale,
                11.0 * scale
            ),
        )
        .unwrap();
        render_views(&truth_path, dir.path());
        let sized_path = dir.path().join("sized.toml");
        std::fs::write(
            &sized_path,
            format!(
                "{base}\n[femur]\nsize_from = \"views\"\n\n[acquisition]\nsource = \"files\"\nviews = [\"view1.png\", \"view2.png\"]\n"
            ),
        )
        .unwrap();
        let prepared = |path: &Path| {
            let (s, _) = pipeline::scenario_file::load(Some(path)).unwrap();
            pipeline::prepare(s, Some(dir.path())).unwrap()
        };
        let truth = prepared(&truth_path);
        let template = prepared(&sized_path);
        let acq = pipeline::acquire(&template).unwrap();
        let sized = pipeline::estimate_sized(template, acq).unwrap();
        let z = sized.sizing.clone().unwrap();
        let length_error = z.length_mm / (450.0 * scale) - 1.0;
        eprintln!(
            "scale {scale}: sized {:.2} mm ({:+.3} %), {:.4} ± {:.4}, {} passes, ratios {:?}",
            z.length_mm,
            100.0 * length_error,
            z.scale,
            z.scale_sigma,
            z.passes,
            z.ratios
        );
        assert!(z.converged, "{z:?}");
        // Half a per cent of the length is 1.5 % of a fragment's mass (about 1 kg: 0.15 N of
        // gravity against the muscles' 500 N); measured: under 0.1 %.
        assert!(length_error.abs() < 0.005, "{z:?}");
        assert_eq!(sized.prep.scenario.femur.length_mm, z.length_mm);
        let a = &sized.prep.anatomy;
        let t = &truth.anatomy;
        for (got, want) in [
            (a.proximal.mass_kg, t.proximal.mass_kg),
            (a.distal.mass_kg, t.distal.mass_kg),
        ] {
            assert!(
                (got / want - 1.0).abs() < 3.0 * 0.005,
                "{got} kg, {want} kg"
            );
        }
        for (got, want) in a.muscles.muscles.iter().zip(&t.muscles.muscles) {
            assert!(
                (got.rest_length_m / want.rest_length_m - 1.0).abs() < 0.005 + 1e-3,
                "{}: {} m, {} m",
                got.name,
                got.rest_length_m,
                want.rest_length_m
            );
        }
        let (plan, checks) = pipeline::plan(
            &sized.prep,
            &sized.est.marker_from_proximal,
            &sized.est.marker_from_distal,
        )
        .unwrap();
        assert!(checks.passed(), "{:?}", checks.violations);
        let end = truth
            .anatomy
            .alignment_error(&pipeline::planned_end(&truth, &plan));
        eprintln!("  the plan's end against the rendered femur's truth: {end:?}");
        assert!(pipeline::within_tolerance(&truth.scenario, &end), "{end:?}");
    }
}
