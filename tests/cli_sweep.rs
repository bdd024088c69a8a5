//! End-to-end tests of `robossis sweep`: outputs, determinism over thread counts, shards and
//! merge, failed cases as rows, bad sweep files, and every shipped sweep file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn robossis() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robossis"))
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

/// Write a sweep file (its base is the shipped default scenario) and return its path.
fn sweep_file(dir: &Path, body: &str) -> PathBuf {
    let path = dir.join("sweep.toml");
    let base = root().join("scenarios/default.toml");
    let text = format!("base = {:?}\n{body}", base.display().to_string());
    std::fs::write(&path, text).unwrap();
    path
}

fn run_ok(args: &[&std::ffi::OsStr]) -> String {
    let out = robossis().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn fails_with(args: &[&std::ffi::OsStr], code: i32, needles: &[&str]) {
    let out = robossis().args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "missing {n:?} in: {stderr}");
    }
}

const QUICK: &str = r#"
description = "quick"
fidelity = "quasi_static"
[random]
samples = 2
seed = 3
[[axis]]
field = "muscles.tone_scale"
values = [0.5, 1.0, 2.0]
[[axis]]
field = "fracture.rotation_deg"
distribution = { kind = "uniform", min = -20, max = 20 }
"#;

fn sweep(file: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "sweep".as_ref(),
        file.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ];
    args.extend(extra.iter().map(std::ffi::OsStr::new));
    run_ok(&args)
}

/// `robossis sweep merge SHARDS... --out OUT`, which must succeed.
fn merge_ok(shards: &[&Path], out: &Path) {
    let mut args: Vec<&std::ffi::OsStr> = vec!["sweep".as_ref(), "merge".as_ref()];
    args.extend(shards.iter().map(|s| s.as_os_str()));
    args.extend(["--out".as_ref(), out.as_os_str()]);
    run_ok(&args);
}

fn csv_rows(dir: &Path) -> Vec<Vec<String>> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_path(dir.join("cases.csv"))
        .unwrap();
    r.records()
        .map(|rec| rec.unwrap().iter().map(String::from).collect())
        .collect()
}

#[test]
fn a_sweep_writes_its_table_summary_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let file = sweep_file(dir.path(), QUICK);
    let out = dir.path().join("out");
    let text = sweep(&file, &out, &[]);
    assert!(text.contains("6 cases"), "{text}");
    let rows = csv_rows(&out);
    assert_eq!(rows.len(), 7, "header and six cases");
    let header = &rows[0];
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    assert_eq!(header[1], "muscles.tone_scale");
    assert_eq!(header[2], "fracture.rotation_deg");
    // Peaks grow with muscle tone: the largest extend force of each tone, in order.
    let extend = col("qs_peak_a1_extend_n");
    let peak = |row: &Vec<String>| row[extend].parse::<f64>().unwrap();
    assert!(peak(&rows[1]) < peak(&rows[3]) && peak(&rows[3]) < peak(&rows[5]));
    // At half the tone every plan passes; at twice it the pull on the bone passes the
    // monitor's trip level (540 N) and the pre-flight checks refuse the plan, naming it (at the
    // default tone the default's 520 N is within 2 % of it, and a rotation can take it over).
    // A refused plan's budget is still reported.
    for r in &rows[1..] {
        let tone: f64 = r[1].parse().unwrap();
        let passed = r[col("passed")] == "true";
        assert!(passed || r[col("reason")].contains("trip level"), "{r:?}");
        if tone < 1.0 {
            assert!(passed, "{r:?}");
        } else if tone >= 2.0 {
            assert!(!passed, "{r:?}");
        }
        assert!(!r[col("qs_peak_a1_extend_n")].is_empty(), "{r:?}");
    }
    // The dynamic columns are there, empty, for a quasi-static sweep.
    assert!(rows[1][col("dyn_peak_a1_extend_n")].is_empty());
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let a1 = &summary["fidelities"]["quasi_static"]["actuators"]["a1_extend_n"];
    let max = a1["max"].as_f64().unwrap();
    let all: Vec<f64> = rows[1..].iter().map(peak).collect();
    assert_eq!(max, all.iter().copied().fold(0.0, f64::max));
    assert_eq!(a1["share_over_rating"].as_f64(), Some(0.0));
    assert_eq!(
        summary["headline"]["quasi_static"]["largest_extend_force"]["unit"],
        "N"
    );
    assert!(
        summary["timing"]["quasi_static_poses_per_s_per_thread"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    for stem in [
        "peak_vs_muscles_tone_scale",
        "peak_vs_fracture_rotation_deg",
        "step_envelope",
        "exceedance",
    ] {
        let png = std::fs::read(out.join(format!("{stem}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{stem}.png");
        let svg = std::fs::read_to_string(out.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.contains("<svg") && svg.contains("rating"), "{stem}.svg");
    }
    // The HTML report holds every plot inline, the failures by cause and the sweep file.
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let svgs = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "svg")
        })
        .count();
    assert_eq!(html.matches("<svg").count(), svgs);
    assert!(html.contains("trip level") && html.contains("muscles.tone_scale"));
    // The base scenario as it ran, every default filled in.
    assert!(html.contains("Base scenario") && html.contains("[muscles]"));
}

