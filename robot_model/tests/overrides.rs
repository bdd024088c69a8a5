//! Overrides of the compiled model: ratings, speeds and stroke reach the limits and checks;
//! a new ring radius keeps the loops closed at home and changes the statics as the lever arms
//! say; out-of-range values are refused with the field.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{model, pose_error, pose_from_home};
use nalgebra::Vector6;
use robot_model::{ModelError, RobotOverrides};

#[test]
fn a_larger_ring_keeps_home_closed_and_round_trips() {
    let m = model()
        .with_overrides(&RobotOverrides {
            ring_radius_m: Some(0.26),
            ..RobotOverrides::default()
        })
        .unwrap();
    assert!((m.characteristic_length_m - 0.26).abs() < 1e-12);
    let ik = m.inverse_kinematics(&m.base_from_ring_home).unwrap();
    for q in ik.joints.actuated() {
        assert!(q.abs() < 1e-12, "home is all zero: {q}");
    }
    for (t, r) in [
        ([0.02, -0.03, 0.04], [0.1, -0.2, 0.3]),
        ([-0.04, 0.01, 0.08], [-0.15, 0.05, -0.4]),
    ] {
        let pose = pose_from_home(&m, t, r);
        let q = m.inverse_kinematics(&pose).unwrap().joints.actuated();
        let back = m.forward_kinematics(&q, None).unwrap();
        let (dt, dr) = pose_error(&back.base_from_ring, &pose);
        assert!(dt < 1e-9 && dr < 1e-9, "{dt} {dr}");
    }
}

#[test]
fn swing_torques_under_an_axial_moment_scale_inversely_with_the_ring_radius() {
    // A moment M about the ring axis is carried by tangential ball forces. The balls sit at
    // +y, -x and -y (90 degrees apart): force balance along y leaves arm 2's tangential force
    // (along y) at zero, so arms 1 and 3 carry M / (2 r) each; each swing motor turns its arm
    // (length L) tangentially, so its torque is M L / (2 r), and arm 2's is zero.
    let load = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 12.0);
    let torques = |radius: f64| {
        let m = model()
            .with_overrides(&RobotOverrides {
                ring_radius_m: Some(radius),
                ..RobotOverrides::default()
            })
            .unwrap();
        let ik = m.inverse_kinematics(&m.base_from_ring_home).unwrap();
        let s = m.statics(&ik, &load).unwrap().actuator_efforts;
        [s[0], s[2], s[4]]
    };
    let (small, large) = (torques(0.16), torques(0.24));
    for (k, (a, b)) in small.iter().zip(large).enumerate() {
        if k == 1 {
            assert!(a.abs() < 1e-9 && b.abs() < 1e-9, "arm 2: {a} {b}");
            continue;
        }
        assert!((a.abs() - 12.0 * 0.28 / (2.0 * 0.16)).abs() < 1e-9, "{a}");
        assert!((a / b - 0.24 / 0.16).abs() < 1e-9, "{a} {b}");
    }
}

#[test]
fn ratings_speeds_and_stroke_reach_the_limits() {
    let m = model()
        .with_overrides(&RobotOverrides {
            swing_rating_n_m: Some(120.0),
            extend_rating_n: Some(900.0),
            swing_speed_rad_per_s: Some(0.5),
            extend_speed_m_per_s: Some(0.02),
            extend_range_m: Some([-0.01, 0.02]),
            ..RobotOverrides::default()
        })
        .unwrap();
    for j in m.actuators() {
        let (rating, speed) = if j.name.ends_with("swing") {
            (120.0, 0.5)
        } else {
            (900.0, 0.02)
        };
        assert_eq!((j.effort_rating, j.velocity_rating), (rating, speed));
    }
    let ik = m
        .inverse_kinematics(&pose_from_home(&m, [0.0, 0.0, 0.03], [0.0; 3]))
        .unwrap();
    let v = m.limit_violations(&ik.joints);
    assert_eq!(v.len(), 3, "every extend is past its 20 mm stroke: {v:?}");
    assert!(v[0].to_string().contains("extend"));
}

#[test]
fn out_of_range_overrides_are_refused_with_the_field() {
    for (o, field) in [
        (
            RobotOverrides {
                ring_radius_m: Some(0.0),
                ..RobotOverrides::default()
            },
            "ring_radius_m",
        ),
        (
            RobotOverrides {
                extend_rating_n: Some(f64::NAN),
                ..RobotOverrides::default()
            },
            "extend_rating_n",
        ),
        (
            RobotOverrides {
                extend_range_m: Some([0.01, 0.02]),
                ..RobotOverrides::default()
            },
            "extend_range_m",
        ),
    ] {
        match model().with_overrides(&o) {
            Err(ModelError::Override { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
}
