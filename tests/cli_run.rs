//! End-to-end tests of `robossis run`, `check` and `schema` on the shipped scenarios.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

fn robossis() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robossis"))
}

fn scenario(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

#[test]
fn the_idealized_cylinder_meets_the_targets_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("c.json");
    let out = robossis()
        .arg("run")
        .arg(scenario("cylinder_shaft.toml"))
        .args(["--quiet", "--report"])
        .arg(&report)
        .arg("--rrd")
        .arg(dir.path().join("c.rrd"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let e = &r["final_error"];
    assert!(e["translation_mm"].as_f64().unwrap() < 1.0, "{e}");
    assert!(e["angulation_deg"].as_f64().unwrap() < 1.0, "{e}");
    assert!(e["rotation_deg"].as_f64().unwrap().abs() < 2.0, "{e}");
}

#[test]
fn run_writes_the_full_report() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("default.json");
    let rrd = dir.path().join("default.rrd");
    let out = robossis()
        .args(["run", "--quiet", "--report"])
        .arg(&report)
        .arg("--rrd")
        .arg(&rrd)
        .output()
        .unwrap();
    // The default scenario (the gait2392 femur) ends beyond its tolerance today (the imaging
    // chain on the real bone, see the README): exit 1, with everything written.
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert!(
        std::fs::metadata(&rrd).unwrap().len() > 1_000_000,
        "the recording is written"
    );
    for key in [
        "scenario",
        "imaging",
        "plan",
        "checks",
        "steps",
        "final_error",
        "final_error_from_truth",
        "timings_s",
    ] {
        assert!(!r[key].is_null(), "report lacks {key}");
    }
    assert_eq!(
        r["steps"].as_array().unwrap().len(),
        6,
        "five steps and the hold"
    );
    assert!(
        r["steps"][0]["actuators"][1]["peak_force_n"]
            .as_f64()
            .unwrap()
            > 100.0
    );
    assert!(r["steps"][0]["actuators"][0]["peak_torque_nm"].is_number());
    assert!(r["imaging"]["views"][0]["theta_true_deg"].as_f64().unwrap() == -45.0);
    // The twin's own share of the error (plan from the true poses) is far below a millimetre.
    assert!(
        r["final_error_from_truth"]["translation_mm"]
            .as_f64()
            .unwrap()
            < 0.2
    );
    // The error's parts: the twin tracks its plan to a fraction of a millimetre; the template
    // (the patient's own femur) is the intact pose; the rest is the imaging chain's.
    let parts = &r["final_error_parts"];
    let twin = &parts["twin_against_plan_end"];
    assert!(twin["translation_mm"].as_f64().unwrap() < 0.2, "{twin}");
    let template = &parts["template_target_against_intact"];
    assert!(
        template["angulation_deg"].as_f64().unwrap() < 1e-6,
        "{template}"
    );
    assert_eq!(r["within_tolerance"], false);
    // The 12 deg malrotation is read from the pins on the real bone: the rotation target holds.
    let e = &r["final_error"];
    assert!(e["rotation_deg"].as_f64().unwrap().abs() < 2.0, "{e}");
    // Every default was filled in.
    assert_eq!(r["scenario"]["simulation"]["substeps"], 20);
    // Beyond tolerance, the summary comes with the error on standard error.
    let summary = String::from_utf8_lossy(&out.stderr);
    assert!(
        summary.contains("final error")
            && summary.contains("distract")
            && summary.contains("recording:"),
        "{summary}"
    );
}

#[test]
fn a_refused_plan_exits_1_and_names_the_violation() {
    let out = robossis()
        .arg("check")
        .arg(scenario("out_of_reach.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("plan refused") && err.contains("step rotate"),
        "{err}"
    );
    let ok = robossis()
        .arg("check")
        .arg(scenario("default.toml"))
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(
        String::from_utf8(ok.stdout)
            .unwrap()
            .contains("checks passed")
    );
}

#[test]
fn schema_describes_every_section() {
    let out = robossis().arg("schema").output().unwrap();
    assert!(out.status.success());
    let schema: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let text = schema.to_string();
    for section in [
        "fracture",
        "femur",
        "muscles",
        "carm",
        "marker",
        "robot",
        "pins",
        "plan",
        "simulation",
        "tolerance",
        "outputs",
    ] {
        assert!(
            schema["properties"][section].is_object(),
            "no {section} in the schema"
        );
    }
    assert!(text.contains("overlap_mm") && text.contains("additionalProperties"));
}

#[test]
fn regression_unbounded_rates_and_durations_are_refused_before_anything_runs() {
    // `plan.sample_rate_hz = 1e7` once aborted the process allocating some 100 GB, and
    // `simulation.step_ms = 1e-5` ran with no end: each is now bad input, exit 2, naming the
    // field and the allowed range.
    let dir = tempfile::tempdir().unwrap();
    for (text, needle) in [
        (
            "[plan]\nsample_rate_hz = 1e7\n",
            "plan.sample_rate_hz = 10000000: allowed is 10 to 1000",
        ),
        ("[simulation]\nstep_ms = 1e-5\n", "simulation.step_ms"),
        ("[simulation]\nhold_s = 1e6\n", "simulation.hold_s"),
    ] {
        let scenario = dir.path().join("s.toml");
        std::fs::write(&scenario, format!("# bounds\n{text}")).unwrap();
        let start = std::time::Instant::now();
        let out = robossis()
            .arg("run")
            .arg(&scenario)
            .args(["--quiet", "--report"])
            .arg(dir.path().join("r.json"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains(needle), "{stderr}");
        assert!(start.elapsed().as_secs() < 30);
        assert!(!dir.path().join("r.json").exists());
    }
}

#[test]
fn an_unwritable_report_exits_3_and_a_closed_pipe_exits_0() {
    // The report's folder cannot be made: an I/O failure, not a failed check.
    let dir = tempfile::tempdir().unwrap();
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, "not a folder").unwrap();
    let out = robossis()
        .arg("run")
        .arg(scenario("cylinder_shaft.toml"))
        .args(["--quiet", "--report"])
        .arg(blocker.join("r.json"))
        .arg("--rrd")
        .arg(dir.path().join("r.rrd"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("cannot create"), "{stderr}");
    // Standard output closed by the reader (`robossis schema | head -c 1`): exit 0.
    let mut child = robossis()
        .arg("schema")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn every_shipped_scenario_runs_to_the_exit_code_the_readme_gives() {
    // The README's scenario table: | `name.toml` | what | exit | figures |.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let documented: Vec<(String, i32)> = readme
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            let name = cells.get(1)?.strip_prefix('`')?.strip_suffix(".toml`")?;
            Some((format!("{name}.toml"), cells.get(3)?.parse().ok()?))
        })
        .collect();
    let shipped: Vec<String> = std::fs::read_dir(root.join("scenarios"))
        .unwrap()
        .filter_map(|e| {
            let name = e.unwrap().file_name().into_string().unwrap();
            name.ends_with(".toml").then_some(name)
        })
        .collect();
    for name in &shipped {
        assert!(
            documented.iter().any(|(d, _)| d == name),
            "{name} is shipped but not in the README's scenario table"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    for (name, code) in &documented {
        let out = robossis()
            .arg("run")
            .arg(scenario(name))
            .args(["--quiet", "--report"])
            .arg(dir.path().join("r.json"))
            .arg("--rrd")
            .arg(dir.path().join("r.rrd"))
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(*code),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
