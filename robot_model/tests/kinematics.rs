//! Kinematics against itself and against first principles: IK -> FK round trips, the
//! Jacobian against finite differences, virtual work, and ring equilibrium in the statics.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{model, pose_error, pose_from_home};
use nalgebra::{Vector3, Vector6};
use proptest::prelude::*;
use robot_model::{FkOptions, KinematicsError, RobotModel, apply_twist};

/// Random poses around home: up to 60 mm of translation and 20 degrees of rotation, kept only
/// where the pose is usable (inside every limit and away from singularities).
fn usable_pose() -> impl Strategy<Value = ([f64; 3], [f64; 3])> {
    let t = prop::array::uniform3(-0.06..0.06f64);
    let r = prop::array::uniform3(-0.35..0.35f64);
    (t, r)
}

fn usable(model: &RobotModel, t: [f64; 3], r: [f64; 3]) -> bool {
    model.is_usable_pose(&pose_from_home(model, t, r), 0.02)
}

#[test]
fn home_is_all_zero_and_inside_limits() {
    let m = model();
    let ik = m.inverse_kinematics(&m.base_from_ring_home).unwrap();
    for q in ik.joints.actuated() {
        assert!(q.abs() < 1e-12, "{q}");
    }
    for arm in &ik.joints.arms {
        assert!(arm.tilt_rad.abs() < 1e-12 && arm.cone_rad.abs() < 1e-7);
        assert!((arm.length_m - 0.28).abs() < 1e-12);
    }
    assert!(m.limit_violations(&ik.joints).is_empty());
}

