//! The physics twin against the analytic statics and against itself: equilibrium forces,
//! closure under muscle load, alignment metrics, bitwise determinism, and each divergence case.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};
use robot_model::RobotModel;
use sim::{
    ActuatorTrajectory, AlignmentError, Anatomy, AnatomySpec, CheckOptions, CheckWorkspace,
    Fracture, Plan, PlanInput, PlanOptions, Twin, TwinError, TwinModel, TwinOptions, TwinState,
    check_plan,
};

mod common;
use common::{relaxed_weightless, robot};

fn pose(robot: &RobotModel, t: [f64; 3], r: [f64; 3]) -> Isometry3<f64> {
    let home = robot.base_from_ring_home;
    Isometry3::from_parts(
        Translation3::from(home.translation.vector + Vector3::from(t)),
        UnitQuaternion::from_scaled_axis(Vector3::from(r)) * home.rotation,
    )
}

fn twin_at(
    robot: &Arc<RobotModel>,
    anatomy: Arc<Anatomy>,
    at: &Isometry3<f64>,
    options: TwinOptions,
) -> Twin {
    Twin::start(robot.clone(), anatomy, at, options).unwrap()
}

/// Held still under a constant wrench, the servo efforts match the statics: within 1 % of each
/// actuator's statics value, or of a tenth of the largest effort of its kind where the value
/// itself is smaller than that (a 0.3 N m swing torque next to 20 N m ones), at the default
/// step and substeps.
#[test]
fn static_equilibrium_matches_the_statics() {
    for base in common::each_formulation() {
        let robot = robot();
        let options = base;
        let cases = [
            (
                [0.01, -0.02, 0.03],
                [0.0, 0.0, 0.0],
                ([30.0, -40.0, -450.0], [2.0, -3.0, 5.0]),
            ),
            (
                [-0.02, 0.01, 0.05],
                [0.05, -0.08, 0.1],
                ([-60.0, 20.0, -300.0], [-4.0, 1.0, 2.0]),
            ),
            (
                [0.0, 0.03, -0.02],
                [-0.1, 0.05, -0.15],
                ([10.0, 80.0, -500.0], [1.0, 6.0, -3.0]),
            ),
        ];
        for (t, r, (f, m)) in cases {
            let at = pose(&robot, t, r);
            let mut twin = twin_at(&robot, relaxed_weightless(), &at, options);
            let load = (Vector3::from(f), Vector3::from(m));
            twin.set_extra_load(Some(load));
            let ik = robot.inverse_kinematics(&at).unwrap();
            let q = ik.joints.actuated();
            for _ in 0..1000 {
                twin.step(&q, &[0.0; 6]).unwrap();
            }
            let wrench = Vector6::new(f[0], f[1], f[2], m[0], m[1], m[2]);
            let statics = robot.statics(&ik, &wrench).unwrap();
            let got = twin.state().actuator_efforts;
            for (k, got_k) in got.iter().enumerate() {
                let kind_max = (k % 2..6)
                    .step_by(2)
                    .map(|j| statics.actuator_efforts[j].abs())
                    .fold(0.0, f64::max);
                let scale = statics.actuator_efforts[k].abs().max(0.1 * kind_max);
                let err = (got_k - statics.actuator_efforts[k]).abs();
                assert!(
                    err <= 0.01 * scale,
                    "pose {t:?}: actuator {k}: twin {} statics {}",
                    got_k,
                    statics.actuator_efforts[k]
                );
            }
            // The ball forces on the ring from the constraint impulses agree too (1 % of the load).
            for (arm, s) in twin.state().ball_forces_n.iter().zip(&statics.arms) {
                assert!(
                    (arm - s.ball_force_n).norm() <= 0.01 * load.0.norm(),
                    "{arm} vs {}",
                    s.ball_force_n
                );
            }
            assert!(
                twin.state().loop_residual_m < 1e-5,
                "closure gap {} m",
                twin.state().loop_residual_m
            );
        }
    }
}

