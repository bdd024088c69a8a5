//! `robossis run --spawn` and `--connect`: a missing viewer is reported quickly, with what to
//! do, after the report and the recording are written (nothing is lost, nothing waits). The
//! positive `--connect` case runs against a real rerun server in tests/python/test_recording.py.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;
use std::time::Instant;

fn robossis() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robossis"))
}

fn run_with(dir: &std::path::Path, extra: &[&str], rerun: Option<&str>) -> std::process::Output {
    let mut c = robossis();
    // A scenario inside its tolerance (exit 0), so that the viewer alone decides the code.
    let scenario =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/cylinder_shaft.toml");
    c.arg("run")
        .arg(scenario)
        .args(["--quiet", "--report"])
        .arg(dir.join("r.json"))
        .arg("--rrd")
        .arg(dir.join("r.rrd"))
        .args(extra);
    if let Some(program) = rerun {
        c.env("ROBOSSIS_RERUN", program);
    }
    c.output().unwrap()
}

#[test]
fn connect_to_nothing_fails_fast_and_keeps_the_files() {
    let dir = tempfile::tempdir().unwrap();
    // A port nobody listens on: bind one, then free it.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let start = Instant::now();
    let out = run_with(dir.path(), &["--connect", &url], None);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("nothing listens") && stderr.contains("rerun --serve-grpc"));
    // The summary is kept, on standard output; the failure is the last line, on standard error.
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("final error"),
        "the summary is kept: {stdout}"
    );
    assert!(!stderr.contains("final error"), "{stderr}");
    assert!(dir.path().join("r.json").exists() && dir.path().join("r.rrd").exists());
    // The run itself takes some 8 s; waiting on the absent viewer would add far more.
    assert!(start.elapsed().as_secs() < 60);
    let bad = run_with(dir.path(), &["--connect", "localhost"], None);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("rerun+http://HOST:PORT/proxy"));
}

#[test]
fn spawn_starts_the_viewer_on_the_recording_or_says_how_to_install_it() {
    let dir = tempfile::tempdir().unwrap();
    let missing = run_with(dir.path(), &["--spawn"], Some("/nonexistent/rerun"));
    let stderr = String::from_utf8_lossy(&missing.stderr);
    assert_eq!(missing.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("pip install rerun-sdk==0.36.3"), "{stderr}");
    assert!(dir.path().join("r.rrd").exists());
    // A stand-in viewer that records what it was asked to open.
    let log = dir.path().join("opened.txt");
    let fake = dir.path().join("fake-rerun.sh");
    std::fs::write(
        &fake,
        format!("#!/bin/sh\necho \"$1\" > {}\n", log.display()),
    )
    .unwrap();
    std::process::Command::new("chmod")
        .arg("+x")
        .arg(&fake)
        .status()
        .unwrap();
    let ok = run_with(dir.path(), &["--spawn"], Some(fake.to_str().unwrap()));
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("viewer started on"));
    for _ in 0..50 {
        if log.exists() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let opened = std::fs::read_to_string(&log).unwrap();
    assert!(opened.trim().ends_with("r.rrd"), "{opened}");
}
