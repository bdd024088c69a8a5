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

/// `robossis run SCENARIO --quiet` with its report and recording in `dir` (r.json, r.rrd).
fn run_in(scenario: &std::path::Path, dir: &std::path::Path) -> std::process::Output {
    robossis()
        .arg("run")
        .arg(scenario)
        .args(["--quiet", "--report"])
        .arg(dir.join("r.json"))
        .arg("--rrd")
        .arg(dir.join("r.rrd"))
        .output()
        .unwrap()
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
    // The default scenario (the gait2392 femur, registered): exit 0, with everything written.
    assert_eq!(
        out.status.code(),
        Some(0),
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
    assert_eq!(r["within_tolerance"], true);
    // Regression: the alignment's uncertainty was missing from the report (only the refusal
    // was there). Each component with its standard uncertainty, its bound at 2.45 (2 degrees
    // of freedom) or 1.96 (1) of it, its tolerance and the input that carries it.
    let bounds = r["imaging"]["alignment_uncertainty"]["components"]
        .as_array()
        .expect("imaging.alignment_uncertainty.components");
    assert_eq!(bounds.len(), 4);
    for c in bounds {
        let (sigma, bound) = (
            c["sigma"].as_f64().unwrap(),
            c["bound_95"].as_f64().unwrap(),
        );
        let k = if c["component"] == "translation" || c["component"] == "angulation" {
            5.991_464_547_107_979_f64.sqrt()
        } else {
            3.841_458_820_694_124_f64.sqrt()
        };
        assert!((bound - k * sigma).abs() < 1e-9 * bound.max(1.0), "{c}");
        assert!(c["dominant"]["name"].is_string(), "{c}");
    }
    // Registered, the default's views are not refused by their consequence.
    assert!(
        r["refused_by_consequence"].is_null(),
        "{}",
        r["refused_by_consequence"]
    );
    // The 12 deg malrotation is read from the pins on the real bone: the rotation target holds.
    let e = &r["final_error"];
    assert!(e["rotation_deg"].as_f64().unwrap().abs() < 2.0, "{e}");
    // Every default was filled in.
    assert_eq!(
        r["scenario"]["simulation"]["substeps"],
        sim::TwinOptions::default().substeps
    );
    // Within tolerance under --quiet, standard error holds no error.
    let summary = String::from_utf8_lossy(&out.stderr);
    assert!(!summary.contains("error:"), "{summary}");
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
        .arg(scenario("cylinder_shaft.toml"))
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
fn the_edge_methods_default_views_are_refused_by_their_consequence_naming_the_distal_centreline() {
    // The default with the paper's edge method (imaging.method = "edges"): on the bowed gait2392
    // shaft the distal centreline's direction in view 2 is loose (its residuals are the bow's):
    // the 95 % bound of the angulation it leaves exceeds the 1 deg tolerance, and the run, which
    // ends 1.05 deg off, is refused before a robot would move.
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(scenario("default.toml")).unwrap()
        + "\n[imaging]\nmethod = \"edges\"\n";
    let file = dir.path().join("edges.toml");
    std::fs::write(&file, text).unwrap();
    let out = robossis().arg("check").arg(&file).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("refused by consequence")
            && err.contains("angulation")
            && err.contains("distal centreline's direction in view 2")
            && err.contains("femur.axis_fit_length_mm"),
        "{err}"
    );
}

#[test]
fn regression_the_default_run_ended_beyond_its_tolerance() {
    // With the edge method the default ended 1.08 mm / 1.05 deg from the intact pose against
    // the 1 mm / 1 deg tolerance (exit 1). Registered it must land within the target,
    // 0.5 mm / 0.5 deg / 1 deg, and exit 0.
    let dir = tempfile::tempdir().unwrap();
    let out = run_in(&scenario("default.toml"), dir.path());
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("r.json")).unwrap()).unwrap();
    let e = &r["final_error"];
    let (t, a, rot) = (
        e["translation_mm"].as_f64().unwrap(),
        e["angulation_deg"].as_f64().unwrap(),
        e["rotation_deg"].as_f64().unwrap().abs(),
    );
    assert!(
        t <= 0.5 && a <= 0.5 && rot <= 1.0,
        "{t} mm, {a} deg, {rot} deg"
    );
    assert_eq!(r["imaging"]["method"], "registration");
    assert!(
        r["imaging"]["registration"]["levels"][1]["converged"]
            .as_bool()
            .unwrap()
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
        "safety",
        "fault",
    ] {
        assert!(
            schema["properties"][section].is_object(),
            "no {section} in the schema"
        );
    }
    assert!(text.contains("overlap_mm") && text.contains("additionalProperties"));
    // Every number carries its range (for editors), arrays on their items.
    let defs = &schema["$defs"];
    assert_eq!(
        defs["PlanSection"]["properties"]["sample_rate_hz"]["maximum"],
        1000.0
    );
    assert_eq!(
        defs["CarmSection"]["properties"]["view_angles_deg"]["items"]["minimum"],
        -89.0
    );
    // The `[[fault]]` entries' numbers too, on the entry's definition.
    assert_eq!(defs["FaultEntry"]["properties"]["factor"]["maximum"], 10.0);
    assert_eq!(
        defs["SafetySection"]["properties"]["bone_force_n"]["minimum"],
        10.0
    );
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
    // The figures column: "x mm, y deg, z deg, w mm" (final_error's translation, angulation,
    // rotation, length), or words when the run stops before the twin.
    let documented: Vec<(String, i32, Option<Vec<f64>>)> = readme
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            let name = cells.get(1)?.strip_prefix('`')?.strip_suffix(".toml`")?;
            // The fault scenarios (`faults/...`) have their own table and test (cli_faults.rs).
            if name.contains('/') {
                return None;
            }
            let figures: Option<Vec<f64>> = cells
                .get(4)?
                .split(',')
                .map(|f| f.split_whitespace().next()?.parse().ok())
                .collect();
            Some((format!("{name}.toml"), cells.get(3)?.parse().ok()?, figures))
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
            documented.iter().any(|(d, _, _)| d == name),
            "{name} is shipped but not in the README's scenario table"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    for (name, code, figures) in &documented {
        let out = run_in(&scenario(name), dir.path());
        assert_eq!(
            out.status.code(),
            Some(*code),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        // The README's figures are the report's, to their two decimals (0.01 allows for the
        // last digit's rounding and for floating-point differences between machines).
        if let Some(figures) = figures {
            let report: serde_json::Value =
                serde_json::from_slice(&std::fs::read(dir.path().join("r.json")).unwrap()).unwrap();
            let e = &report["final_error"];
            let got = [
                e["translation_mm"].as_f64().unwrap(),
                e["angulation_deg"].as_f64().unwrap(),
                e["rotation_deg"].as_f64().unwrap(),
                e["length_mm"].as_f64().unwrap(),
            ];
            for (g, f) in got.iter().zip(figures) {
                assert!(
                    (g - f).abs() <= 0.01,
                    "{name}: the README says {figures:?}, the run gives {got:?}"
                );
            }
        }
    }
}