/// Regression: rapier keeps user torques until `reset_torques` (not `reset_forces`), so a moment
/// applied each step used to accumulate and the robot ran away within 0.1 s.
#[test]
fn regression_applied_moments_do_not_accumulate() {
    for base in common::each_formulation() {
        let robot = robot();
        let at = robot.base_from_ring_home;
        let mut twin = twin_at(&robot, relaxed_weightless(), &at, base);
        twin.set_extra_load(Some((Vector3::zeros(), Vector3::new(5.0, 0.0, 0.0))));
        let q = robot.inverse_kinematics(&at).unwrap().joints.actuated();
        for _ in 0..1000 {
            twin.step(&q, &[0.0; 6]).unwrap();
        }
        let drift = (twin.state().base_from_ring.translation.vector - at.translation.vector).norm();
        assert!(
            drift < 1e-5,
            "ring drifted {drift} m under a constant 5 N m"
        );
    }
}

fn default_plan(robot: &RobotModel, anatomy: &Anatomy) -> Plan {
    let input = PlanInput {
        marker_from_proximal: anatomy.base_from_proximal,
        marker_from_distal: anatomy.base_from_proximal * anatomy.proximal_from_distal_start,
        base_from_marker: Isometry3::identity(),
        base_from_ring_start: robot.base_from_ring_home,
        proximal_from_distal_target: nalgebra::Isometry3::identity(),
    };
    let plan = Plan::new(robot, &input, &PlanOptions::default()).unwrap();
    assert!(
        check_plan(
            robot,
            anatomy,
            &plan,
            &CheckOptions::default(),
            &mut CheckWorkspace::default()
        )
        .passed()
    );
    plan
}

#[test]
fn loops_stay_closed_and_the_reduction_lands_under_full_muscle_pull() {
    for base in common::each_formulation() {
        let robot = robot();
        let anatomy = Arc::new(Anatomy::new(&AnatomySpec::default()).unwrap());
        let plan = default_plan(&robot, &anatomy);
        let trajectory = ActuatorTrajectory::from_plan(&plan).unwrap();
        let mut twin = twin_at(&robot, anatomy, &robot.base_from_ring_home, base);
        let summary = twin
            .run(&trajectory, plan.duration_s() + 1.0, &mut ())
            .unwrap();
        assert!(
            summary.peak_muscle_total_n > 480.0,
            "muscles peaked at {} N",
            summary.peak_muscle_total_n
        );
        assert!(
            summary.worst_loop_residual_m < 1e-5,
            "closure opened {} m",
            summary.worst_loop_residual_m
        );
        let end = summary.final_state.unwrap().alignment;
        assert!(
            end.translation_m < 1e-4
                && end.angulation_rad < 1e-3
                && end.rotation_rad.abs() < 1e-3
                && end.length_m.abs() < 1e-4,
            "{end:?}"
        );
    }
}

#[test]
fn alignment_error_is_zero_when_aligned_and_matches_hand_values() {
    assert_eq!(
        AlignmentError::of(&Isometry3::identity()),
        AlignmentError::default()
    );
    // 3 mm across, 4 mm across the other way, 2 mm short; 5 deg about x; then 10 deg about z.
    let pose = Isometry3::from_parts(
        Translation3::new(0.003, -0.004, -0.002),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 5f64.to_radians())
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 10f64.to_radians()),
    );
    let e = AlignmentError::of(&pose);
    assert!((e.translation_m - 0.005).abs() < 1e-15);
    assert!((e.length_m + 0.002).abs() < 1e-15);
    assert!((e.angulation_rad - 5f64.to_radians()).abs() < 1e-12);
    // The twist about z of Rx(5) Rz(10) is not exactly 10 degrees: the swing-twist split puts
    // a small part of it in the swing. atan2 form for this case: 2 atan2(q.z, q.w).
    let q = pose.rotation.quaternion();
    assert!((e.rotation_rad - 2.0 * q.k.atan2(q.w)).abs() < 1e-15);
    assert!((e.rotation_rad.to_degrees() - 10.0).abs() < 0.05);
    // A pure axial rotation is all rotation.
    let twist = AlignmentError::of(&Isometry3::rotation(Vector3::z() * -0.3));
    assert!((twist.rotation_rad + 0.3).abs() < 1e-15 && twist.angulation_rad < 1e-15);
}

fn short_run(robot: &Arc<RobotModel>, base: TwinOptions) -> Vec<TwinState> {
    let anatomy = Arc::new(Anatomy::new(&AnatomySpec::default()).unwrap());
    let plan = default_plan(robot, &anatomy);
    let trajectory = ActuatorTrajectory::from_plan(&plan).unwrap();
    let options = TwinOptions {
        record_every: 1,
        ..base
    };
    let mut twin = twin_at(robot, anatomy, &robot.base_from_ring_home, options);
    let mut states = Vec::new();
    twin.run(&trajectory, 0.3, &mut states).unwrap();
    states
}

