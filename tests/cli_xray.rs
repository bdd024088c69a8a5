//! End-to-end tests of `robossis xray` and of scenario files: render, detect, locate on the
//! default scenario; bad inputs exit 2 with one message naming the file and the problem.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::Command;

fn robossis() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robossis"))
}

/// Render a shipped scenario's two views (`None`: the built-in default) into `dir`.
fn render_scenario(scenario: Option<&str>, dir: &Path) {
    let path = scenario.map(|name| {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(name)
    });
    render_file(path.as_deref(), dir);
}

/// Render a scenario file's two views (`None`: the built-in default) into `dir`.
fn render_file(scenario: Option<&Path>, dir: &Path) {
    let mut c = robossis();
    c.args(["xray", "render"]);
    if let Some(path) = scenario {
        c.arg(path);
    }
    let out = c.arg("--out").arg(dir).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A JSON array of numbers.
fn numbers(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn json_of(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn render(dir: &Path) {
    render_scenario(None, dir);
}

/// Each located axis against the sidecar's truth: (direction error deg, end point error mm).
fn axis_errors(dir: &Path) -> Vec<(f64, f64)> {
    let loc = json_of(
        &robossis()
            .args(["xray", "locate", "--json", "-"])
            .arg(dir.join("view1.png"))
            .arg(dir.join("view2.png"))
            .output()
            .unwrap(),
    );
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("view1.json")).unwrap()).unwrap();
    ["proximal", "distal"]
        .iter()
        .map(|fragment| {
            let p = numbers(&loc[fragment]["point_mm"]);
            let t = numbers(&truth["truth"][fragment]["point_mm"]);
            let err =
                ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2)).sqrt();
            let d = numbers(&loc[fragment]["direction"]);
            let td = numbers(&truth["truth"][fragment]["direction"]);
            let cos = d[0] * td[0] + d[1] * td[1] + d[2] * td[2];
            (cos.min(1.0).acos().to_degrees(), err)
        })
        .collect()
}

#[test]
fn the_mesh_femur_is_located_without_a_gross_failure() {
    // On the gait2392 femur (the default) the axes are not yet at the 0.5 deg target (see the
    // README); a gross failure (over 5 deg or 10 mm) is a regression.
    let dir = tempfile::tempdir().unwrap();
    render(dir.path());
    for (deg, mm) in axis_errors(dir.path()) {
        assert!(deg < 5.0 && mm < 10.0, "{deg} deg, {mm} mm");
    }
}