#[test]
fn every_number_out_of_range_or_nan_is_refused_with_its_line_and_range() {
    // Each field of the range table, set just outside its range (and to NaN for the real
    // ones) in a file: exit 2, the file and line, the field and the allowed range; no output.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mutated.toml");
    let integers = [
        "carm.size_px",
        "simulation.substeps",
        "simulation.transient_substeps",
        "simulation.pgs_iterations",
        "carm.seed",
        "sensors.seed",
        "plan.max_corrections",
    ];
    let lengths = [
        ("fracture.translation_mm", 2),
        ("fracture.angulation_deg", 2),
        ("carm.size_px", 2),
        ("carm.view_angles_deg", 2),
        ("carm.distortion_centre_offset_mm", 2),
        ("marker.offset_from_fracture_mm", 3),
        ("robot.extend_range_mm", 2),
        ("simulation.gravity_m_per_s2", 3),
        ("fault.force_n", 3),
    ];
    let mut tried = 0;
    for r in sim::scenario::RANGES {
        if r.field == "carm.seed" || r.field == "sensors.seed" {
            continue; // every u64 is a seed
        }
        let (section, key) = r.field.split_once('.').unwrap();
        let integer = integers.contains(&r.field);
        // Integers one past each end (a negative one is a type error, not a range one).
        let bad = if integer {
            let mut v = vec![r.max + 1.0];
            if r.min >= 1.0 {
                v.push(r.min - 1.0);
            }
            v
        } else {
            vec![
                r.max + 1.0 + (r.max - r.min),
                r.min - 1.0 - (r.max - r.min),
                f64::NAN,
            ]
        };
        for value in bad {
            let text_of = |v: f64| {
                if v.is_nan() {
                    "nan".to_string()
                } else if integer {
                    format!("{}", v.round() as i64)
                } else {
                    format!("{v:?}")
                }
            };
            let valid = |k: usize| {
                // The other elements at an allowed value.
                let v = if r.min <= 0.0 && r.max >= 0.0 && r.field != "robot.extend_range_mm" {
                    0.0
                } else {
                    r.min
                };
                let v = if r.field == "robot.extend_range_mm" {
                    [-1.0, 1.0][k]
                } else {
                    v
                };
                text_of(v)
            };
            let value_text = match lengths.iter().find(|(f, _)| *f == r.field) {
                Some((_, n)) => {
                    let mut items: Vec<String> = (0..*n).map(valid).collect();
                    items[n - 1] = text_of(value);
                    format!("[{}]", items.join(", "))
                }
                None if r.field.ends_with("positions_mm") => format!("[{}]", text_of(value)),
                None => text_of(value),
            };
            // A fault's number goes into a `[[fault]]` entry (its kind's other fields are
            // checked after the ranges).
            let (text, field) = if section == "fault" {
                (
                    format!(
                        "# mutated\n\n[[fault]]\n{key} = {value_text}\nkind = \"muscle_spasm\"\n"
                    ),
                    format!("fault[0].{key}"),
                )
            } else {
                (
                    format!("# mutated\n\n[{section}]\n{key} = {value_text}\n"),
                    r.field.to_string(),
                )
            };
            std::fs::write(&path, text).unwrap();
            let out = run_in(&path, dir.path());
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(2),
                "{} = {value_text}: {stderr}",
                r.field
            );
            assert!(
                stderr.contains("mutated.toml:4") && stderr.contains(&field),
                "{} = {value_text}: {stderr}",
                r.field
            );
            assert!(
                stderr.contains("allowed is"),
                "{} = {value_text}: {stderr}",
                r.field
            );
            assert!(!dir.path().join("r.json").exists() && !dir.path().join("r.rrd").exists());
            tried += 1;
        }
    }
    assert!(tried > 100, "{tried} mutations");
}