#[test]
fn identical_runs_are_bitwise_identical() {
    for base in common::each_formulation() {
        let robot = robot();
        let a = serde_json::to_string(&short_run(&robot, base)).unwrap();
        let b = serde_json::to_string(&short_run(&robot, base)).unwrap();
        assert!(a.len() > 10_000);
        assert!(a == b, "two runs differ");
    }
}

#[test]
fn runs_in_parallel_share_the_model() {
    let robot = robot();
    let handles: Vec<_> = (0..2)
        .map(|_| {
            let robot = robot.clone();
            std::thread::spawn(move || {
                serde_json::to_string(&short_run(&robot, TwinOptions::default())).unwrap()
            })
        })
        .collect();
    let results: Vec<String> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    assert_eq!(results[0], results[1]);
}

#[test]
fn non_finite_state_is_a_divergence() {
    let robot = robot();
    let at = robot.base_from_ring_home;
    let mut twin = twin_at(&robot, relaxed_weightless(), &at, TwinOptions::default());
    twin.set_extra_load(Some((Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros())));
    let q = robot.inverse_kinematics(&at).unwrap().joints.actuated();
    let err = twin.step(&q, &[0.0; 6]).unwrap_err();
    assert!(matches!(err, TwinError::NonFinite { step: 1, .. }), "{err}");
}

#[test]
fn an_opening_loop_is_a_divergence() {
    let robot = robot();
    let at = robot.base_from_ring_home;
    let options = TwinOptions {
        loop_tolerance_m: 1e-9,
        ..TwinOptions::default()
    };
    let mut twin = twin_at(&robot, relaxed_weightless(), &at, options);
    twin.set_extra_load(Some((Vector3::new(0.0, 0.0, -500.0), Vector3::zeros())));
    let q = robot.inverse_kinematics(&at).unwrap().joints.actuated();
    let err = (0..100)
        .find_map(|_| twin.step(&q, &[0.0; 6]).err())
        .expect("the loop must open past 1 nm");
    match err {
        TwinError::LoopOpened {
            residual_m,
            tolerance_m,
            ..
        } => assert!(residual_m > tolerance_m),
        other => panic!("{other}"),
    }
}

#[test]
fn a_saturated_actuator_is_a_divergence() {
    for base in common::each_formulation() {
        let robot = robot();
        let at = robot.base_from_ring_home;
        let options = TwinOptions {
            saturation_limit_s: 0.05,
            ..base
        };
        let mut twin = twin_at(&robot, relaxed_weightless(), &at, options);
        // 3.1 kN towards the fixed ring, at the ring's origin between arms 1 and 3: each would need
        // 1550 N, past its 1500 N rating, so both saturate while the ring creeps.
        twin.set_extra_load(Some((Vector3::new(0.0, 0.0, -3100.0), Vector3::zeros())));
        let q = robot.inverse_kinematics(&at).unwrap().joints.actuated();
        let err = (0..2000)
            .find_map(|_| twin.step(&q, &[0.0; 6]).err())
            .expect("must saturate");
        match err {
            TwinError::Saturated {
                actuator,
                duration_s,
                ..
            } => {
                assert!(
                    actuator.ends_with("_extend") && duration_s > 0.05,
                    "{actuator} {duration_s}"
                );
            }
            other => panic!("{other}"),
        }
    }
}

#[test]
fn a_joint_past_its_range_is_a_divergence() {
    for base in common::each_formulation() {
        let robot = robot();
        let at = robot.base_from_ring_home;
        let mut twin = twin_at(&robot, relaxed_weightless(), &at, base);
        // Ramp every extension towards 160 mm, past the 140 mm stroke, at 100 mm/s.
        let trajectory = ActuatorTrajectory::new(
            vec![0.0, 1.6],
            vec![[0.0; 6], [0.0, 0.16, 0.0, 0.16, 0.0, 0.16]],
        )
        .unwrap();
        let err = twin.run(&trajectory, 2.0, &mut ()).unwrap_err();
        match err {
            TwinError::JointOutOfRange {
                joint,
                value,
                upper,
                ..
            } => {
                assert!(
                    joint.ends_with("_extend") && value > upper && upper == 0.14,
                    "{joint} {value}"
                );
            }
            other => panic!("{other}"),
        }
    }
}