#[test]
fn render_detect_locate_on_the_idealized_cylinder() {
    let dir = tempfile::tempdir().unwrap();
    render_scenario(Some("cylinder_shaft.toml"), dir.path());
    for k in [1, 2] {
        assert!(dir.path().join(format!("view{k}.png")).exists());
        let side: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join(format!("view{k}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(side["projection"], "perspective");
        assert!(side["truth"]["theta_deg"].is_number());
    }
    let overlay = dir.path().join("overlay.png");
    let det = json_of(
        &robossis()
            .args(["xray", "detect", "--json", "-"])
            .arg(dir.path().join("view2.png"))
            .arg("--overlay")
            .arg(&overlay)
            .output()
            .unwrap(),
    );
    let theta = det["theta_deg"].as_f64().unwrap();
    assert!((theta - 45.0).abs() < 0.45, "theta {theta}");
    assert!(
        det["theta_paper_deg"].as_f64().unwrap() < 42.0,
        "the paper's formula is off by the thickness"
    );
    assert!(overlay.exists());
    for (deg, mm) in axis_errors(dir.path()) {
        assert!(mm < 3.0, "end {mm} mm off");
        assert!(deg < 1.0, "direction {deg} deg off");
    }
}

fn fails_with(args: &[&std::ffi::OsStr], needles: &[&str]) {
    let out = robossis().args(args).output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8(out.stderr).unwrap();
    for n in needles {
        assert!(err.contains(n), "missing {n:?} in {err}");
    }
}

#[test]
fn bad_inputs_exit_2_and_an_image_without_a_coin_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    render(dir.path());
    let os = |s: &str| std::ffi::OsString::from(s);
    // No sidecar.
    std::fs::copy(dir.path().join("view1.png"), dir.path().join("alone.png")).unwrap();
    let alone = dir.path().join("alone.png");
    fails_with(
        &[&os("xray"), &os("detect"), alone.as_os_str()],
        &["alone.json", "sidecar"],
    );
    // Wrong bit depth.
    let eight = dir.path().join("eight.png");
    image::GrayImage::new(1024, 1024).save(&eight).unwrap();
    std::fs::copy(dir.path().join("view1.json"), dir.path().join("eight.json")).unwrap();
    fails_with(
        &[&os("xray"), &os("detect"), eight.as_os_str()],
        &["eight.png", "16-bit"],
    );
    // Not an image.
    let junk = dir.path().join("junk.png");
    std::fs::write(&junk, b"not a png").unwrap();
    std::fs::copy(dir.path().join("view1.json"), dir.path().join("junk.json")).unwrap();
    fails_with(
        &[&os("xray"), &os("detect"), junk.as_os_str()],
        &["junk.png", "not a readable image"],
    );
    // No coin: an empty (open-beam) image.
    let blank = dir.path().join("blank.png");
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(1024, 1024, image::Luma([60000]))
        .save(&blank)
        .unwrap();
    std::fs::copy(dir.path().join("view1.json"), dir.path().join("blank.json")).unwrap();
    // A readable image in which the coin is not found is a failed check (exit 1), as in
    // `robossis run`, not bad input.
    let out = robossis()
        .args(["xray", "detect", "--json", "-"])
        .arg(&blank)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("blank.png") && stderr.contains("no coin"),
        "{stderr}"
    );
    // A sidecar whose size is not the image's, and a truncated PNG.
    let side = std::fs::read_to_string(dir.path().join("view1.json"))
        .unwrap()
        .replace("\"width_px\": 1024", "\"width_px\": 1000");
    std::fs::copy(dir.path().join("view1.png"), dir.path().join("sized.png")).unwrap();
    std::fs::write(dir.path().join("sized.json"), side).unwrap();
    let sized = dir.path().join("sized.png");
    fails_with(
        &[&os("xray"), &os("detect"), sized.as_os_str()],
        &["sized.png", "1024x1024", "1000x1024"],
    );
    let bytes = std::fs::read(dir.path().join("view1.png")).unwrap();
    let cut = dir.path().join("cut.png");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::copy(dir.path().join("view1.json"), dir.path().join("cut.json")).unwrap();
    fails_with(
        &[&os("xray"), &os("detect"), cut.as_os_str()],
        &["cut.png", "not a readable image"],
    );
    // Two views of the same angle cannot be triangulated.
    let v1 = dir.path().join("view1.png");
    fails_with(
        &[&os("xray"), &os("locate"), v1.as_os_str(), v1.as_os_str()],
        &["cannot triangulate", "apart"],
    );
    // Views of two different coins.
    let v2 = dir.path().join("view2.png");
    let side = std::fs::read_to_string(dir.path().join("view2.json"))
        .unwrap()
        .replace("\"diameter_mm\": 24.26", "\"diameter_mm\": 21.0");
    std::fs::copy(&v2, dir.path().join("other.png")).unwrap();
    std::fs::write(dir.path().join("other.json"), side).unwrap();
    let other = dir.path().join("other.png");
    fails_with(
        &[
            &os("xray"),
            &os("locate"),
            v1.as_os_str(),
            other.as_os_str(),
        ],
        &["disagree on the marker size"],
    );
    // A scenario with an unknown field names the line, the column and the closest field.
    let scenario = dir.path().join("typo.toml");
    std::fs::write(
        &scenario,
        "[fracture]\noverlap_mm = 10.0\nrotaton_deg = 5.0\n",
    )
    .unwrap();
    fails_with(
        &[
            &os("xray"),
            &os("render"),
            scenario.as_os_str(),
            &os("--out"),
            dir.path().as_os_str(),
        ],
        &[
            "typo.toml:3:1",
            "unknown field `rotaton_deg`",
            "did you mean `rotation_deg`?",
        ],
    );
    // A face-on view with a C-arm that does not report its angle: the coin alone cannot give it.
    std::fs::write(
        &scenario,
        "[carm]\nangle_readout = \"none\"\nview_angles_deg = [0.0, 45.0]\n",
    )
    .unwrap();
    fails_with(
        &[
            &os("xray"),
            &os("render"),
            scenario.as_os_str(),
            &os("--out"),
            dir.path().as_os_str(),
        ],
        &[
            "view_angles_deg[0]",
            "at least 1 degree",
            "angle_readout = \"reported\"",
        ],
    );
}

