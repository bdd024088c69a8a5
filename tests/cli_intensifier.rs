//! End-to-end tests of an image intensifier's distortion: `xray render` writes the
//! calibration-grid shot, `xray calibrate` fits it, and `detect` / `locate --distortion` correct
//! the views first; bad calibrations and grid shots exit 2 or 1 with one message. On the
//! project's own renders of the gait2392 femur.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::ffi::{OsStr, OsString};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn robossis() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robossis"))
}

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

fn run(args: &[&OsStr]) -> Output {
    robossis().args(args).output().unwrap()
}

/// Command-line arguments from paths and words.
fn args(items: &[&dyn AsRef<OsStr>]) -> Vec<OsString> {
    items.iter().map(|a| a.as_ref().to_os_string()).collect()
}

/// Run `args`: exit `code` and a message holding each of `needles`.
fn expect_exit(args: Vec<OsString>, code: i32, needles: &[&str]) {
    let out = robossis().args(&args).output().unwrap();
    assert_eq!(out.status.code(), Some(code), "{args:?}: {}", stderr(&out));
    for n in needles {
        assert!(
            stderr(&out).contains(n),
            "{args:?}: missing {n:?} in {}",
            stderr(&out)
        );
    }
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn render(scenario: &Path, dir: &Path) {
    let out = run(&[
        "xray".as_ref(),
        "render".as_ref(),
        scenario.as_os_str(),
        "--out".as_ref(),
        dir.as_os_str(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// `xray calibrate` on a folder's grid shot, written to `out`.
fn calibrate_grid(dir: &Path, out: &Path) {
    expect_exit(
        args(&[
            &"xray",
            &"calibrate",
            &dir.join("grid.png"),
            &"--json",
            &out,
        ]),
        0,
        &[],
    );
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// `xray locate` on a folder's two views (with a calibration): the output, and each axis's
/// (direction error deg, end point error mm) against the sidecar's truth when it succeeded.
fn locate(dir: &Path, calibration: Option<&Path>) -> (Output, Vec<(f64, f64)>) {
    let mut c = robossis();
    c.args(["xray", "locate", "--json", "-"])
        .arg(dir.join("view1.png"))
        .arg(dir.join("view2.png"));
    if let Some(path) = calibration {
        c.arg("--distortion").arg(path);
    }
    let out = c.output().unwrap();
    if !out.status.success() {
        return (out, Vec::new());
    }
    let found: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let truth = &read_json(&dir.join("view1.json"))["truth"];
    let v = |x: &serde_json::Value| -> Vec<f64> {
        x.as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_f64().unwrap())
            .collect()
    };
    let errors = ["proximal", "distal"]
        .iter()
        .map(|f| {
            let (p, t) = (v(&found[f]["point_mm"]), v(&truth[f]["point_mm"]));
            let (d, td) = (v(&found[f]["direction"]), v(&truth[f]["direction"]));
            let cos: f64 = d.iter().zip(&td).map(|(a, b)| a * b).sum();
            let mm = p
                .iter()
                .zip(&t)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            (cos.min(1.0).acos().to_degrees(), mm)
        })
        .collect();
    (out, errors)
}

#[test]
fn an_intensifier_shot_is_calibrated_and_its_views_located_only_when_corrected() {
    let dir = tempfile::tempdir().unwrap();
    let seen = dir.path().join("seen");
    render(&scenario("intensifier_distortion.toml"), &seen);
    assert!(seen.join("grid.png").exists() && seen.join("grid.json").exists());
    // The grid fit: its correction against the true distortion's, which moves points by tens
    // of pixels (the limits are those of imaging/tests/distortion.rs).
    let cal = seen.join("cal.json");
    calibrate_grid(&seen, &cal);
    let fitted: imaging::calibrate::GridCalibration =
        serde_json::from_value(read_json(&cal)).unwrap();
    let grid = read_json(&seen.join("grid.json"));
    let truth: imaging::Distortion =
        serde_json::from_value(grid["truth"]["distortion"].clone()).unwrap();
    let geometry: imaging::ViewGeometry = serde_json::from_value(grid.clone()).unwrap();
    let off = imaging::render::compare_maps(&fitted.correction, &truth, &geometry);
    assert!(imaging::render::largest_shift_px(&truth, &geometry) > 20.0);
    assert!(
        off.shape_px < 0.2 && off.scale_ppm.abs() < 500.0 && off.turn_deg.abs() < 0.05,
        "the fitted correction against the truth: {off:?}"
    );
    // Uncorrected, the coin is refused; corrected, the axes are those of the same scenario
    // on a detector without distortion.
    let (out, _) = locate(&seen, None);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(stderr(&out).contains("coin refused"), "{}", stderr(&out));
    let (out, corrected) = locate(&seen, Some(&cal));
    assert!(out.status.success(), "{}", stderr(&out));
    let flat = dir.path().join("flat");
    render(&scenario("default.toml"), &flat);
    assert!(!flat.join("grid.png").exists());
    let (_, undistorted) = locate(&flat, None);
    for ((deg, mm), (flat_deg, flat_mm)) in corrected.iter().zip(&undistorted) {
        assert!(
            *deg < flat_deg + 0.3 && *mm < flat_mm + 0.3,
            "corrected {deg} deg, {mm} mm; undistorted {flat_deg} deg, {flat_mm} mm"
        );
    }
    // A calibration shot of the coin alone is read through the correction too.
    let out = run(&[
        "xray".as_ref(),
        "detect".as_ref(),
        seen.join("view2.png").as_os_str(),
        "--need".as_ref(),
        "coin".as_ref(),
        "--distortion".as_ref(),
        cal.as_os_str(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn bad_calibrations_exit_2_and_a_shot_without_a_grid_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    render(&scenario("intensifier_distortion.toml"), d);
    let view = d.join("view1.png");
    let detect =
        |calibration: &Path| args(&[&"xray", &"detect", &view, &"--distortion", &calibration]);
    // Calibration files: missing, malformed (with the line), folding, and of another size.
    expect_exit(
        detect(&d.join("none.json")),
        2,
        &["--distortion", "cannot read the calibration"],
    );
    let bad = d.join("bad.json");
    std::fs::write(&bad, "{\n  \"correction\": 3\n}").unwrap();
    expect_exit(detect(&bad), 2, &["line 2", "xray calibrate"]);
    let good = d.join("cal.json");
    calibrate_grid(d, &good);
    let mut value = read_json(&good);
    // The lattice seen mirrored: the correction turns the field inside out.
    let first = value["correction"]["seen_from_lattice"]["first"].clone();
    value["correction"]["seen_from_lattice"]["first"] = serde_json::json!(
        first
            .as_array()
            .unwrap()
            .iter()
            .map(|c| -c.as_f64().unwrap())
            .collect::<Vec<_>>()
    );
    let folding = d.join("folding.json");
    std::fs::write(&folding, value.to_string()).unwrap();
    expect_exit(detect(&folding), 2, &["folds this view's field over"]);
    let mut value = read_json(&good);
    value["image_size_px"] = serde_json::json!([512, 512]);
    let small = d.join("small.json");
    std::fs::write(&small, value.to_string()).unwrap();
    expect_exit(detect(&small), 2, &["fitted to a 512x512 px grid shot"]);
    // Grid shots: a view with no grid in it, an impossible plate, a truncated file.
    let calibrate = |image: &Path, extra: &[&str]| {
        let mut v = args(&[&"xray", &"calibrate", &image]);
        v.extend(extra.iter().map(OsString::from));
        v
    };
    expect_exit(calibrate(&view, &[]), 1, &["calibration grid"]);
    expect_exit(
        calibrate(&d.join("grid.png"), &["--pitch-mm", "0"]),
        2,
        &["--pitch-mm"],
    );
    expect_exit(
        calibrate(&d.join("grid.png"), &["--bead-mm", "8"]),
        2,
        &["--bead-mm", "merge"],
    );
    let truncated = d.join("truncated.png");
    let bytes = std::fs::read(d.join("grid.png")).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::copy(d.join("grid.json"), d.join("truncated.json")).unwrap();
    expect_exit(calibrate(&truncated, &[]), 2, &["truncated.png"]);
}