#[test]
fn every_number_of_every_shipped_scenario_mutated_out_of_range_is_refused_at_its_line() {
    // Each number in each shipped file replaced in turn by a huge, a hugely negative and a NaN
    // value: exit 2 at once, with that file's name and the number's line; nothing written.
    let dir = tempfile::tempdir().unwrap();
    let shipped = std::fs::read_dir(scenario("")).unwrap();
    let mut tried = 0;
    for entry in shipped {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        for (k, line) in text.lines().enumerate() {
            let Some((key, value)) = line.split_once('=') else {
                continue;
            };
            // Strings and booleans have no range.
            if line.trim_start().starts_with('#')
                || value.trim().starts_with('"')
                || ["true", "false"].contains(&value.trim())
            {
                continue;
            }
            // The first number of the value (the first element of an array).
            let value = value.trim();
            let start = value
                .find(|c: char| c.is_ascii_digit() || c == '-')
                .unwrap();
            let end = start
                + value[start..]
                    .find(|c: char| !(c.is_ascii_digit() || "-+.eE".contains(c)))
                    .unwrap_or(value.len() - start);
            for bad in ["1e300", "-1e300", "nan"] {
                let mutated: Vec<String> = text
                    .lines()
                    .enumerate()
                    .map(|(j, l)| {
                        if j == k {
                            format!("{key}= {}{bad}{}", &value[..start], &value[end..])
                        } else {
                            l.to_string()
                        }
                    })
                    .collect();
                let file = dir.path().join(path.file_name().unwrap());
                std::fs::write(&file, mutated.join("\n")).unwrap();
                let out = run_in(&file, dir.path());
                let stderr = String::from_utf8_lossy(&out.stderr);
                let at = format!("{}:{}", file.display(), k + 1);
                assert_eq!(out.status.code(), Some(2), "{at} = {bad}: {stderr}");
                assert!(
                    stderr.contains(&at) && stderr.contains("allowed is"),
                    "{at}: {stderr}"
                );
                assert!(!dir.path().join("r.json").exists() && !dir.path().join("r.rrd").exists());
                tried += 1;
            }
        }
    }
    assert!(tried >= 45, "{tried} mutations");
}

#[test]
fn regression_a_pin_seen_end_on_in_one_view_refused_the_run() {
    // The default fracture at -30 / +30 deg: view 1 sees one proximal pin nearly end-on, too
    // round to give a segment, and the run was refused ("the proximal fragment's pins are not
    // seen alike in both views (1 and 2 of them)"). Pins are now paired by their place along
    // the shaft, and the pin seen in both views gives the rotation.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("thirty.toml");
    let text = std::fs::read_to_string(scenario("default.toml"))
        .unwrap()
        .replace(
            "view_angles_deg = [-45.0, 45.0]",
            "view_angles_deg = [-30.0, 30.0]",
        );
    assert!(text.contains("[-30.0, 30.0]"));
    std::fs::write(&path, text).unwrap();
    let out = run_in(&path, dir.path());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("rotation_from"), "{stderr}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("r.json")).unwrap()).unwrap();
    let rotation = report["final_error"]["rotation_deg"].as_f64().unwrap();
    assert!(
        rotation.abs() < 2.0,
        "rotation {rotation} deg, the target 2 deg"
    );
}

