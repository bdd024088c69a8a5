//! The muscle model: the pull-only capped spring-damper law, the gait2392 selection of spanning
//! muscles, and the totals at the default fracture.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use nalgebra::{Isometry3, Point3, Vector3};
use sim::{Anatomy, AnatomySpec, Muscle, MuscleSet, MuscleSpec, MuscleState};

fn muscle() -> Muscle {
    Muscle {
        name: "test".into(),
        max_force_n: 300.0,
        p_origin_in_proximal: Point3::origin(),
        p_insertion_in_distal: Point3::new(0.0, 0.0, 0.2),
        rest_length_m: 0.2,
        stiffness_n_per_m: 1000.0,
        pretension_n: 50.0,
        damping_n_s_per_m: 100.0,
    }
}

#[test]
fn tension_law_pull_only_and_cap() {
    let m = muscle();
    assert_eq!(m.tension(0.2, 0.0), 50.0);
    assert!((m.tension(0.25, 0.0) - 100.0).abs() < 1e-12);
    assert!((m.tension(0.2, 0.1) - 60.0).abs() < 1e-12);
    // Slack: pretension + k (L - L0) < 0 gives no push.
    assert_eq!(m.tension(0.1, 0.0), 0.0);
    assert_eq!(m.tension(0.2, -10.0), 0.0);
    // Capped at the maximum isometric force.
    assert_eq!(m.tension(1.0, 0.0), 300.0);
}

#[test]
fn the_ten_gait2392_muscles_span_a_mid_shaft_fracture() {
    let set = MuscleSet::gait2392(0.57, 0.45, &MuscleSpec::default()).unwrap();
    let mut names: Vec<_> = set.muscles.iter().map(|m| m.name.as_str()).collect();
    names.sort_unstable();
    assert_eq!(
        names,
        [
            "add_mag3_r",
            "bifemlh_r",
            "grac_r",
            "rect_fem_r",
            "sar_r",
            "semimem_r",
            "semiten_r",
            "tfl_r",
            "vas_int_r",
            "vas_lat_r"
        ]
    );
    for m in &set.muscles {
        assert!(
            m.p_origin_in_proximal.z < 0.0 && m.p_insertion_in_distal.z > 0.0,
            "{} does not cross",
            m.name
        );
    }
    let rect = set.muscles.iter().find(|m| m.name == "rect_fem_r").unwrap();
    assert_eq!(rect.max_force_n, 1169.0);
}

#[test]
fn total_pull_at_the_default_fracture_is_the_independently_computed_one() {
    // The default scenario's anatomy: the gait2392 femur mesh, as `robossis export mjcf` has it.
    let spec =
        sim::scenario::Scenario::default().anatomy_spec(sim::FemurShape::gait2392().unwrap());
    let a = Anatomy::new(&spec).unwrap();
    let mut state = MuscleState::default();
    a.muscles
        .evaluate(&a.proximal_from_distal_start, None, &mut state);
    let start = state.total_tension_n();
    // 267.24 N: the law evaluated in Python over MuJoCo's kinematics of the exported model,
    // with each muscle's share taken from the OpenSim figures (tests/python/test_muscles.py).
    assert!((start - 267.24).abs() < 0.01, "start: {start} N");
    // Full distraction: aligned and pulled 10 mm apart.
    let intact = a.proximal_from_distal_intact;
    a.muscles.evaluate(
        &(Isometry3::translation(0.0, 0.0, 0.010) * intact),
        None,
        &mut state,
    );
    let full = state.total_tension_n();
    assert!(
        (450.0..=550.0).contains(&full),
        "full distraction: {full} N"
    );
    // In alignment (the intact pose) every muscle is at its rest length and pulls its
    // pretension.
    a.muscles.evaluate(&intact, None, &mut state);
    for (m, t) in a.muscles.muscles.iter().zip(&state.tensions_n) {
        assert!((t - m.pretension_n).abs() < 1e-9, "{}", m.name);
    }
}

#[test]
fn muscle_wrench_is_the_sum_of_the_line_forces() {
    let a = Anatomy::new(&AnatomySpec::default()).unwrap();
    let pose = a.proximal_from_distal_start;
    let mut state = MuscleState::default();
    a.muscles.evaluate(
        &pose,
        Some((Vector3::new(0.0, 0.0, 0.005), Vector3::new(0.0, 0.01, 0.0))),
        &mut state,
    );
    let mut force = Vector3::zeros();
    let mut moment = Vector3::zeros();
    for (m, t) in a.muscles.muscles.iter().zip(&state.tensions_n) {
        let insertion = pose * m.p_insertion_in_distal;
        let unit = (m.p_origin_in_proximal - insertion).normalize();
        force += unit * *t;
        moment += (insertion - Point3::from(pose.translation.vector)).cross(&(unit * *t));
    }
    assert!((force - state.force_on_distal_n).norm() < 1e-9);
    assert!((moment - state.moment_on_distal_nm).norm() < 1e-9);
    // Lengthening along +z makes every rate positive for these distally inserting muscles.
    assert!(state.rates_m_per_s.iter().all(|r| *r > 0.0));
}

#[test]
fn scales_and_overrides_apply() {
    let base = MuscleSet::gait2392(0.57, 0.45, &MuscleSpec::default()).unwrap();
    let spec = MuscleSpec {
        stiffness_scale: 2.0,
        overrides: vec![sim::anatomy::MuscleOverride {
            name: "tfl_r".into(),
            stiffness_n_per_m: None,
            pretension_n: Some(5.0),
            damping_n_s_per_m: None,
            max_force_n: None,
        }],
        ..MuscleSpec::default()
    };
    let scaled = MuscleSet::gait2392(0.57, 0.45, &spec).unwrap();
    for (a, b) in base.muscles.iter().zip(&scaled.muscles) {
        assert!((b.stiffness_n_per_m - 2.0 * a.stiffness_n_per_m).abs() < 1e-9);
    }
    assert_eq!(
        scaled
            .muscles
            .iter()
            .find(|m| m.name == "tfl_r")
            .unwrap()
            .pretension_n,
        5.0
    );
    let bad = MuscleSpec {
        overrides: vec![sim::anatomy::MuscleOverride {
            name: "biceps".into(),
            stiffness_n_per_m: None,
            pretension_n: None,
            damping_n_s_per_m: None,
            max_force_n: None,
        }],
        ..MuscleSpec::default()
    };
    let err = MuscleSet::gait2392(0.57, 0.45, &bad)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("unknown muscle \"biceps\"") && err.contains("rect_fem_r"),
        "{err}"
    );
    let err = MuscleSet::gait2392(0.95, 0.45, &MuscleSpec::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("fracture level"), "{err}");
}
