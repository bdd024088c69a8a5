//! Every way a URDF can fail to describe the 3-RRPS robot gives an error that names the
//! element, its line and what is wrong; the shipped file's inertias match its stated geometry.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use robot_model::{ModelError, ROBOSSIS_URDF, RobotModel};

/// Replace exactly one occurrence of `from` in the shipped URDF.
fn mutated(from: &str, to: &str) -> String {
    assert_eq!(
        ROBOSSIS_URDF.matches(from).count(),
        1,
        "pattern {from:?} must be unique"
    );
    ROBOSSIS_URDF.replacen(from, to, 1)
}

fn line_of(text: &str, needle: &str) -> u32 {
    let offset = text.find(needle).expect("needle present");
    text[..offset].matches('\n').count() as u32 + 1
}

/// Compile and expect `ModelError::Invalid`; return (element, line, problem).
fn invalid(text: &str) -> (String, u32, String) {
    match RobotModel::from_urdf_str(text) {
        Err(ModelError::Invalid {
            element,
            line,
            problem,
        }) => (element, line, problem),
        Err(other) => panic!("expected an Invalid error, got {other}"),
        Ok(_) => panic!("expected an error, the URDF compiled"),
    }
}

#[test]
fn shipped_urdf_compiles() {
    let m = RobotModel::robossis().unwrap();
    assert_eq!(m.arms.len(), 3);
    assert_eq!(m.fixed_ring_link, "fixed_ring");
    assert_eq!(m.moving_ring_link, "moving_ring");
    let names: Vec<_> = m.actuators().iter().map(|j| j.name.clone()).collect();
    assert_eq!(
        names,
        [
            "arm1_swing",
            "arm1_extend",
            "arm2_swing",
            "arm2_extend",
            "arm3_swing",
            "arm3_extend"
        ]
    );
    assert!((m.characteristic_length_m - 0.2).abs() < 1e-12);
    assert!((m.moving_mass_kg() - (2.5 + 3.0 * (0.1 + 0.8 + 0.5))).abs() < 1e-12);
}

