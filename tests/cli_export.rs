//! End-to-end tests of `robossis export mjcf`, `export trajectory`, `export xray-scene` and
//! `run --csv`: what the MuJoCo and gVirtualXray cross-checks (tests/mujoco, tests/gvxr) read.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

fn robossis() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robossis"))
}

#[test]
fn mjcf_export_writes_the_model_and_its_sidecar() {
    let dir = tempfile::tempdir().unwrap();
    let xml = dir.path().join("model.xml");
    let out = robossis()
        .args(["export", "mjcf", "--out"])
        .arg(&xml)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&xml).unwrap();
    for needle in [
        "<freejoint",
        "<connect name=\"arm1_ball\"",
        "<position name=\"arm3_extend\"",
        "type=\"slide\"",
        "armature=\"0.02\"",
        "rect_fem_r_insertion",
    ] {
        assert!(text.contains(needle), "missing {needle}");
    }
    let side: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("model.json")).unwrap()).unwrap();
    assert_eq!(side["actuators"].as_array().unwrap().len(), 6);
    // The muscles spanning the default fracture at their sites on the gait2392 femur.
    let spec =
        sim::scenario::Scenario::default().anatomy_spec(sim::FemurShape::gait2392().unwrap());
    let anatomy = sim::Anatomy::new(&spec).unwrap();
    let names: Vec<&str> = side["muscles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    let expected: Vec<&str> = anatomy
        .muscles
        .muscles
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(names, expected);
    assert!(names.contains(&"rect_fem_r") && names.contains(&"add_mag3_r"));
    // MuJoCo steps at its own substep (`export mjcf --substeps`, 0.1 ms by default), not the
    // twin's: the test held them equal while the impulse arms' 20 substeps were the default.
    let options = sim::TwinOptions::default();
    assert_eq!(
        side["timestep_s"].as_f64(),
        Some(options.dt_s / sim::export::MUJOCO_SUBSTEPS as f64)
    );
}

#[test]
fn mjcf_export_refuses_compliant_pins() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("pins.toml");
    std::fs::write(&scenario, "[pins]\ncompliant = true\n").unwrap();
    let out = robossis()
        .args(["export", "mjcf"])
        .arg(&scenario)
        .arg("--out")
        .arg(dir.path().join("m.xml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("compliant pins"));
    assert!(!dir.path().join("m.xml").exists());
}

#[test]
fn the_trajectory_and_the_twin_series_have_the_same_steps() {
    let dir = tempfile::tempdir().unwrap();
    let traj = dir.path().join("traj.csv");
    let twin = dir.path().join("twin.csv");
    let ok = |c: &mut Command| {
        let out = c.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    ok(robossis()
        .args(["export", "trajectory"])
        .arg(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/cylinder_shaft.toml"))
        .arg("--out")
        .arg(&traj));
    ok(robossis()
        .args(["run"])
        .arg(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/cylinder_shaft.toml"))
        .args(["--quiet", "--csv"])
        .arg(&twin)
        .arg("--report")
        .arg(dir.path().join("r.json"))
        .arg("--rrd")
        .arg(dir.path().join("r.rrd")));
    let traj = std::fs::read_to_string(traj).unwrap();
    let twin = std::fs::read_to_string(twin).unwrap();
    assert_eq!(traj.lines().count(), twin.lines().count());
    let header: Vec<&str> = twin.lines().next().unwrap().split(',').collect();
    assert_eq!(header.len(), 1 + 7 + 6 + 6 + 2);
    assert!(header.contains(&"arm2_extend_effort_n"));
    // The setpoints the twin reports are the trajectory's, row by row (row 1, t = 0, is the
    // settled start, held at the inverse kinematics of home).
    for (t, w) in traj.lines().zip(twin.lines()).skip(2).step_by(997) {
        let t: Vec<f64> = t.split(',').map(|x| x.parse().unwrap()).collect();
        let w: Vec<f64> = w.split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(t[0], w[0], "same instants");
        assert_eq!(&t[1..7], &w[8..14], "same setpoints at t = {}", t[0]);
    }
}

#[test]
fn xray_scene_export_writes_closed_meshes_and_the_c_arm_rig() {
    let dir = tempfile::tempdir().unwrap();
    let out = robossis()
        .args(["export", "xray-scene", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let scene: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("scene.json")).unwrap()).unwrap();
    let bodies = scene["bodies"].as_array().unwrap();
    let names: Vec<&str> = bodies.iter().map(|b| b["name"].as_str().unwrap()).collect();
    // The default scenario: thigh, coin, four pins, two fragments with their canals.
    assert_eq!(bodies.len(), 10, "{names:?}");
    for body in bodies {
        let file = dir.path().join(body["file"].as_str().unwrap());
        let mesh = imaging::TriangleMesh::from_stl(&std::fs::read(&file).unwrap(), "export")
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert!(mesh.is_closed(), "{} is closed", body["name"]);
        if body["name"] == "coin" {
            // Written in mm, read as m: the coin of the default scenario, 24.26 x 1.75 mm.
            let exact = std::f64::consts::PI * 12.13f64.powi(2) * 1.75;
            assert!((mesh.volume_m3() / exact - 1.0).abs() < 1e-4);
            assert_eq!(
                body["mu_per_m"].as_f64(),
                Some(imaging::scene::mu::CUPRONICKEL)
            );
        }
    }
    let scenario = sim::scenario::Scenario::default();
    for view in scene["views"].as_array().unwrap() {
        let v3 = |key: &str| {
            let a: Vec<f64> = view[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            nalgebra::Vector3::new(a[0], a[1], a[2])
        };
        let (u, v) = (v3("u"), v3("v"));
        let beam = v3("detector_centre_mm") - v3("source_mm");
        assert!((beam.norm() - scenario.carm.source_to_detector_mm).abs() < 1e-9);
        assert!(u.dot(&v).abs() < 1e-12 && u.dot(&beam).abs() < 1e-9 && v.dot(&beam).abs() < 1e-9);
    }
}

#[test]
fn xray_scene_export_refuses_the_cut_cylinder_femur() {
    let dir = tempfile::tempdir().unwrap();
    let out = robossis()
        .args([
            "export",
            "xray-scene",
            "scenarios/cylinder_shaft.toml",
            "--out",
        ])
        .arg(dir.path())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("proximal fragment") && stderr.contains("femur.shape"),
        "{stderr}"
    );
    assert!(!dir.path().join("scene.json").exists());
}