#[test]
fn every_shipped_scenario_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(
                text.starts_with('#'),
                "{}: first line must say what the scenario shows",
                path.display()
            );
            let scenario: sim::scenario::Scenario =
                toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            sim::Anatomy::new(&scenario.anatomy_spec(sim::FemurShape::Cylinder)).unwrap();
            count += 1;
        }
    }
    assert!(count >= 1);
}

#[test]
fn locate_measures_the_axial_rotation_when_the_pins_are_in_view() {
    let dir = tempfile::tempdir().unwrap();
    render_scenario(Some("default.toml"), dir.path());
    let out = robossis()
        .args(["xray", "locate", "--json", "-"])
        .arg(dir.path().join("view1.png"))
        .arg(dir.path().join("view2.png"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["axial_rotation_measured"], true);
    // The scenario's 12 deg malrotation: distal_from_proximal twists by -12 deg about z.
    let q = &v["distal_from_proximal"]["quaternion_xyzw"];
    let (z, w) = (q[2].as_f64().unwrap(), q[3].as_f64().unwrap());
    let mut twist = 2.0 * z.atan2(w).to_degrees();
    if twist > 180.0 {
        twist -= 360.0;
    } else if twist < -180.0 {
        twist += 360.0;
    }
    assert!((twist + 12.0).abs() < 1.0, "twist {twist} deg");
}

#[test]
fn bad_femur_meshes_and_templates_exit_2_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let stl =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("sim/data/femur_r.stl"))
            .unwrap();
    let lines: Vec<&str> = stl.lines().collect();
    // One facet (7 lines) left out: an open surface.
    let open: Vec<&str> = lines[..701].iter().chain(&lines[708..]).copied().collect();
    std::fs::write(dir.path().join("open.stl"), open.join("\n")).unwrap();
    // The same femur written in millimetres.
    let mm: String = lines
        .iter()
        .map(|l| match l.trim().strip_prefix("vertex ") {
            Some(v) => {
                let scaled: Vec<String> = v
                    .split_whitespace()
                    .map(|x| format!("{}", x.parse::<f64>().unwrap() * 1e3))
                    .collect();
                format!("vertex {}\n", scaled.join(" "))
            }
            None => format!("{l}\n"),
        })
        .collect();
    std::fs::write(dir.path().join("mm.stl"), mm).unwrap();
    for (name, text, needles) in [
        (
            "open.toml",
            "[femur]\nmesh = \"open.stl\"\n",
            &["femur.mesh", "open.stl", "not closed"][..],
        ),
        (
            "mm.toml",
            "[femur]\nmesh = \"mm.stl\"\n",
            &["mm.stl", "452.6", "units"][..],
        ),
        (
            "tpl.toml",
            "[plan]\ntemplate_mesh = \"nothere.stl\"\n",
            &["plan.template_mesh", "nothere.stl", "cannot read"][..],
        ),
        (
            "cyl.toml",
            "[femur]\nshape = \"cylinder\"\nmesh = \"open.stl\"\n",
            &["femur.mesh", "cylinder"][..],
        ),
    ] {
        let scenario = dir.path().join(name);
        std::fs::write(&scenario, format!("# {name}\n{text}")).unwrap();
        let report = dir.path().join("r.json");
        fails_with(
            &[
                "run".as_ref(),
                scenario.as_os_str(),
                "--report".as_ref(),
                report.as_os_str(),
            ],
            needles,
        );
        assert!(!report.exists(), "{name}: no report for bad input");
    }
}