/// With compliant pins the fragment's pin anchor (on its axis, at the pins' stiffness centre)
/// gives way by the pull over the stiffness. Stiff in rotation, so that the anchor's
/// displacement is the translational compliance alone.
#[test]
fn compliant_pins_deflect_by_load_over_stiffness() {
    for base in common::each_formulation() {
        let robot = robot();
        let spec = AnatomySpec {
            gravity_in_base: Vector3::zeros(),
            ..AnatomySpec::default()
        };
        let anatomy = Arc::new(Anatomy::new(&spec).unwrap());
        let at = robot.base_from_ring_home;
        let stiffness = 2.0e5;
        let run = |pins: Option<f64>| {
            let options = TwinOptions {
                pin_compliance: pins.map(|k| sim::PinCompliance {
                    stiffness_n_per_m: k,
                    rotational_stiffness_nm_per_rad: 1e5,
                    anchor_from_fracture_m: 0.14,
                }),
                substeps: base.arms.substeps(pins.is_some()),
                ..base
            };
            let mut twin = twin_at(&robot, anatomy.clone(), &at, options);
            let q = robot.inverse_kinematics(&at).unwrap().joints.actuated();
            for _ in 0..1500 {
                twin.step(&q, &[0.0; 6]).unwrap();
            }
            twin.state().clone()
        };
        let rigid = run(None);
        let soft = run(Some(stiffness));
        let anchor = nalgebra::Point3::new(0.0, 0.0, 0.14);
        let deflection = (soft.base_from_distal * anchor - rigid.base_from_distal * anchor).norm();
        let mut muscles = sim::MuscleState::default();
        anatomy
            .muscles
            .evaluate(&anatomy.proximal_from_distal_start, None, &mut muscles);
        let expected = muscles.force_on_distal_n.norm() / stiffness;
        assert!(
            (deflection - expected).abs() < 0.1 * expected,
            "deflection {deflection} m, F/k {expected} m"
        );
    }
}

#[test]
fn bad_options_are_refused() {
    let robot = robot();
    let at = robot.base_from_ring_home;
    for options in [
        TwinOptions {
            dt_s: 0.0,
            ..TwinOptions::default()
        },
        TwinOptions {
            substeps: 0,
            ..TwinOptions::default()
        },
        TwinOptions {
            pin_compliance: Some(sim::PinCompliance {
                stiffness_n_per_m: -1.0,
                rotational_stiffness_nm_per_rad: 1.0,
                anchor_from_fracture_m: 0.1,
            }),
            ..TwinOptions::default()
        },
    ] {
        let err = TwinModel::new(robot.clone(), relaxed_weightless(), &at, options).unwrap_err();
        assert!(matches!(err, TwinError::InvalidOption { .. }), "{err}");
    }
    let _ = Fracture::default();
}

#[test]
fn pin_compliance_combines_the_pins() {
    let pins = [
        sim::PinSpec {
            distance_from_fracture_m: 0.10,
            stiffness_n_per_m: 10_000.0,
        },
        sim::PinSpec {
            distance_from_fracture_m: 0.16,
            stiffness_n_per_m: 20_000.0,
        },
    ];
    let c = sim::PinCompliance::of_pins(&pins).unwrap();
    assert_eq!(c.stiffness_n_per_m, 30_000.0);
    assert!((c.anchor_from_fracture_m - 0.14).abs() < 1e-15);
    // 1e4 * 0.04^2 + 2e4 * 0.02^2 = 16 + 8 = 24 N m/rad.
    assert!((c.rotational_stiffness_nm_per_rad - 24.0).abs() < 1e-9);
    assert!(sim::PinCompliance::of_pins(&[]).is_none());
    // Pins outside the distal fragment are refused.
    let spec = AnatomySpec {
        distal_pins: vec![sim::PinSpec {
            distance_from_fracture_m: 0.5,
            stiffness_n_per_m: 1.0,
        }],
        ..AnatomySpec::default()
    };
    assert!(
        Anatomy::new(&spec)
            .unwrap_err()
            .to_string()
            .contains("distal pin 0")
    );
}