#[test]
fn ik_closes_every_loop() {
    // The ball centre given by the arm chain (joint values through the URDF transforms) must
    // coincide with the moving ring's socket: an independent check of the closed form.
    let m = model();
    let pose = pose_from_home(&m, [0.02, -0.03, 0.04], [0.1, -0.2, 0.3]);
    let ik = m.inverse_kinematics(&pose).unwrap();
    let links = m.arm_link_poses(&ik.joints);
    for (i, arm) in m.arms.iter().enumerate() {
        let from_chain = links[i][2] * arm.ball.rod_from_ball;
        let from_ring = pose * arm.ball.ring_from_ball;
        let gap = (from_chain.translation.vector - from_ring.translation.vector).norm();
        assert!(gap < 1e-13, "arm {i}: gap {gap} m");
        // The ball rotation the IK reports maps the rod side onto the ring side.
        let rebuilt = from_chain.rotation * ik.joints.arms[i].ball;
        assert!(rebuilt.angle_to(&from_ring.rotation) < 1e-12);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    #[test]
    fn ik_then_fk_returns_the_pose((t, r) in usable_pose()) {
        let m = model();
        prop_assume!(usable(&m, t, r));
        let pose = pose_from_home(&m, t, r);
        let q = m.inverse_kinematics(&pose).unwrap().joints.actuated();
        let back = m.forward_kinematics(&q, None).unwrap();
        let (dt, dr) = pose_error(&pose, &back.base_from_ring);
        prop_assert!(dt < 1e-9 && dr < 1e-9, "translation {dt:e} m, rotation {dr:e} rad");
        // And the actuated residual reached the documented 1e-12 tolerance.
        let q_back = back.joints.actuated();
        for k in 0..6 {
            prop_assert!((q[k] - q_back[k]).abs() <= 1e-12);
        }
    }

    #[test]
    fn jacobian_matches_finite_differences((t, r) in usable_pose(), dir in prop::array::uniform6(-1.0..1.0f64)) {
        let m = model();
        prop_assume!(usable(&m, t, r));
        let pose = pose_from_home(&m, t, r);
        let ik = m.inverse_kinematics(&pose).unwrap();
        let twist = Vector6::from_row_slice(&dir);
        let predicted = m.jacobian(&ik) * twist;
        // Central difference of the closed-form IK along the twist.
        let h = 1e-6;
        let step = |s: f64| {
            let p = apply_twist(&pose, twist.fixed_rows::<3>(0) * s, twist.fixed_rows::<3>(3) * s);
            m.inverse_kinematics(&p).unwrap().joints.actuated()
        };
        let (plus, minus) = (step(h), step(-h));
        for k in 0..6 {
            let fd = (plus[k] - minus[k]) / (2.0 * h);
            prop_assert!((fd - predicted[k]).abs() < 1e-6 * (1.0 + fd.abs()),
                "row {k}: finite difference {fd}, Jacobian {}", predicted[k]);
        }
    }

    #[test]
    fn virtual_work_balances((t, r) in usable_pose(),
                             w in prop::array::uniform6(-500.0..500.0f64),
                             v in prop::array::uniform6(-1.0..1.0f64)) {
        // Actuator power against joint rates equals the power the held load absorbs:
        // efforts . (J twist) = -load . twist.
        let m = model();
        prop_assume!(usable(&m, t, r));
        let ik = m.inverse_kinematics(&pose_from_home(&m, t, r)).unwrap();
        let load = Vector6::from_row_slice(&w);
        let twist = Vector6::from_row_slice(&v);
        let statics = m.statics(&ik, &load).unwrap();
        let rates = m.jacobian(&ik) * twist;
        let actuator_power: f64 = (0..6).map(|k| statics.actuator_efforts[k] * rates[k]).sum();
        let load_power = load.dot(&twist);
        prop_assert!((actuator_power + load_power).abs() < 1e-8 * (1.0 + load_power.abs()),
            "actuators {actuator_power} W, load {load_power} W");
    }

    #[test]
    fn arm_forces_balance_the_load((t, r) in usable_pose(), w in prop::array::uniform6(-500.0..500.0f64)) {
        // Sum of the forces and moments the three balls exert on the ring, plus the load, is
        // zero; and each arm's universal joint carries no moment about the passive tilt axis.
        let m = model();
        prop_assume!(usable(&m, t, r));
        let pose = pose_from_home(&m, t, r);
        let ik = m.inverse_kinematics(&pose).unwrap();
        let load = Vector6::from_row_slice(&w);
        let s = m.statics(&ik, &load).unwrap();
        let mut force = Vector3::from(load.fixed_rows::<3>(0));
        let mut moment = Vector3::from(load.fixed_rows::<3>(3));
        for (arm, g) in s.arms.iter().zip(&ik.arms) {
            force += arm.ball_force_n;
            moment += (g.p_ball_in_base - pose.translation.vector).coords.cross(&arm.ball_force_n);
            prop_assert!(arm.universal_moment_nm.dot(&g.tilt_axis_in_base).abs() < 1e-9);
            prop_assert!((arm.ball_force_n.dot(&g.direction_in_base)
                - s.actuator_efforts[2 * (s.arms.iter().position(|a| a == arm).unwrap()) + 1]).abs() < 1e-9);
        }
        prop_assert!(force.norm() < 1e-9 && moment.norm() < 1e-9, "residual {force} N, {moment} N m");
    }
}

#[test]
fn statics_of_a_pure_axial_pull_at_home() {
    // Hand-computed: a 500 N pull towards the fixed ring at the ring's origin. The origin lies
    // on the line between the balls of arms 1 (+y) and 3 (-y), so those two push 250 N each and
    // arm 2 carries nothing; no swing torque.
    let m = model();
    let ik = m.inverse_kinematics(&m.base_from_ring_home).unwrap();
    let s = m
        .statics(&ik, &Vector6::new(0.0, 0.0, -500.0, 0.0, 0.0, 0.0))
        .unwrap();
    let expected = [0.0, 250.0, 0.0, 0.0, 0.0, 250.0];
    for (got, want) in s.actuator_efforts.iter().zip(expected) {
        assert!((got - want).abs() < 1e-9, "{:?}", s.actuator_efforts);
    }
}

#[test]
fn fk_converges_from_far_guesses() {
    let m = model();
    let target = pose_from_home(&m, [0.05, -0.04, 0.06], [0.2, 0.15, -0.3]);
    let q = m.inverse_kinematics(&target).unwrap().joints.actuated();
    let guess = pose_from_home(&m, [-0.05, 0.05, -0.05], [-0.2, -0.2, 0.3]);
    let back = m.forward_kinematics(&q, Some(&guess)).unwrap();
    let (dt, dr) = pose_error(&target, &back.base_from_ring);
    assert!(dt < 1e-9 && dr < 1e-9);
}

#[test]
fn fk_reports_non_convergence_instead_of_panicking() {
    let m = model();
    // Ten metres of extension cannot be closed by any ring pose near home.
    let q = [0.0, 10.0, 0.0, -0.05, 0.0, 0.0];
    match m.forward_kinematics(&q, None) {
        Err(KinematicsError::NoConvergence { .. } | KinematicsError::SingularSystem { .. }) => {}
        other => panic!("expected a convergence error, got {other:?}"),
    }
    let nan = [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(matches!(
        m.forward_kinematics(&nan, None),
        Err(KinematicsError::NonFinite { .. })
    ));
}

#[test]
fn fk_refuses_a_pose_below_the_conditioning_threshold() {
    let m = model();
    let options = FkOptions {
        min_inverse_condition: 0.5,
        ..FkOptions::default()
    };
    let err = m
        .forward_kinematics_with(&[0.0; 6], None, &options)
        .unwrap_err();
    match err {
        KinematicsError::Singular {
            inverse_condition,
            threshold,
        } => {
            assert!((inverse_condition - 0.2958668).abs() < 1e-6);
            assert_eq!(threshold, 0.5);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn conditioning_drops_towards_a_singular_pose() {
    // Rotating the moving ring about the femur axis tilts every arm tangentially; at 90 degrees
    // the arms would have to lie in the ring plane. The measure must fall monotonically.
    let m = model();
    let mut last = f64::INFINITY;
    for deg in [0.0, 20.0, 40.0, 60.0, 80.0] {
        let ik = m
            .inverse_kinematics(&pose_from_home(
                &m,
                [0.0; 3],
                [0.0, 0.0, f64::to_radians(deg)],
            ))
            .unwrap();
        let c = m.inverse_condition(&ik);
        assert!(c < last, "{deg} deg: {c} >= {last}");
        last = c;
    }
}

#[test]
fn degenerate_pose_is_an_error() {
    let m = model();
    // Put the moving ring where arm 1's ball centre meets its universal joint.
    let mut pose = m.base_from_ring_home;
    pose.translation.vector = Vector3::new(0.0, 0.0, 0.0);
    let err = m.inverse_kinematics(&pose).unwrap_err();
    assert!(
        matches!(err, KinematicsError::DegenerateArm { arm: 1, .. }),
        "{err:?}"
    );
    pose.translation.vector.x = f64::NAN;
    assert!(matches!(
        m.inverse_kinematics(&pose),
        Err(KinematicsError::NonFinite { .. })
    ));
}

#[test]
fn stroke_violation_names_the_joints_and_range() {
    // 150 mm along +z stretches every arm to 430 mm, past the 420 mm stroke.
    let m = model();
    let ik = m
        .inverse_kinematics(&pose_from_home(&m, [0.0, 0.0, 0.15], [0.0; 3]))
        .unwrap();
    let v = m.limit_violations(&ik.joints);
    let names: Vec<_> = v.iter().map(|v| v.joint.as_str()).collect();
    assert_eq!(names, ["arm1_extend", "arm2_extend", "arm3_extend"]);
    assert!((v[0].value - 0.15).abs() < 1e-12 && v[0].upper == 0.14 && v[0].unit == "m");
    assert_eq!(
        v[0].to_string(),
        "joint \"arm1_extend\": extension 150.000 mm is outside [-80.000, 140.000] mm"
    );
    assert!(!m.within_limits(&ik.joints));
}

#[test]
fn cone_swing_and_tilt_violations_are_reported() {
    // 80 degrees about z moves every ball 257 mm along a chord: each arm leans 42.6 degrees,
    // past its 40-degree ball cone, while its swing (35 degrees) stays inside +-45.
    let m = model();
    let ik = m
        .inverse_kinematics(&pose_from_home(
            &m,
            [0.0; 3],
            [0.0, 0.0, 80f64.to_radians()],
        ))
        .unwrap();
    let v = m.limit_violations(&ik.joints);
    let names: Vec<_> = v.iter().map(|v| (v.joint.as_str(), v.quantity)).collect();
    assert_eq!(
        names,
        [
            ("arm1_ball", "cone angle"),
            ("arm2_ball", "cone angle"),
            ("arm3_ball", "cone angle")
        ]
    );
    assert!((v[0].value.to_degrees() - 42.55).abs() < 0.05, "{}", v[0]);
    // 300 mm along +y leans every arm by atan(300/280) = 47 degrees: tangentially for arm 2
    // (its swing), radially for arms 1 and 3 (their tilt).
    let ik = m
        .inverse_kinematics(&pose_from_home(&m, [0.0, 0.3, 0.0], [0.0; 3]))
        .unwrap();
    let v = m.limit_violations(&ik.joints);
    for joint in ["arm1_tilt", "arm2_swing", "arm3_tilt"] {
        let hit = v.iter().find(|v| v.joint == joint).expect(joint);
        assert!((hit.value.abs().to_degrees() - 46.97).abs() < 0.01, "{hit}");
    }
}

#[test]
fn within_limits_agrees_with_violations() {
    let m = model();
    for (k, t) in [-0.3, -0.1, 0.0, 0.1, 0.25].iter().enumerate() {
        let pose = pose_from_home(&m, [*t, 0.5 * t, 0.2 * t], [0.3 * t, -t, 2.0 * t]);
        let ik = m.inverse_kinematics(&pose).unwrap();
        assert_eq!(
            m.within_limits(&ik.joints),
            m.limit_violations(&ik.joints).is_empty(),
            "case {k}"
        );
    }
}