/// A calibration shot: the coin alone in air, at the rendered view's geometry and pose.
/// The default view 2's sidecar (rendered into `dir`) and its pose.
fn view2_pose(dir: &Path) -> (imaging::geometry::Sidecar, imaging::ViewPose) {
    render(dir);
    let (_, sidecar) = imaging::io::read_view(&dir.join("view2.png")).unwrap();
    let truth = sidecar.truth.clone().unwrap();
    let theta = truth["theta_deg"].as_f64().unwrap().to_radians();
    let o = numbers(&truth["view_origin_in_marker_mm"]);
    let (s, c) = theta.sin_cos();
    let pose = imaging::ViewPose {
        origin_in_marker: nalgebra::Point3::new(o[0], o[1], o[2]) * 1e-3,
        u: nalgebra::Vector3::new(c, 0.0, -s),
        v: -nalgebra::Vector3::y(),
        w: nalgebra::Vector3::new(s, 0.0, c),
    };
    (sidecar, pose)
}

/// A tube (or a solid cylinder) of one material, m.
fn tube(
    name: &str,
    base: nalgebra::Point3<f64>,
    axis: nalgebra::Vector3<f64>,
    length_radius_inner: [f64; 3],
    material: imaging::Material,
) -> imaging::scene::Body {
    let [length, radius, inner_radius] = length_radius_inner;
    imaging::scene::Body {
        name: name.into(),
        shape: imaging::scene::Cylinder {
            base,
            axis,
            length,
            radius,
            inner_radius,
            cuts: Vec::new(),
        },
        attenuation: imaging::Attenuator::material(material),
        inner_attenuation: imaging::Attenuator::NONE,
    }
}

/// The default view 2 with the coin and, when asked, the proximal fragment alone (a bone tube
/// from its fracture end out of the field), written to `dir/NAME`; the image's proximal end,
/// px.
fn synthetic_view2(dir: &Path, name: &str, with_proximal: bool) -> (std::path::PathBuf, [f64; 2]) {
    let (sidecar, pose) = view2_pose(dir);
    let truth = sidecar.truth.clone().unwrap();
    let end = numbers(&truth["proximal"]["point_mm"]);
    let distally = numbers(&truth["proximal"]["direction"]);
    let end = nalgebra::Point3::new(end[0], end[1], end[2]) * 1e-3;
    let marker = sidecar.geometry.marker;
    let mut bodies = vec![tube(
        "coin",
        nalgebra::Point3::new(0.0, 0.0, -0.5e-3 * marker.thickness_mm),
        nalgebra::Vector3::z(),
        [1e-3 * marker.thickness_mm, 0.5e-3 * marker.diameter_mm, 0.0],
        imaging::Material::Cupronickel,
    )];
    if with_proximal {
        bodies.push(tube(
            "proximal",
            end,
            -nalgebra::Vector3::new(distally[0], distally[1], distally[2]),
            [0.4, 0.0135, 0.0055],
            imaging::Material::CorticalBone,
        ));
    }
    let scene = imaging::scene::Scene {
        bodies,
        meshes: Vec::new(),
    };
    let image = imaging::render(
        &scene,
        &sidecar.geometry,
        &pose,
        &imaging::RenderOptions::default(),
    );
    let path = dir.join(name);
    imaging::io::write_view(&path, &image, &sidecar).unwrap();
    (path, pose.project(&sidecar.geometry, &end).unwrap())
}

fn coin_only_view(dir: &Path) -> std::path::PathBuf {
    synthetic_view2(dir, "coin.png", false).0
}

#[test]
fn detect_reports_a_lone_fragment_and_exits_by_the_side_needed() {
    let dir = tempfile::tempdir().unwrap();
    let (lone, end_px) = synthetic_view2(dir.path(), "lone.png", true);
    let detect = |need: &str| {
        robossis()
            .args(["xray", "detect", "--json", "-", "--need", need])
            .arg(&lone)
            .output()
            .unwrap()
    };
    let out = detect("proximal");
    let report = json_of(&out);
    let found = &report["lone_fragment"];
    assert_eq!(found["fragment"], "proximal", "{report}");
    let end = numbers(&found["end_px"]);
    let off = (end[0] - end_px[0]).hypot(end[1] - end_px[1]);
    assert!(off < 3.0, "the end {off:.2} px off");
    assert!(report.get("fragments").is_none());
    // Both fragments, or the distal one, are not there: exit 1, naming what is missing.
    for need in ["fragments", "distal", "all"] {
        let out = detect(need);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "--need {need}: {stderr}");
        assert!(stderr.contains("found 1 bone fragment"), "{stderr}");
    }
    assert!(String::from_utf8_lossy(&detect("distal").stderr).contains("not the distal one"),);
}