#[test]
fn a_sweep_is_the_same_on_one_thread_and_two_and_when_sharded_and_merged() {
    let dir = tempfile::tempdir().unwrap();
    let file = sweep_file(dir.path(), QUICK);
    let one = dir.path().join("one");
    let two = dir.path().join("two");
    sweep(&file, &one, &["--threads", "1"]);
    sweep(&file, &two, &["--threads", "2"]);
    let full = std::fs::read(one.join("cases.csv")).unwrap();
    assert_eq!(full, std::fs::read(two.join("cases.csv")).unwrap());
    let s1 = dir.path().join("s1");
    let s2 = dir.path().join("s2");
    sweep(&file, &s1, &["--shard", "1/2"]);
    sweep(&file, &s2, &["--shard", "2/2"]);
    assert_eq!(csv_rows(&s1).len(), 4);
    let merged = dir.path().join("merged");
    merge_ok(&[&s1, &s2], &merged);
    assert_eq!(full, std::fs::read(merged.join("cases.csv")).unwrap());
    // The merged sweep has its own report, of all its cases.
    let html = std::fs::read_to_string(merged.join("report.html")).unwrap();
    assert!(html.contains("6 cases:"), "the merged report");
    // A shard missing, or given twice, is refused.
    let lonely = dir.path().join("lonely");
    fails_with(
        &[
            "sweep".as_ref(),
            "merge".as_ref(),
            s1.as_os_str(),
            "--out".as_ref(),
            lonely.as_os_str(),
        ],
        2,
        &["3 of 6 cases are missing", "first: 1, 3, 5"],
    );
    fails_with(
        &[
            "sweep".as_ref(),
            "merge".as_ref(),
            s1.as_os_str(),
            s1.as_os_str(),
            "--out".as_ref(),
            lonely.as_os_str(),
        ],
        2,
        &["case 0 appears in two shards"],
    );
    assert!(!lonely.exists(), "a refused merge writes nothing");
}

/// Merge `shards` into `dir/merged`, expecting a refusal that names `what`.
fn merge_refused(dir: &Path, shards: &[&Path], what: &str) {
    let merged = dir.join("merged");
    let mut args: Vec<&std::ffi::OsStr> = vec!["sweep".as_ref(), "merge".as_ref()];
    args.extend(shards.iter().map(|s| s.as_os_str()));
    args.extend(["--out".as_ref(), merged.as_os_str()]);
    fails_with(&args, 2, &["cannot be merged", what]);
    assert!(!merged.exists(), "a refused merge writes nothing");
}

