//! The shipped fault scenarios run to the exit code the README gives and meet the stop targets
//! (a stop within 50 ms of the crossing, no effort over 105 % of its rating after it, the report
//! and recording written), and malformed `[[fault]]` entries are refused at their line.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::process::Command;

fn robossis() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robossis"))
}

fn root() -> &'static std::path::Path {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A row of the README's fault table: file, exit code, stopped and held (`None`: no stop), and
/// the stop's figures (ms from the crossing, % of a rating after the stop).
type Documented = (String, i32, Option<bool>, Option<(f64, f64)>);

#[test]
fn every_shipped_fault_scenario_runs_to_its_exit_code_and_stops_in_time() {
    // The README's fault table: | `faults/name.toml` | what | exit | stop |, the stop column
    // starting "stops" (the monitor stopped the robot and the drives held it), "trips" (it
    // tripped, but nothing could hold the robot) or "no stop".
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let documented: Vec<Documented> = readme
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            let name = cells.get(1)?.strip_prefix("`faults/")?.strip_suffix('`')?;
            let stop = cells.get(4)?;
            let stops = if stop.starts_with("stops") {
                Some(true)
            } else if stop.starts_with("trips") {
                Some(false)
            } else {
                None
            };
            // "... stopped X ms later; efforts after the stop up to Y % of a rating ...".
            let figure = |before: &str, after: &str| -> Option<f64> {
                stop.split(before)
                    .nth(1)?
                    .split(after)
                    .next()?
                    .trim()
                    .parse()
                    .ok()
            };
            let figures = figure("stopped", "ms later").zip(figure("up to", "% of a rating"));
            Some((
                name.to_string(),
                cells.get(3)?.parse().ok()?,
                stops,
                figures,
            ))
        })
        .collect();
    let shipped: Vec<String> = std::fs::read_dir(root().join("scenarios/faults"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    for name in &shipped {
        assert!(
            documented.iter().any(|(d, ..)| d == name),
            "faults/{name} is shipped but not in the README's fault table"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    for (name, code, stops, figures) in &documented {
        let (report, rrd) = (dir.path().join("r.json"), dir.path().join("r.rrd"));
        let _ = std::fs::remove_file(&report);
        let _ = std::fs::remove_file(&rrd);
        let out = robossis()
            .arg("run")
            .arg(root().join("scenarios/faults").join(name))
            .args(["--quiet", "--report"])
            .arg(&report)
            .arg("--rrd")
            .arg(&rrd)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(*code), "{name}: {stderr}");
        // The summary table goes to standard output whatever the exit code; the reason for
        // the exit is one line at the end of standard error.
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            stdout.contains("final error:") && stdout.contains("peak force"),
            "{name}: no summary on standard output: {stdout}"
        );
        let last = stderr.lines().last().unwrap_or_default();
        assert!(
            last.starts_with("error: ") && !stderr.contains("peak force"),
            "{name}: {stderr}"
        );
        // Nothing is lost: the report and the recording are written, also for a stopped run.
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
        assert!(
            std::fs::metadata(&rrd).unwrap().len() > 0,
            "{name}: no recording"
        );
        assert!(
            !r["faults"].as_array().unwrap().is_empty(),
            "{name}: no fault in the report"
        );
        let safety = &r["safety"];
        assert_eq!(
            safety["stopped"].as_bool(),
            Some(stops.is_some()),
            "{name}: {safety}"
        );
        if let Some(held) = stops {
            assert_eq!(safety["held_at_stop"].as_bool(), Some(*held), "{name}");
        }
        if *stops == Some(true) {
            // The targets: a stop within 50 ms of the crossing, and no drive loaded past 105 %
            // of its rating after it (the brakes slip at their ratings). The largest effort
            // after the stop is a measured figure too (the README's, to its rounding).
            let to_stop = safety["time_to_stop_s"].as_f64().unwrap();
            assert!(
                to_stop <= 0.050,
                "{name}: stopped {to_stop} s after the crossing"
            );
            let after = safety["peak_effort_ratio_after_stop"].as_f64().unwrap();
            assert!(after <= 1.05, "{name}: {after} of a rating after the stop");
            let (ms, percent) = figures.unwrap_or_else(|| panic!("{name}: no stop figures"));
            assert!(
                (to_stop * 1e3 - ms).abs() <= 0.5,
                "{name}: {to_stop} s, README {ms} ms"
            );
            assert!(
                (after * 100.0 - percent).abs() <= 0.5,
                "{name}: {after} of a rating after the stop, README {percent} %"
            );
            assert!(safety["state_at_stop"]["time_s"].is_number(), "{name}");
            assert!(
                stderr.contains("safety monitor stopped the robot"),
                "{name}: {stderr}"
            );
        }
    }
}

#[test]
fn malformed_faults_are_refused_with_their_file_line_and_what_is_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, usize, &str); 8] = [
        (
            "[[fault]]\nkind = \"actuator_stall\"\nactuator = \"arm4_swing\"\nat_s = 1\n",
            3,
            "expected one of `arm1_swing`",
        ),
        (
            "[[fault]]\nkind = \"actuator_jam\"\n",
            2,
            "expected one of `actuator_stall`",
        ),
        (
            "[[fault]]\nkind = \"actuator_weak\"\nactuator = \"arm1_extend\"\nat_s = 1\n",
            2,
            "actuator_weak needs `fraction`",
        ),
        (
            "[[fault]]\nkind = \"muscle_spasm\"\nfactor = 2\nat_s = 1\nactuator = \"arm1_swing\"\n",
            5,
            "`actuator` does not apply to muscle_spasm",
        ),
        (
            "[[fault]]\nkind = \"muscle_spasm\"\nfactor = 2\n",
            2,
            "needs a start",
        ),
        (
            "[[fault]]\nkind = \"encoder_offset\"\nactuator = \"arm2_swing\"\noffset_mm = 2\nat_s = 1\n",
            4,
            "wrong unit for a swing actuator; use offset_deg",
        ),
        (
            "[[fault]]\nkind = \"muscle_spasm\"\nfactor = 20\nat_s = 1\n",
            3,
            "fault[0].factor = 20: allowed is 0 to 10",
        ),
        (
            "[[fault]]\nkind = \"power_loss\"\nbrakes = true\nat_s = 1\nwhen = 3\n",
            5,
            "unknown field `when`",
        ),
    ];
    for (k, (text, line, says)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("f{k}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = robossis().arg("check").arg(&path).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "case {k}: {stderr}");
        let at = format!("f{k}.toml:{line}");
        assert!(stderr.contains(&at), "case {k}: no {at} in {stderr}");
        assert!(stderr.contains(says), "case {k}: no `{says}` in {stderr}");
    }
    // A pin fault on rigid pins names the field to set.
    let path = dir.path().join("rigid.toml");
    std::fs::write(
        &path,
        "[[fault]]\nkind = \"pin_loosening\"\nfraction = 0.5\nat_s = 1\n",
    )
    .unwrap();
    let out = robossis()
        .arg("run")
        .arg(&path)
        .args(["--quiet", "--report"])
        .arg(dir.path().join("rigid.json"))
        .arg("--rrd")
        .arg(dir.path().join("rigid.rrd"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("pins.compliant = true"), "{stderr}");
    assert!(
        !dir.path().join("rigid.rrd").exists(),
        "a refused run wrote a recording"
    );
}

#[test]
fn a_fault_sweep_judges_every_fault_and_names_each_miss() {
    // One fault of each kind over the idealized cylinder's reduction.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("sweep.toml");
    std::fs::write(
        &file,
        format!(
            "description = \"one of each\"\nbase = {:?}\ncases = 7\nseed = 3\n",
            root().join("scenarios/cylinder_shaft.toml")
        ),
    )
    .unwrap();
    let out = robossis()
        .arg("fault-sweep")
        .arg(&file)
        .arg("--out")
        .arg(dir.path())
        .args(["--quiet", "--threads", "2"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("sweep.json")).unwrap()).unwrap();
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 7);
    let mut kinds: Vec<&str> = cases
        .iter()
        .map(|c| c["fault"]["kind"].as_str().unwrap())
        .collect();
    kinds.sort_unstable();
    kinds.dedup();
    assert_eq!(kinds.len(), 7, "one of each kind: {kinds:?}");
    let all = &r["summary"]["all"];
    let counted = ["caught", "found", "harmless", "beyond_control", "missed"]
        .iter()
        .map(|k| all[k].as_u64().unwrap())
        .sum::<u64>();
    assert_eq!(counted, 7);
    for c in cases {
        assert!(!c["why"].as_str().unwrap().is_empty(), "{c}");
        if c["verdict"] == "caught" {
            assert!(c["tripped_s"].as_f64().unwrap() >= c["fault"]["at_s"].as_f64().unwrap());
        }
    }
    assert!(
        std::fs::metadata(dir.path().join("sweep.csv"))
            .unwrap()
            .len()
            > 0
    );
    assert!(stdout.contains("caught share"), "{stdout}");
}