#[test]
fn regression_overlapping_fragments_were_refused_as_found_1_bone_fragment() {
    // The mesh femur's fragments 30 mm side by side with 30 mm of overlap: in view 2 they are
    // one shape that is not separated. The refusal names the fragment and why.
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("overlap.toml");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/default.toml"),
    )
    .unwrap()
    .replace("overlap_mm = 20.0", "overlap_mm = 30.0")
    .replace(
        "translation_mm = [10.0, 28.0]",
        "translation_mm = [30.0, 0.0]",
    );
    std::fs::write(&scenario, text).unwrap();
    render_file(Some(&scenario), dir.path());
    let out = robossis()
        .args(["xray", "detect", "--json", "-"])
        .arg(dir.path().join("view2.png"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("view2.png")
            && stderr.contains("fracture end was not found")
            && stderr.contains("cannot be separated"),
        "{stderr}"
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(report.get("lone_fragment").is_none(), "{report}");
    assert!(
        report["theta_deg"].as_f64().is_some(),
        "the coin is still reported"
    );
}

#[test]
fn detect_reports_what_it_finds_and_exits_by_what_is_needed() {
    let dir = tempfile::tempdir().unwrap();
    let coin = coin_only_view(dir.path());
    // A calibration shot: the angle and the scale, the fragments listed as not found.
    let out = robossis()
        .args(["xray", "detect", "--json", "-", "--need", "coin"])
        .arg(&coin)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report = json_of(&out);
    let theta = report["theta_deg"].as_f64().unwrap();
    assert!((theta - 45.0).abs() < 0.45, "theta {theta}");
    assert!(report["marker"]["arc_coverage"].as_f64().unwrap() > 0.99);
    assert!(report["marker"]["theta_sigma_deg"].as_f64().unwrap() > 0.0);
    assert!(report.get("fragments").is_none());
    let refusals = report["refusals"].as_array().unwrap();
    assert_eq!(refusals.len(), 1);
    assert_eq!(refusals[0]["item"], "fragments");
    // Asked for everything (the default), the same report and exit 1 naming the view and the
    // missing item.
    let out = robossis()
        .args(["xray", "detect", "--json", "-"])
        .arg(&coin)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("coin.png") && stderr.contains("bone fragment"),
        "{stderr}"
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["theta_deg"].as_f64(), Some(theta));
    let out = robossis()
        .args(["xray", "detect", "--json", "-", "--need", "fragments"])
        .arg(&coin)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let out = robossis()
        .args(["xray", "detect", "--json", "-", "--need", "proximal"])
        .arg(&coin)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    // A full view meets every need, with every quality figure reported.
    let full = dir.path().join("view2.png");
    for need in ["coin", "fragments", "all", "proximal", "distal"] {
        let out = robossis()
            .args(["xray", "detect", "--json", "-", "--need", need])
            .arg(&full)
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "--need {need}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let report = json_of(&out);
        assert!(report["refusals"].as_array().unwrap().is_empty());
        for side in ["proximal", "distal"] {
            let f = &report["fragments"][side];
            assert!(f["samples"].as_u64().unwrap() > 5 && f["rms_px"].as_f64().unwrap() >= 0.0);
            assert!(f["fit_length_px"].as_f64().unwrap() > 0.0);
        }
    }
}