#[test]
fn regression_merge_joined_shards_run_on_different_bases_or_urdfs() {
    // The fingerprint was the sweep file's text alone: shards run on a base scenario with
    // another muscle tone, or on an edited URDF, were joined without a word.
    let dir = tempfile::tempdir().unwrap();
    let urdf = dir.path().join("robot.urdf");
    let shipped = std::fs::read_to_string(root().join("urdf/robossis.urdf")).unwrap();
    std::fs::write(&urdf, &shipped).unwrap();
    let base = dir.path().join("base.toml");
    let write_base = |tone: f64| {
        std::fs::write(
            &base,
            format!("[robot]\nurdf = \"robot.urdf\"\n[muscles]\ntone_scale = {tone}\n"),
        )
        .unwrap();
    };
    let file = dir.path().join("sweep.toml");
    std::fs::write(
        &file,
        "base = \"base.toml\"\nfidelity = \"quasi_static\"\n[[axis]]\nfield = \"fracture.rotation_deg\"\nvalues = [0, 10]\n",
    )
    .unwrap();
    let shard = |name: &str, k: &str| {
        let out = dir.path().join(name);
        sweep(&file, &out, &["--shard", k]);
        out
    };
    write_base(1.0);
    let a1 = shard("a1", "1/2");
    write_base(1.2);
    let b2 = shard("b2", "2/2");
    merge_refused(dir.path(), &[&a1, &b2], "the base scenario");
    write_base(1.0);
    // The same URDF path, a different moving-ring mass in it.
    std::fs::write(
        &urdf,
        shipped.replacen("<mass value=\"2.5\"/>", "<mass value=\"2.6\"/>", 1),
    )
    .unwrap();
    let c2 = shard("c2", "2/2");
    merge_refused(dir.path(), &[&a1, &c2], "the URDF or mesh files");
}

#[test]
fn dynamic_and_imaging_sweeps_are_the_same_on_any_thread_count_and_sharding() {
    // Both fidelities and the poses from the rendered X-rays: the twin and the detection must
    // be as deterministic as the quasi-static model. A small displacement keeps the plans short.
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("base.toml");
    std::fs::write(
        &base,
        "[fracture]\noverlap_mm = 4\ntranslation_mm = [2, 3]\nangulation_deg = [1, -1]\n[simulation]\nhold_s = 0.2\n",
    )
    .unwrap();
    let file = dir.path().join("sweep.toml");
    std::fs::write(
        &file,
        "base = \"base.toml\"\nfidelity = \"both\"\nestimate_from = \"imaging\"\n[[axis]]\nfield = \"fracture.rotation_deg\"\nvalues = [2, -3]\n",
    )
    .unwrap();
    let one = dir.path().join("one");
    let two = dir.path().join("two");
    sweep(&file, &one, &["--threads", "1"]);
    sweep(&file, &two, &["--threads", "2"]);
    let full = std::fs::read(one.join("cases.csv")).unwrap();
    let rows = csv_rows(&one);
    let col = |name: &str| rows[0].iter().position(|h| h == name).unwrap();
    assert!(
        rows[1..]
            .iter()
            .all(|r| !r[col("dyn_peak_a1_extend_n")].is_empty()),
        "the twin ran in every case"
    );
    assert_eq!(full, std::fs::read(two.join("cases.csv")).unwrap());
    let s1 = dir.path().join("s1");
    let s2 = dir.path().join("s2");
    sweep(&file, &s1, &["--shard", "1/2", "--threads", "1"]);
    sweep(&file, &s2, &["--shard", "2/2", "--threads", "2"]);
    let merged = dir.path().join("merged");
    merge_ok(&[&s1, &s2], &merged);
    assert_eq!(full, std::fs::read(merged.join("cases.csv")).unwrap());
}

#[test]
fn a_failing_case_is_a_row_with_its_reason() {
    let dir = tempfile::tempdir().unwrap();
    // A negative tone is refused by the muscle model; an 85 deg axial rotation by the swing
    // ratings (the plan checks); the default case passes.
    let file = sweep_file(
        dir.path(),
        r#"
fidelity = "quasi_static"
[[axis]]
field = "muscles.tone_scale"
values = [-1.0, 1.0]
[[axis]]
field = "fracture.rotation_deg"
values = [12.0, 85.0]
"#,
    );
    let out = dir.path().join("out");
    let text = sweep(&file, &out, &[]);
    assert!(text.contains("4 cases: 1 passed, 3 failed"), "{text}");
    let rows = csv_rows(&out);
    let col = |name: &str| rows[0].iter().position(|h| h == name).unwrap();
    assert!(rows[1][col("reason")].contains("muscle"), "{:?}", rows[1]);
    assert_eq!(rows[3][col("passed")], "true");
    assert!(
        rows[4][col("reason")].contains("plan refused"),
        "{:?}",
        rows[4]
    );
    // The refused plan still has its quasi-static budget: how far over the rating it is.
    let swing: f64 = rows[4][col("qs_peak_a2_swing_n_m")].parse().unwrap();
    assert!(swing > 0.0);
}