/// `robossis run FILE --quiet` with its report and recording in `dir`: the exit code, the
/// report and the standard error.
fn run_with_report(
    file: &std::path::Path,
    dir: &std::path::Path,
) -> (Option<i32>, serde_json::Value, String) {
    let report = dir.join("r.json");
    let out = robossis()
        .arg("run")
        .arg(file)
        .args(["--quiet", "--report"])
        .arg(&report)
        .arg("--rrd")
        .arg(dir.join("r.rrd"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let r = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    (out.status.code(), r, stderr)
}

#[test]
fn regression_pin_loosening_ended_with_nothing_tripped() {
    // The shipped pin loosening ended 7.9 mm / 8.6 deg off with nothing the robot senses over
    // a limit. The pins' load departing from the plan's prediction must stop it, naming the
    // cause, and the run must exit 1 as a safety stop.
    let dir = tempfile::tempdir().unwrap();
    let (code, r, stderr) = run_with_report(
        &root().join("scenarios/faults/pin_loosening.toml"),
        dir.path(),
    );
    assert_eq!(code, Some(1), "{stderr}");
    let first = &r["safety"]["events"][0];
    assert_eq!(first["trigger"], "pin_load", "{first}");
    assert_eq!(first["subject"], "distal pins", "{first}");
    assert!(stderr.contains("a loosening pin"), "{stderr}");
    // It trips after the loosening starts, not before.
    let fault_s = r["faults"][0]["time_s"].as_f64().unwrap();
    assert!(first["time_s"].as_f64().unwrap() > fault_s, "{first}");
}

#[test]
fn regression_a_braked_swing_crept_half_a_degree_under_a_load_it_could_hold() {
    // The multibody brakes re-anchored a slipping lock where its joint had got to, unloading
    // it: the load took it up again, overshot the holding effort and slipped again. In the
    // shipped external push, arm 3's swing (its static load 94 % of its holding effort) crept
    // 0.52 deg after the stop and the ring 1.4 mm. A slipping lock now stays wound to its
    // limit. The impulse arms, the independent model, slip 0.015 deg here.
    let dir = tempfile::tempdir().unwrap();
    let (code, r, stderr) = run_with_report(
        &root().join("scenarios/faults/external_push.toml"),
        dir.path(),
    );
    assert_eq!(code, Some(1), "{stderr}");
    let slip = r["safety"]["slip_after_stop"].as_object().unwrap();
    // 0.05 deg on a swing, 0.05 mm on an extend: over three times the impulse arms' slip.
    for (drive, value) in slip {
        let value = value.as_f64().unwrap();
        assert!(value < 0.05, "{drive} slipped {value} after the stop");
    }
}

#[test]
fn a_drifting_encoder_is_stopped_by_its_joint_side_encoder() {
    // The drift that nothing else sees (tests/check_shots.rs) with the default sensors: the
    // two encoders part at 0.05 mm/s and pass their 7 um bound after 0.14 s.
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("scenarios/default.toml")).unwrap();
    let file = dir.path().join("drift.toml");
    std::fs::write(
        &file,
        format!(
            "{text}\n[[fault]]\nkind = \"encoder_offset\"\nactuator = \"arm1_extend\"\noffset_mm = 0.0\ndrift_mm_per_s = 0.05\nat_s = 0.0\n"
        ),
    )
    .unwrap();
    let (code, r, stderr) = run_with_report(&file, dir.path());
    assert_eq!(code, Some(1), "{stderr}");
    let first = &r["safety"]["events"][0];
    assert_eq!(first["trigger"], "encoder_disagreement", "{first}");
    assert_eq!(first["subject"], "arm1_extend", "{first}");
    let t = first["time_s"].as_f64().unwrap();
    assert!((0.06..=0.142).contains(&t), "tripped at {t} s");
    assert!(stderr.contains("encoder offset or drift"), "{stderr}");
}