#[test]
fn regression_scatter_gave_a_fracture_end_28_mm_off_with_exit_0() {
    // At a scatter-to-primary ratio of 0.1 the distal centreline of view 1 was fitted to a
    // ribbon 29 px wide where this image shows an 80 px shaft, and `locate` put the distal end 28
    // mm off with exit 0; then it was refused. With the scatter estimate subtracted before the
    // fragments are segmented it is answered, and within the gross-failure limits
    // (5 deg, 10 mm) of the truth; an answer beyond them would fail here.
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("scatter.toml");
    std::fs::write(&scenario, "[carm]\nscatter_to_primary = 0.1\n").unwrap();
    let out = robossis()
        .args(["xray", "render"])
        .arg(&scenario)
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = robossis()
        .args(["xray", "locate", "--json", "-"])
        .arg(dir.path().join("view1.png"))
        .arg(dir.path().join("view2.png"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let located: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let sidecar: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("view1.json")).unwrap())
            .unwrap();
    let vector = |v: &serde_json::Value| {
        nalgebra::Vector3::new(
            v[0].as_f64().unwrap(),
            v[1].as_f64().unwrap(),
            v[2].as_f64().unwrap(),
        )
    };
    for fragment in ["proximal", "distal"] {
        let (d, p) = (
            vector(&located[fragment]["direction"]),
            vector(&located[fragment]["point_mm"]),
        );
        let truth = &sidecar["truth"][fragment];
        let (td, tp) = (vector(&truth["direction"]), vector(&truth["point_mm"]));
        let angle = d
            .normalize()
            .dot(&td.normalize())
            .abs()
            .min(1.0)
            .acos()
            .to_degrees();
        let off = (p - tp).norm();
        assert!(
            angle < 5.0 && off < 10.0,
            "{fragment}: {angle:.2} deg, {off:.2} mm from the truth"
        );
    }
}

#[test]
fn detect_and_locate_print_a_short_summary_and_the_json_on_request() {
    // `xray detect` printed the whole detection, its 180 outline points included: over 400
    // lines for one view. A person now reads a few lines with the figures; the record goes to
    // `--json FILE`, or to standard output with `--json -`.
    let dir = tempfile::tempdir().unwrap();
    render_scenario(Some("default.toml"), dir.path());
    let (v1, v2) = (dir.path().join("view1.png"), dir.path().join("view2.png"));
    let stdout = |args: &[&std::ffi::OsStr]| {
        let out = robossis().args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let os = std::ffi::OsStr::new;
    let file = dir.path().join("detect.json");
    let summary = stdout(&[
        os("xray"),
        os("detect"),
        v1.as_os_str(),
        os("--json"),
        file.as_os_str(),
    ]);
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    let piped: serde_json::Value = serde_json::from_str(&stdout(&[
        os("xray"),
        os("detect"),
        v1.as_os_str(),
        os("--json"),
        os("-"),
    ]))
    .unwrap();
    assert_eq!(record, piped);
    assert_eq!(summary, stdout(&[os("xray"), os("detect"), v1.as_os_str()]));
    assert!(summary.lines().count() <= 8, "{summary}");
    // The figures are the record's, to the summary's decimals.
    let theta = format!(
        "view angle {:.2} deg",
        record["theta_deg"].as_f64().unwrap()
    );
    let scale = format!("{:.4} mm/px", record["scale_mm_per_px"].as_f64().unwrap());
    for part in [
        theta.as_str(),
        scale.as_str(),
        "proximal shaft",
        "distal shaft",
        "pins: 2 on the proximal fragment, 2 on the distal",
    ] {
        assert!(summary.contains(part), "{part:?} not in {summary}");
    }
    let located = stdout(&[os("xray"), os("locate"), v1.as_os_str(), v2.as_os_str()]);
    let record: serde_json::Value = serde_json::from_str(&stdout(&[
        os("xray"),
        os("locate"),
        v1.as_os_str(),
        v2.as_os_str(),
        os("--json"),
        os("-"),
    ]))
    .unwrap();
    assert!(located.lines().count() <= 6, "{located}");
    let across = format!(
        "uncertain by {:.2} mm across",
        record["uncertainty"]["distal"]["across_mm"]
            .as_f64()
            .unwrap()
    );
    for part in [
        "perspective triangulation",
        "proximal axis: through",
        across.as_str(),
        "distal from proximal",
    ] {
        assert!(located.contains(part), "{part:?} not in {located}");
    }
}
