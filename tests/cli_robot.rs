//! End-to-end tests of `robossis robot info`: output, JSON, and exit codes for bad input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

fn robossis() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robossis"))
}

#[test]
fn robot_info_prints_the_report() {
    let out = robossis().args(["robot", "info"]).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for needle in [
        "arm1_swing",
        "arm3_extend",
        "1500 N",
        "Conditioning at home",
        "Workspace from home",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in\n{text}");
    }
}

#[test]
fn json_report_has_the_documented_fields() {
    let out = robossis()
        .args(["robot", "info", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["actuators"].as_array().unwrap().len(), 6);
    assert_eq!(v["actuators"][1]["rating"], 1500.0);
    assert_eq!(v["actuators"][0]["rating_unit"], "N m");
    let c = v["inverse_condition_at_home"].as_f64().unwrap();
    assert!((c - 0.29587).abs() < 1e-4, "{c}");
    let z = &v["workspace"]["translation_mm"][2];
    // Along z the stroke binds: 80 mm in, 140 mm out.
    assert!((z[0].as_f64().unwrap() + 80.0).abs() < 1e-3);
    assert!((z[1].as_f64().unwrap() - 140.0).abs() < 1e-3);
}

#[test]
fn bad_urdf_exits_2_and_names_the_element() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.urdf");
    let text = robot_model::ROBOSSIS_URDF.replacen(
        "<joint name=\"arm3_extend\" type=\"prismatic\">",
        "<joint name=\"arm3_extend\" type=\"revolute\">",
        1,
    );
    std::fs::write(&path, text).unwrap();
    let out = robossis()
        .args(["robot", "info", "--urdf"])
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("bad.urdf") && err.contains("joint \"arm3_extend\" (line "),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "one clear message: {err}");
}

#[test]
fn missing_urdf_exits_2() {
    let out = robossis()
        .args(["robot", "info", "--urdf", "/no/such/file.urdf"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8(out.stderr)
            .unwrap()
            .contains("/no/such/file.urdf")
    );
}

#[test]
fn unknown_argument_exits_2() {
    let out = robossis().args(["robot", "infos"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn the_version_names_the_commit_it_was_built_from() {
    let out = robossis().arg("--version").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.starts_with(&format!("robossis {} (commit ", env!("CARGO_PKG_VERSION"))),
        "{text}"
    );
    // Built from this checkout: the commit is git's HEAD, or the build says it had none.
    let head = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    match head {
        Some(head) => assert!(text.contains(&head), "{text} against HEAD {head}"),
        None => assert!(text.contains("not built from a git checkout"), "{text}"),
    }
}