#[test]
fn bad_sweep_files_are_refused_with_where_and_what() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cases: [(&str, &[&str]); 6] = [
        (
            "[[axis]]\nfield = \"muscles.tone\"\nvalues = [1.0]\n",
            &["axis 1 (muscles.tone)", "no field \"tone\"", "tone_scale"],
        ),
        (
            "[[axis]]\nfield = \"fracture.translation_mm[5]\"\nvalues = [1.0]\n",
            &["has 2 elements"],
        ),
        (
            "[[axis]]\nfield = \"muscles.tone_scale\"\nrange = [0, 1]\n",
            &["give exactly one of"],
        ),
        (
            "[[axis]]\nfield = \"muscles.tone_scale\"\ndistribution = { kind = \"uniform\", min = 0, max = 1 }\n",
            &["no [random] section"],
        ),
        ("fidelty = \"both\"\n", &["sweep.toml:2:1", "fidelity"]),
        (
            "[[axis]]\nfield = \"plan.triangulation\"\nvalues = [1.0]\n",
            &["does not fit", "\"perspective\""],
        ),
    ];
    for (body, needles) in cases {
        let file = sweep_file(dir.path(), body);
        fails_with(
            &[
                "sweep".as_ref(),
                file.as_os_str(),
                "--out".as_ref(),
                out.as_os_str(),
            ],
            2,
            needles,
        );
    }
    fails_with(
        &[
            "sweep".as_ref(),
            sweep_file(dir.path(), QUICK).as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--shard".as_ref(),
            "3/2".as_ref(),
        ],
        2,
        &["1 <= K <= N"],
    );
    assert!(!out.exists(), "nothing is written for a refused sweep");
}

#[test]
fn every_shipped_sweep_file_loads() {
    let dir = root().join("scenarios/sweeps");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let text = run_ok(&["sweep".as_ref(), path.as_os_str(), "--dry-run".as_ref()]);
            assert!(text.contains("cases"), "{text}");
            count += 1;
        }
    }
    assert!(count >= 2);
}

#[test]
fn regression_the_accuracy_sweep_lost_50_of_120_cases_to_the_obliquity_range() {
    // The scenario ranges allowed fracture.obliquity_deg from 0 to 60 while the anatomy takes
    // either tilt (|obliquity| <= 60) and the shipped reduction_accuracy sweep draws -30 to 30:
    // 50 of its cases were refused only after the run. Negative obliquities are valid now, and
    // the dry run warns of draws that leave a field's range (they still run, as rows with
    // their reason).
    let dir = tempfile::tempdir().unwrap();
    let ok = sweep_file(
        dir.path(),
        "description = \"either tilt\"\nfidelity = \"quasi_static\"\n[random]\nsamples = 4\nseed = 1\n[[axis]]\nfield = \"fracture.obliquity_deg\"\ndistribution = { kind = \"uniform\", min = -30, max = 30 }\n",
    );
    let text = run_ok(&["sweep".as_ref(), ok.as_os_str(), "--dry-run".as_ref()]);
    assert!(!text.contains("not valid scenarios"), "{text}");
    let shipped = root().join("scenarios/sweeps/reduction_accuracy.toml");
    let text = run_ok(&["sweep".as_ref(), shipped.as_os_str(), "--dry-run".as_ref()]);
    assert!(!text.contains("not valid scenarios"), "{text}");
    let bad = sweep_file(
        dir.path(),
        "description = \"too steep\"\nfidelity = \"quasi_static\"\n[random]\nsamples = 4\nseed = 1\n[[axis]]\nfield = \"fracture.obliquity_deg\"\ndistribution = { kind = \"uniform\", min = 61, max = 70 }\n",
    );
    let text = run_ok(&["sweep".as_ref(), bad.as_os_str(), "--dry-run".as_ref()]);
    for needle in [
        "4 of 4 cases are not valid scenarios",
        "fracture.obliquity_deg",
        "allowed is -60 to 60",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in: {text}");
    }
}
