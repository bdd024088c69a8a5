//! Check shots and corrections (issue 29 item 1), end to end through `robossis run`: the check
//! views are taken at the twin's actual poses and read by the same imaging method; what they
//! measure is held against the twin's true residual, which they never see.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

fn scenario(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

/// `robossis run FILE` with its report in `dir`: the exit code and the report.
fn run(file: &std::path::Path, dir: &std::path::Path) -> (Option<i32>, serde_json::Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_robossis"))
        .arg("run")
        .arg(file)
        .args(["--quiet", "--report"])
        .arg(dir.join("r.json"))
        .arg("--rrd")
        .arg(dir.join("r.rrd"))
        .output()
        .unwrap();
    let report = serde_json::from_slice(&std::fs::read(dir.join("r.json")).unwrap()).unwrap();
    (
        out.status.code(),
        report,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The default scenario's text with `extra` appended.
fn default_with(extra: &str, dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(scenario("default.toml")).unwrap();
    let path = dir.join("s.toml");
    std::fs::write(&path, format!("{text}\n{extra}\n")).unwrap();
    path
}

fn component(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64().unwrap()
}

/// Whether a residual (`translation_mm`, ...) is within the default tolerance (1 mm, 1 deg,
/// 2 deg, 1 mm).
fn within(v: &serde_json::Value) -> bool {
    component(v, "translation_mm") <= 1.0
        && component(v, "angulation_deg") <= 1.0
        && component(v, "rotation_deg").abs() <= 2.0
        && component(v, "length_mm").abs() <= 1.0
}

#[test]
fn the_default_reduction_is_confirmed_by_one_check_shot_that_reads_its_true_residual() {
    // One check pair at the twin's end: its measured residual and the truth agree on the
    // verdict, and differ by less than the tolerance in every component.
    let dir = tempfile::tempdir().unwrap();
    let (code, r, stderr) = run(&scenario("default.toml"), dir.path());
    assert_eq!(code, Some(0), "{stderr}");
    let shots = r["check_shots"].as_array().unwrap();
    assert_eq!(shots.len(), 1, "{shots:?}");
    let shot = &shots[0];
    assert_eq!(shot["within_tolerance"].as_bool(), Some(true), "{shot}");
    assert!(shot["correction"].is_null(), "{shot}");
    let (measured, truth) = (&shot["measured"], &shot["truth"]);
    assert!(within(truth), "{truth}");
    for (k, tolerance) in [
        ("translation_mm", 1.0),
        ("angulation_deg", 1.0),
        ("rotation_deg", 2.0),
        ("length_mm", 1.0),
    ] {
        let gap = (component(measured, k) - component(truth, k)).abs();
        assert!(gap < tolerance, "{k}: measured {measured}, true {truth}");
    }
    assert_eq!(r["exposures"].as_u64(), Some(4));
    assert_eq!(r["reduction_confirmed"].as_bool(), Some(true));
}

#[test]
fn a_drifting_encoder_that_nothing_trips_is_found_by_a_check_shot_and_corrected() {
    // Arm 1's extend encoder drifts 0.05 mm/s from the start: the servo closes on the drifting
    // reading, so its tracking error never shows it and the plan ends beyond the tolerance.
    // Without the joint-side encoders (which stop it at 0.14 s: tests/cli_faults.rs) nothing
    // the robot senses shows it.
    // The check views must find that, and a correction (the drift still running) bring the
    // reduction within the tolerance, confirmed by the next check and true.
    let dir = tempfile::tempdir().unwrap();
    let file = default_with(
        "[[fault]]\nkind = \"encoder_offset\"\nactuator = \"arm1_extend\"\noffset_mm = 0.0\ndrift_mm_per_s = 0.05\nat_s = 0.0\n[sensors]\njoint_encoders = false",
        dir.path(),
    );
    let (code, r, stderr) = run(&file, dir.path());
    assert_eq!(r["safety"]["stopped"].as_bool(), Some(false), "{stderr}");
    let before = &r["final_error_before_corrections"];
    assert!(
        !within(before),
        "the plan ended within the tolerance: {before}"
    );
    let shots = r["check_shots"].as_array().unwrap();
    let first = &shots[0];
    assert_eq!(first["within_tolerance"].as_bool(), Some(false), "{first}");
    assert_eq!(
        first["correction"]["completed"].as_bool(),
        Some(true),
        "{first}"
    );
    let last = shots.last().unwrap();
    assert_eq!(last["within_tolerance"].as_bool(), Some(true), "{shots:?}");
    assert!(within(&r["final_error"]), "{}", r["final_error"]);
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(r["exposures"].as_u64(), Some(2 + 2 * shots.len() as u64));
}

#[test]
fn without_check_shots_the_run_reports_none() {
    let dir = tempfile::tempdir().unwrap();
    let file = default_with("[plan]\ncheck_shots = false", dir.path());
    let (code, r, stderr) = run(&file, dir.path());
    assert_eq!(code, Some(0), "{stderr}");
    assert!(r.get("check_shots").is_none(), "{}", r["check_shots"]);
    assert!(r.get("exposures").is_none());
}