#[test]
fn malformed_xml_reports_line_and_column() {
    let text = mutated(
        "<joint name=\"arm2_tilt\" type=\"revolute\">",
        "<joint name=\"arm2_tilt\" type=\"revolute\"",
    );
    match RobotModel::from_urdf_str(&text) {
        Err(ModelError::Xml { line, .. }) => {
            let expected = line_of(&text, "<joint name=\"arm2_tilt\"");
            assert!(
                (expected..expected + 3).contains(&line),
                "line {line}, joint at {expected}"
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn missing_required_attribute_is_a_urdf_error() {
    let text = mutated(
        "<limit lower=\"-0.08\" upper=\"0.14\" effort=\"1500\" velocity=\"0.01\"/>\n  </joint>\n  <link name=\"arm2_cardan\">",
        "<limit lower=\"-0.08\" upper=\"0.14\" effort=\"1500\"/>\n  </joint>\n  <link name=\"arm2_cardan\">",
    );
    assert!(matches!(
        RobotModel::from_urdf_str(&text),
        Err(ModelError::Urdf { .. })
    ));
}

#[test]
fn missing_joint_names_the_orphaned_link() {
    let start = ROBOSSIS_URDF.find("<joint name=\"arm2_tilt\"").unwrap();
    let end = start + ROBOSSIS_URDF[start..].find("</joint>").unwrap() + "</joint>".len();
    let text = format!("{}{}", &ROBOSSIS_URDF[..start], &ROBOSSIS_URDF[end..]);
    let (element, line, problem) = invalid(&text);
    assert_eq!(element, "link \"arm2_cylinder\"");
    assert_eq!(line, line_of(&text, "<link name=\"arm2_cylinder\">"));
    assert!(
        problem.contains("arm 2") && problem.contains("tilt joint is missing"),
        "{problem}"
    );
}

#[test]
fn wrong_joint_type_is_named() {
    let text = mutated(
        "<joint name=\"arm3_extend\" type=\"prismatic\">",
        "<joint name=\"arm3_extend\" type=\"revolute\">",
    );
    let (element, line, problem) = invalid(&text);
    assert_eq!(element, "joint \"arm3_extend\"");
    assert_eq!(line, line_of(&text, "<joint name=\"arm3_extend\""));
    assert!(problem.contains("expected Prismatic"), "{problem}");
}

#[test]
fn arm_that_does_not_reach_the_moving_ring() {
    let from = "<parent link=\"arm2_rod\" xyz=\"0 0 0.28\" rpy=\"0 0 0\"/>";
    let text = mutated(
        from,
        "<parent link=\"arm2_rod\" xyz=\"0 0 0.30\" rpy=\"0 0 0\"/>",
    );
    let (element, line, problem) = invalid(&text);
    assert_eq!(element, "loop_closure \"arm2_ball\"");
    assert_eq!(line, line_of(&text, "<loop_closure name=\"arm2_ball\""));
    assert!(
        problem.contains("does not reach the moving ring") && problem.contains("20.000 mm"),
        "{problem}"
    );
}

#[test]
fn closure_naming_an_unknown_link() {
    let text = mutated("<parent link=\"arm1_rod\"", "<parent link=\"arm1_piston\"");
    let (element, _, problem) = invalid(&text);
    assert_eq!(element, "loop_closure \"arm1_ball\"");
    assert!(
        problem.contains("\"arm1_piston\", which is not declared"),
        "{problem}"
    );
}

#[test]
fn wrong_number_of_closures() {
    let start = ROBOSSIS_URDF
        .find("<loop_closure name=\"arm3_ball\"")
        .unwrap();
    let end =
        start + ROBOSSIS_URDF[start..].find("</loop_closure>").unwrap() + "</loop_closure>".len();
    let text = format!("{}{}", &ROBOSSIS_URDF[..start], &ROBOSSIS_URDF[end..]);
    let (_, _, problem) = invalid(&text);
    assert!(problem.contains("declares 2 <loop_closure>"), "{problem}");
}

#[test]
fn actuated_joint_without_transmission() {
    let text = mutated(
        "<joint name=\"arm2_swing\"><hardwareInterface>",
        "<joint name=\"arm2_tilt\"><hardwareInterface>",
    );
    let (element, _, problem) = invalid(&text);
    // Either joint may be reported first: the tilt now driven, or the swing left undriven.
    assert!(
        element == "joint \"arm2_swing\"" || element == "joint \"arm2_tilt\"",
        "{element}"
    );
    assert!(problem.contains("transmission"), "{problem}");
}

#[test]
fn transmission_driving_an_unknown_joint() {
    let text = mutated(
        "<joint name=\"arm3_extend\"><hardwareInterface>",
        "<joint name=\"arm3_push\"><hardwareInterface>",
    );
    let (element, _, problem) = invalid(&text);
    assert_eq!(element, "transmission");
    assert!(
        problem.contains("\"arm3_push\", which is not declared"),
        "{problem}"
    );
}

#[test]
fn axes_that_do_not_intersect() {
    let text = mutated(
        "<joint name=\"arm1_tilt\" type=\"revolute\">\n    <origin xyz=\"0 0 0\"",
        "<joint name=\"arm1_tilt\" type=\"revolute\">\n    <origin xyz=\"0 0 0.01\"",
    );
    let (element, _, problem) = invalid(&text);
    assert_eq!(element, "joint \"arm1_tilt\"");
    assert!(problem.contains("must intersect"), "{problem}");
}

#[test]
fn axes_that_are_not_perpendicular() {
    let start = ROBOSSIS_URDF.find("<joint name=\"arm1_tilt\"").unwrap();
    let axis = start
        + ROBOSSIS_URDF[start..]
            .find("<axis xyz=\"0 1 0\"/>")
            .unwrap();
    let text = format!(
        "{}<axis xyz=\"0.2 1 0\"/>{}",
        &ROBOSSIS_URDF[..axis],
        &ROBOSSIS_URDF[axis + "<axis xyz=\"0 1 0\"/>".len()..]
    );
    let (element, _, problem) = invalid(&text);
    assert_eq!(element, "joint \"arm1_swing\"");
    assert!(problem.contains("perpendicular"), "{problem}");
}

#[test]
fn inverted_limits() {
    let start = ROBOSSIS_URDF.find("<joint name=\"arm2_extend\"").unwrap();
    let lim = start
        + ROBOSSIS_URDF[start..]
            .find("lower=\"-0.08\" upper=\"0.14\"")
            .unwrap();
    let text = format!(
        "{}lower=\"0.14\" upper=\"-0.08\"{}",
        &ROBOSSIS_URDF[..lim],
        &ROBOSSIS_URDF[lim + "lower=\"-0.08\" upper=\"0.14\"".len()..]
    );
    let (element, _, problem) = invalid(&text);
    assert_eq!(element, "joint \"arm2_extend\"");
    assert!(problem.contains("lower < upper"), "{problem}");
}

#[test]
fn unphysical_inertia() {
    let text = mutated(
        "<inertia ixx=\"0.001679166667\" ixy=\"0\" ixz=\"0\" iyy=\"0.001679166667\" iyz=\"0\" izz=\"2.5e-05\"/>\n    </inertial>\n    <visual><origin xyz=\"0 0 0.18\"/><geometry><cylinder radius=\"0.01\" length=\"0.2\"/></geometry><material name=\"rod\"/></visual>\n    <collision><origin xyz=\"0 0 0.18\"/><geometry><cylinder radius=\"0.01\" length=\"0.2\"/></geometry></collision>\n  </link>\n  <joint name=\"arm1_swing\"",
        "<inertia ixx=\"0.001679166667\" ixy=\"0\" ixz=\"0\" iyy=\"0.001679166667\" iyz=\"0\" izz=\"0.01\"/>\n    </inertial>\n    <visual><origin xyz=\"0 0 0.18\"/><geometry><cylinder radius=\"0.01\" length=\"0.2\"/></geometry><material name=\"rod\"/></visual>\n    <collision><origin xyz=\"0 0 0.18\"/><geometry><cylinder radius=\"0.01\" length=\"0.2\"/></geometry></collision>\n  </link>\n  <joint name=\"arm1_swing\"",
    );
    let (element, _, problem) = invalid(&text);
    assert_eq!(element, "link \"arm1_rod\"");
    assert!(
        problem.contains("at most the sum of the other two"),
        "{problem}"
    );
}

#[test]
fn moving_ring_without_floating_joint() {
    let text = mutated(
        "<joint name=\"moving_ring_float\" type=\"floating\">",
        "<joint name=\"moving_ring_float\" type=\"fixed\">",
    );
    let (element, _, problem) = invalid(&text);
    assert_eq!(element, "joint \"moving_ring_float\"");
    assert!(problem.contains("floating joint"), "{problem}");
}

#[test]
fn unreadable_file_names_the_path() {
    let err = RobotModel::from_urdf("/nonexistent/robossis.urdf").unwrap_err();
    assert!(matches!(err, ModelError::Read { .. }));
    assert!(err.to_string().contains("/nonexistent/robossis.urdf"));
}

#[test]
fn error_in_a_file_carries_the_path() {
    let dir = std::env::temp_dir().join(format!("robossis-urdf-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.urdf");
    std::fs::write(
        &path,
        mutated("<parent link=\"arm1_rod\"", "<parent link=\"nowhere\""),
    )
    .unwrap();
    let err = RobotModel::from_urdf(&path).unwrap_err();
    let text = err.to_string();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(
        text.starts_with(&format!(
            "{}: loop_closure \"arm1_ball\" (line ",
            path.display()
        )),
        "{text}"
    );
}

/// Rings: 270-degree arcs of radius R, open towards +x, with a w (radial) x h (axial) section,
/// to first order in the section; arm bodies: solid cylinders along z; cardan: a solid cube.
#[test]
fn inertias_match_the_stated_geometry() {
    let m = RobotModel::robossis().unwrap();
    let (r, beta, w, h) = (0.2_f64, 0.75 * std::f64::consts::PI, 0.03_f64, 0.02_f64);
    let arc = |mass: f64| {
        let k = (2.0 * beta).sin() / (2.0 * beta);
        let xc = -r * beta.sin() / beta;
        let ixx = mass * r * r / 2.0 * (1.0 - k) + mass * h * h / 12.0 + mass * w * w / 24.0;
        let iyy = mass * r * r / 2.0 * (1.0 + k) - mass * xc * xc
            + mass * h * h / 12.0
            + mass * w * w / 24.0;
        let izz = mass * r * r - mass * xc * xc + mass * w * w / 12.0;
        (xc, [ixx, iyy, izz])
    };
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-8 * b.abs().max(1e-6);
    for inertial in [&m.fixed_ring_inertial, &m.moving_ring_inertial] {
        let (xc, diag) = arc(inertial.mass_kg);
        assert!(close(inertial.p_com_in_link.x, xc));
        for (k, expected) in diag.iter().enumerate() {
            assert!(
                close(inertial.inertia_kg_m2[(k, k)], *expected),
                "{k}: {}",
                inertial.inertia_kg_m2
            );
        }
    }
    let cylinder = |mass: f64, radius: f64, length: f64| {
        let across = mass * (3.0 * radius * radius + length * length) / 12.0;
        [across, across, mass * radius * radius / 2.0]
    };
    for arm in &m.arms {
        let [cardan, cyl, rod] = &arm.links.inertials;
        for k in 0..3 {
            assert!(close(
                cardan.inertia_kg_m2[(k, k)],
                cardan.mass_kg * 0.04 * 0.04 / 6.0
            ));
            assert!(close(
                cyl.inertia_kg_m2[(k, k)],
                cylinder(cyl.mass_kg, 0.025, 0.22)[k]
            ));
            assert!(close(
                rod.inertia_kg_m2[(k, k)],
                cylinder(rod.mass_kg, 0.01, 0.2)[k]
            ));
        }
        assert!(close(cyl.p_com_in_link.z, 0.11) && close(rod.p_com_in_link.z, 0.18));
    }
}