#[test]
fn regression_the_default_recording_path_failed_where_its_directory_did_not_exist() {
    // Run from an empty directory with no --report and no --rrd: both go to `outputs.dir`
    // (`out/`), which does not exist yet.
    let dir = tempfile::tempdir().unwrap();
    let out = robossis()
        .current_dir(dir.path())
        .arg("run")
        .arg(scenario("cylinder_shaft.toml"))
        .arg("--quiet")
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(dir.path().join("out/cylinder_shaft.rrd").is_file());
    assert!(dir.path().join("out/cylinder_shaft.json").is_file());
    assert!(dir.path().join("out/cylinder_shaft.html").is_file());
}

#[test]
fn regression_oblique_malrotation_passed_every_preflight_check_and_the_monitor_stopped_it() {
    // A fault-free shipped reduction was stopped by the monitor at 540.06 N against its 540 N
    // trip level: no pre-flight check knew the monitor's limits. It is now refused before it
    // runs, at the bone force, saying that slowing does not help (the load is the stretch).
    let dir = tempfile::tempdir().unwrap();
    let out = run_in(&scenario("oblique_malrotation.toml"), dir.path());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("r.json")).unwrap()).unwrap();
    let v = &r["checks"]["violations"][0];
    assert_eq!(v["check"], "bone_force", "{v}");
    assert_eq!(v["step"], "distract", "{v}");
    assert!(
        v["message"].as_str().unwrap().contains("not the speed"),
        "{v}"
    );
    assert!(r.get("safety").is_none(), "the refused plan was run");
    assert!(stderr.contains("trip level"), "{stderr}");
    // The HTML report beside the JSON one says why, under its cause, with no twin plots.
    let html = std::fs::read_to_string(dir.path().join("r.html")).unwrap();
    assert!(html.contains("Failed: plan refused"), "no verdict");
    assert!(
        html.contains("The plan&#x27;s pre-flight checks:"),
        "no cause"
    );
    assert!(html.contains("The twin did not run") && !html.contains("<svg"));
    // It comes in from the slope's high side: even the least clearance pulls past the trip.
    assert!(
        v["message"]
            .as_str()
            .unwrap()
            .contains("the least that the tolerance's pose error could take up"),
        "{v}"
    );
}

#[test]
fn a_distraction_that_would_pull_past_the_trip_level_keeps_the_faces_less_far_apart() {
    // The default reduction against a bone-force limit of 570 N (trip level 513 N): its 10 mm
    // of clearance pulls past it, so the plan keeps the faces as far apart as the trip level
    // allows. The bisection finds the edge: the peak pull with the fragment 1 mm further out
    // (the tolerance's length error) sits just under the trip level, and the pull at the
    // estimated poses under it by about the muscles' axial stiffness times that millimetre.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("s.toml");
    let mut text = std::fs::read_to_string(scenario("default.toml")).unwrap();
    text.push_str("\n[safety]\nbone_force_n = 570.0\n");
    std::fs::write(&file, text).unwrap();
    let out = run_in(&file, dir.path());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("r.json")).unwrap()).unwrap();
    let checks = &r["checks"];
    let kept = checks["clearance_shortened_to_mm"].as_f64().unwrap();
    // Above the least clearance the tolerance allows (1 mm + 1 deg over the face), below the 10
    // mm sought.
    assert!(
        kept > 1.0 + 14.0 * 1f64.to_radians().tan() && kept < 10.0,
        "{kept}"
    );
    let trip = 0.9 * 570.0;
    let off = checks["peak_pin_pull_off_n"].as_f64().unwrap();
    assert!(off <= trip && off > trip - 1.0, "{off} against {trip}");
    let pull = checks["peak_pin_pull_n"].as_f64().unwrap();
    assert!(pull < off, "{pull} against {off}");
    // The distraction parts the ends by at least the clearance kept (transverse faces: more only
    // where the turn about the distal end dips the rim over the proximal face).
    let parted = r["plan"][0]["end"]["translation_mm"][2].as_f64().unwrap();
    assert!(
        parted >= kept - 1e-9 && parted < kept + 0.5,
        "{parted} against {kept}"
    );
}

#[test]
fn an_html_report_that_cannot_be_written_exits_3_after_the_other_files_and_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let blocker = dir.path().join("a_file");
    std::fs::write(&blocker, "not a folder").unwrap();
    let out = robossis()
        .arg("run")
        .arg(scenario("cylinder_shaft.toml"))
        .args(["--quiet", "--report"])
        .arg(dir.path().join("r.json"))
        .arg("--rrd")
        .arg(dir.path().join("r.rrd"))
        .arg("--html")
        .arg(blocker.join("r.html"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("a_file"), "{stderr}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("final error:"));
    assert!(dir.path().join("r.json").is_file() && dir.path().join("r.rrd").is_file());
}
