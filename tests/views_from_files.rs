//! `[acquisition] source = "files"`: a scenario's two views read from files, through the whole
//! chain. The views `xray render` writes, run back in as files, give the synthetic run's report
//! to the last digit, and `export trajectory` the synthetic setpoints; a pair whose coin is refused
//! is refused as such; a missing file, or one view, is bad input naming the field. (A DICOM pair
//! through `run`: tests/python/test_dicom.py, whose writer is pydicom.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output};

fn robossis() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robossis"))
}

fn shipped(name: &str) -> std::path::PathBuf {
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

/// `scenario`'s text with its views taken from `view1.png` and `view2.png` beside it.
fn from_files(scenario: &Path, dir: &Path) -> std::path::PathBuf {
    succeeded(
        robossis()
            .args(["xray", "render"])
            .arg(scenario)
            .arg("--out")
            .arg(dir),
    );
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
