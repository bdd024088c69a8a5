//! The five-step planner: it ends at anatomical alignment, runs its steps in order with each
//! changing only what it should, respects its speed limits, and its pre-flight checks refuse
//! constructed violations of each kind with the right message.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use robot_model::RobotModel;
use sim::{
    Anatomy, AnatomySpec, CheckKind, CheckOptions, CheckReport, CheckWorkspace, Fracture, Plan,
    PlanInput, PlanOptions, StepKind, check_plan,
};

fn model() -> RobotModel {
    RobotModel::robossis().unwrap()
}

fn anatomy(fracture: Fracture) -> Anatomy {
    Anatomy::new(&AnatomySpec {
        fracture,
        ..AnatomySpec::default()
    })
    .unwrap()
}

/// Plan input from the true anatomy, with the marker frame taken as the base frame.
fn truth_input(model: &RobotModel, anatomy: &Anatomy) -> PlanInput {
    PlanInput {
        marker_from_proximal: anatomy.base_from_proximal,
        marker_from_distal: anatomy.base_from_proximal * anatomy.proximal_from_distal_start,
        base_from_marker: Isometry3::identity(),
        base_from_ring_start: model.base_from_ring_home,
        proximal_from_distal_target: nalgebra::Isometry3::identity(),
    }
}

fn check(model: &RobotModel, anatomy: &Anatomy, plan: &Plan, options: CheckOptions) -> CheckReport {
    check_plan(
        model,
        anatomy,
        plan,
        &options,
        &mut CheckWorkspace::default(),
    )
}

fn clinical_fracture() -> impl Strategy<Value = Fracture> {
    (
        0.0..0.040f64,
        prop::array::uniform2(-0.020..0.020f64),
        prop::array::uniform2(-25f64.to_radians()..25f64.to_radians()),
        -30f64.to_radians()..30f64.to_radians(),
    )
        .prop_filter("angulation up to 25 degrees in all", |(_, _, a, _)| {
            a[0].hypot(a[1]) <= 25f64.to_radians()
        })
        .prop_map(
            |(overlap_m, translation_m, angulation_rad, rotation_rad)| Fracture {
                overlap_m,
                translation_m,
                angulation_rad,
                rotation_rad,
                ..Fracture::default()
            },
        )
}

fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.translation.vector.norm(), d.rotation.angle())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn plan_from_truth_ends_at_anatomical_alignment(fracture in clinical_fracture()) {
        let m = model();
        let a = anatomy(fracture);
        let plan = Plan::new(&m, &truth_input(&m, &a), &PlanOptions::default()).unwrap();
        let last = plan.samples.last().unwrap();
        // The planned relative pose is the identity...
        let (dt, dr) = pose_error(&last.proximal_from_distal, &Isometry3::identity());
        prop_assert!(dt < 1e-9 && dr < 1e-9, "planned end off by {dt:e} m, {dr:e} rad");
        // ...and so is the pose the final setpoints give through forward kinematics.
        let setpoints = last.actuated.expect("final pose reachable");
        let ring = m.forward_kinematics(&setpoints, None).unwrap().base_from_ring;
        let base_from_distal = ring * plan.ring_from_distal;
        let (dt, dr) = pose_error(&a.base_from_proximal, &base_from_distal);
        prop_assert!(dt < 1e-9 && dr < 1e-9, "kinematic end off by {dt:e} m, {dr:e} rad");
    }

    #[test]
    fn steps_run_in_order_and_each_changes_only_its_own_motion(fracture in clinical_fracture()) {
        let m = model();
        let a = anatomy(fracture);
        let plan = Plan::new(&m, &truth_input(&m, &a), &PlanOptions::default()).unwrap();
        let kinds: Vec<_> = plan.steps.iter().map(|s| s.kind).collect();
        prop_assert_eq!(kinds, StepKind::ALL.to_vec());
        for pair in plan.steps.windows(2) {
            prop_assert!(pair[0].end_s == pair[1].start_s && pair[0].end == pair[1].start);
        }
        let mut last_step = 0;
        for s in &plan.samples {
            prop_assert!(s.step >= last_step, "steps out of order");
            last_step = s.step;
            let step = &plan.steps[s.step];
            let (p0, p) = (step.start.translation.vector, s.proximal_from_distal.translation.vector);
            let dr = step.start.rotation.inverse() * s.proximal_from_distal.rotation;
            let turned = s.proximal_from_distal.rotation * step.start.rotation.inverse();
            let tol = 1e-12;
            match step.kind {
                StepKind::Distract | StepKind::Approach => {
                    prop_assert!(dr.angle() < tol && (p.x - p0.x).abs() < tol && (p.y - p0.y).abs() < tol);
                }
                StepKind::Angulate => {
                    // About the distal fracture end, by a rotation whose axis is across z.
                    prop_assert!((p - p0).norm() < tol);
                    prop_assert!(turned.scaled_axis().z.abs() < tol);
                }
                StepKind::Translate => {
                    prop_assert!(dr.angle() < tol && (p.z - p0.z).abs() < tol);
                }
                StepKind::Rotate => {
                    prop_assert!((p - p0).norm() < 1e-9);
                    let axis = turned.scaled_axis();
                    prop_assert!(axis.x.abs() < tol && axis.y.abs() < tol);
                }
            }
        }
        // After step 2 the axes are parallel; after step 3 they coincide.
        let after2 = plan.steps[1].end;
        prop_assert!((after2.rotation * Vector3::z() - Vector3::z()).norm() < 1e-12);
        let after3 = plan.steps[2].end.translation.vector;
        prop_assert!(after3.x.abs() < 1e-12 && after3.y.abs() < 1e-12);
    }

    #[test]
    fn profiles_respect_the_speed_limits(fracture in clinical_fracture()) {
        let m = model();
        let a = anatomy(fracture);
        let options = PlanOptions::default();
        let plan = Plan::new(&m, &truth_input(&m, &a), &options).unwrap();
        for s in &plan.samples {
            let (v, w) = s.twist_in_proximal;
            // The translational limit binds on pure translations; rotations about the fracture
            // end move the end itself not at all.
            prop_assert!(v.norm() <= options.max_speed_m_per_s * (1.0 + 1e-9) || w.norm() > 0.0);
            prop_assert!(w.norm() <= options.max_rate_rad_per_s * (1.0 + 1e-9));
        }
        // Finite differences of the sampled poses agree, and speeds are zero at step ends.
        for pair in plan.samples.windows(2) {
            let dt = pair[1].time_s - pair[0].time_s;
            if dt <= 0.0 || pair[0].step != pair[1].step {
                continue;
            }
            let (dp, da) = pose_error(&pair[0].proximal_from_distal, &pair[1].proximal_from_distal);
            let kind = plan.steps[pair[0].step].kind;
            if kind != StepKind::Angulate && kind != StepKind::Rotate {
                prop_assert!(dp / dt <= options.max_speed_m_per_s * (1.0 + 1e-6));
            }
            prop_assert!(da / dt <= options.max_rate_rad_per_s * (1.0 + 1e-6));
        }
        for step in &plan.steps {
            for s in plan.samples.iter().filter(|s| s.time_s == step.start_s || s.time_s == step.end_s) {
                let (v, w) = s.twist_in_proximal;
                prop_assert!(v.norm() < 1e-12 && w.norm() < 1e-12);
            }
        }
    }
}

#[test]
fn default_fracture_passes_every_check() {
    let m = model();
    let a = anatomy(Fracture::default());
    let plan = Plan::new(&m, &truth_input(&m, &a), &PlanOptions::default()).unwrap();
    let report = check(&m, &a, &plan, CheckOptions::default());
    assert!(
        report.passed(),
        "{:?}",
        report.violations.first().map(ToString::to_string)
    );
    assert_eq!(report.samples_checked, plan.samples.len());
    // The record serializes with five named steps.
    let json = serde_json::to_value(plan.record()).unwrap();
    let names: Vec<_> = json["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["distract", "angulate", "translate", "rotate", "approach"]
    );
    assert!(plan.table().contains("distract"));
}

fn assert_no(report: &CheckReport, kind: CheckKind) {
    assert!(
        report.violations.iter().all(|v| v.check != kind),
        "unexpected {kind:?}: {:?}",
        report.violations
    );
}

fn first(report: &CheckReport, kind: CheckKind) -> &sim::Violation {
    report
        .violations
        .iter()
        .find(|v| v.check == kind)
        .unwrap_or_else(|| panic!("no {kind:?} in {:?}", report.violations))
}

#[test]
fn stroke_violation_is_refused_with_joint_value_and_limit() {
    let m = model();
    let a = anatomy(Fracture {
        overlap_m: 0.04,
        translation_m: [0.0, 0.035],
        ..Fracture::default()
    });
    let mut input = truth_input(&m, &a);
    // Images taken with the ring already 100 mm out: distraction pushes the arms past 140 mm.
    input.base_from_ring_start.translation.vector.z += 0.10;
    let plan = Plan::new(&m, &input, &PlanOptions::default()).unwrap();
    let report = check(&m, &a, &plan, CheckOptions::default());
    assert_eq!(
        report.violations.len(),
        1,
        "stops at the first violation by default"
    );
    let v = first(&report, CheckKind::JointRange);
    assert_eq!(v.step, "distract");
    assert!(
        v.subject.ends_with("_extend") && v.limit == 0.14 && v.value > 0.14,
        "{v:?}"
    );
    assert!(v.to_string().starts_with("step distract, t = "), "{v}");
    assert!(
        v.message.contains("is outside [-80.000, 140.000] mm"),
        "{v}"
    );
}

#[test]
fn unreachable_pose_is_refused() {
    let m = model();
    let a = anatomy(Fracture::default());
    let mut input = truth_input(&m, &a);
    // An estimate that puts the distal fragment 280 mm distal of the proximal one: closing
    // that gap would drive the moving ring onto the fixed ring's universal joints.
    input.marker_from_distal = a.base_from_proximal * Isometry3::translation(0.0, 0.0, 0.28);
    let plan = Plan::new(&m, &input, &PlanOptions::default()).unwrap();
    let report = check(
        &m,
        &a,
        &plan,
        CheckOptions {
            all_violations: true,
            ..CheckOptions::default()
        },
    );
    let v = first(&report, CheckKind::Reach);
    assert_eq!(v.step, "approach");
    assert!(v.message.starts_with("unreachable: arm "), "{v}");
    // With every violation listed, the stroke is reported before the collapse.
    assert!(
        report
            .violations
            .iter()
            .any(|v| v.check == CheckKind::JointRange)
    );
    assert!(report.violations.len() > 1);
}

#[test]
fn poor_conditioning_is_refused() {
    let m = model();
    let a = anatomy(Fracture::default());
    let plan = Plan::new(&m, &truth_input(&m, &a), &PlanOptions::default()).unwrap();
    let report = check(
        &m,
        &a,
        &plan,
        CheckOptions {
            min_inverse_condition: 0.9,
            ..CheckOptions::default()
        },
    );
    let v = first(&report, CheckKind::Conditioning);
    assert_eq!((v.step, v.time_s), ("distract", 0.0));
    assert!((v.value - 0.2959).abs() < 1e-3 && v.limit == 0.9);
    assert!(v.message.contains("below 0.9000"), "{v}");
}

#[test]
fn interpenetrating_fragments_are_refused() {
    let m = model();
    // An oblique (30 deg) fracture, fragments side by side 31 mm apart (clear of each other) and
    // overlapping 12 mm; with no distraction margin, step 1 stops with the ends level and step 3
    // slides the distal fragment's slanted end into the proximal one's.
    let a = anatomy(Fracture {
        overlap_m: 0.012,
        translation_m: [0.0, 0.031],
        angulation_rad: [0.0, 0.0],
        rotation_rad: 0.0,
        obliquity_rad: 30f64.to_radians(),
        ..Fracture::default()
    });
    let options = PlanOptions {
        distraction_margin_m: 0.0,
        ..PlanOptions::default()
    };
    let plan = Plan::new(&m, &truth_input(&m, &a), &options).unwrap();
    let report = check(&m, &a, &plan, CheckOptions::default());
    let v = first(&report, CheckKind::Interpenetration);
    assert_eq!(v.step, "translate");
    assert!(
        v.value > v.limit && v.limit == 1e-4 && v.message.contains("interpenetrate by"),
        "{v}"
    );
    // The slanted ends reach r tan(30 deg) = 7.8 mm past the axis point each way: a margin of
    // twice that plus 10 mm clears them, and the same fracture passes.
    let options = PlanOptions {
        distraction_margin_m: 0.026,
        ..PlanOptions::default()
    };
    let plan = Plan::new(&m, &truth_input(&m, &a), &options).unwrap();
    let report = check(&m, &a, &plan, CheckOptions::default());
    assert_no(&report, CheckKind::Interpenetration);
}

#[test]
fn regression_oblique_faces_met_in_the_translation_at_the_default_margin() {
    // The Monte Carlo's fractures 24 to 30 deg oblique were refused (the faces interpenetrating
    // by 0.10 to 0.15 mm while the distal fragment moved across): step 1 parted the ends by the
    // 10 mm margin alone, less than the two slanted faces reach along the axis (2 r tan 30 deg =
    // 15.6 mm here). With each face's reach given, step 1 parts them by the margin and both
    // reaches, and the default margin clears the faces.
    let m = model();
    let obliquity = 30f64.to_radians();
    let a = anatomy(Fracture {
        overlap_m: 0.012,
        translation_m: [0.0, 0.031],
        angulation_rad: [0.0, 0.0],
        rotation_rad: 0.0,
        obliquity_rad: obliquity,
        ..Fracture::default()
    });
    let plan = Plan::new(&m, &truth_input(&m, &a), &PlanOptions::default()).unwrap();
    let report = check(&m, &a, &plan, CheckOptions::default());
    assert_eq!(
        first(&report, CheckKind::Interpenetration).step,
        "translate"
    );
    // The distal fragment comes in from the slope's high side (+y): its face's low rim passes
    // over the proximal face's high rim, so the ends part by the margin and both reaches (to
    // the 0.12 mm the poses are sampled at, times the slope).
    let faces = sim::Faces {
        normal_in_proximal: a.fracture.plane_normal(),
        radius_m: a.model.face_extent_m,
    };
    let options = PlanOptions {
        faces,
        ..PlanOptions::default()
    };
    let plan = Plan::new(&m, &truth_input(&m, &a), &options).unwrap();
    let report = check(&m, &a, &plan, CheckOptions::default());
    assert_no(&report, CheckKind::Interpenetration);
    let parted = plan.steps[0].end.translation.z;
    let both = 0.010 + 2.0 * faces.reach_m();
    assert!(
        parted <= both + 1e-12 && parted > both - 0.12e-3 * obliquity.tan(),
        "{parted}"
    );
}

#[test]
fn an_overlap_present_at_the_start_is_not_the_plans_doing() {
    let m = model();
    // 20 mm of overlap with the shafts only 10 mm apart: they intersect already (as an
    // estimate's error can make them); distraction only reduces that, so it is not refused.
    let a = anatomy(Fracture {
        overlap_m: 0.02,
        translation_m: [0.0, 0.01],
        ..Fracture::default()
    });
    let plan = Plan::new(&m, &truth_input(&m, &a), &PlanOptions::default()).unwrap();
    let report = check(&m, &a, &plan, CheckOptions::default());
    assert_no(&report, CheckKind::Interpenetration);
}

#[test]
fn penetration_depth_matches_hand_computation() {
    let a = anatomy(Fracture::default());
    assert_eq!(a.penetration_m(&Isometry3::identity(), 0.05), 0.0);
    // Coaxial, distal end 5 mm inside the proximal fragment: 5 mm deep.
    let depth = a.penetration_m(&Isometry3::translation(0.0, 0.0, -0.005), 0.05);
    assert!((depth - 0.005).abs() < 1e-12, "{depth}");
    // Side by side, 30 mm apart (more than the 27 mm diameter): none.
    assert_eq!(
        a.penetration_m(&Isometry3::translation(0.03, 0.0, -0.02), 0.05),
        0.0
    );
    // 25 mm apart, overlapping by 20 mm: the shafts overlap by 2 mm radially.
    let depth = a.penetration_m(&Isometry3::translation(0.025, 0.0, -0.02), 0.05);
    assert!((depth - 0.002).abs() < 1e-9, "{depth}");
}

#[test]
fn actuator_overload_is_refused() {
    let m = model();
    let mut spec = AnatomySpec::default();
    spec.muscles.stiffness_scale = 20.0;
    spec.muscles.pretension_scale = 20.0;
    let a = Anatomy::new(&spec).unwrap();
    let plan = Plan::new(&m, &truth_input(&m, &a), &PlanOptions::default()).unwrap();
    let report = check(&m, &a, &plan, CheckOptions::default());
    let v = first(&report, CheckKind::ActuatorEffort);
    // The swing motors (80 N m) give out before the linear actuators (1500 N).
    assert!(
        v.subject.ends_with("_swing") && v.value.abs() > 80.0 && v.limit == 80.0,
        "{v:?}"
    );
    assert!(v.message.contains("exceeds its rating 80.0 N m"), "{v}");
    // Raising the swing ratings moves the refusal to the extend actuators.
    let text = robot_model::ROBOSSIS_URDF.replace("effort=\"80\"", "effort=\"100000\"");
    let strong = RobotModel::from_urdf_str(&text).unwrap();
    let report = check(&strong, &a, &plan, CheckOptions::default());
    let v = first(&report, CheckKind::ActuatorEffort);
    assert!(
        v.subject.ends_with("_extend") && v.value.abs() > 1500.0,
        "{v:?}"
    );
    assert!(v.message.contains("exceeds its rating 1500.0 N"), "{v}");
}

#[test]
fn actuator_speed_is_refused() {
    let m = model();
    let a = anatomy(Fracture::default());
    let options = PlanOptions {
        max_speed_m_per_s: 0.02,
        ..PlanOptions::default()
    };
    let plan = Plan::new(&m, &truth_input(&m, &a), &options).unwrap();
    let report = check(&m, &a, &plan, CheckOptions::default());
    let v = first(&report, CheckKind::ActuatorSpeed);
    assert_eq!(v.step, "distract");
    assert!(
        v.value.abs() > 0.01 && v.limit == 0.01 && v.message.contains("mm/s"),
        "{v}"
    );
}

#[test]
fn bad_planner_input_is_an_error() {
    let m = model();
    let a = anatomy(Fracture::default());
    let mut input = truth_input(&m, &a);
    input.marker_from_distal.translation.vector.x = f64::NAN;
    let err = Plan::new(&m, &input, &PlanOptions::default()).unwrap_err();
    assert!(err.to_string().contains("marker_from_distal"), "{err}");
    let err = Plan::new(
        &m,
        &truth_input(&m, &a),
        &PlanOptions {
            sample_rate_hz: 0.0,
            ..PlanOptions::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("sample_rate_hz"), "{err}");
    let _ = (
        Translation3::new(0.0, 0.0, 0.0),
        UnitQuaternion::<f64>::identity(),
    );
}

#[test]
fn the_pull_on_the_bone_is_refused_where_it_and_its_margin_pass_the_monitors_trip_level() {
    // The plan's peak pull, recomputed here from the muscle model at every sample, is the
    // check's; a trip level just above it with the margin passes, just below refuses at the
    // sample where the pull with the margin first passes it.
    let m = model();
    let a = anatomy(Fracture::default());
    let plan = Plan::new(&m, &truth_input(&m, &a), &PlanOptions::default()).unwrap();
    let mut muscles = sim::anatomy::muscles::MuscleState::default();
    let pulls: Vec<f64> = plan
        .samples
        .iter()
        .map(|s| {
            a.muscles.evaluate(
                &s.proximal_from_distal,
                Some(s.twist_in_proximal),
                &mut muscles,
            );
            muscles.force_on_distal_n.norm()
        })
        .collect();
    let peak = pulls.iter().copied().fold(0.0, f64::max);
    let free = check(&m, &a, &plan, CheckOptions::default());
    assert!((free.peak_pin_pull_n - peak).abs() <= 1e-9 * peak);
    let margin = 0.02;
    let at = |trip: f64| CheckOptions {
        bone_force_trip_n: Some(trip),
        bone_force_margin_fraction: margin,
        ..CheckOptions::default()
    };
    let above = check(&m, &a, &plan, at(peak * (1.0 + margin) * 1.001));
    assert!(above.passed(), "{:?}", above.violations);
    let trip = peak * (1.0 + margin) * 0.999;
    let below = check(&m, &a, &plan, at(trip));
    let v = &below.violations[0];
    assert_eq!(v.check, CheckKind::BoneForce, "{v}");
    let first = pulls
        .iter()
        .position(|p| p * (1.0 + margin) > trip)
        .unwrap();
    assert_eq!(v.time_s, plan.samples[first].time_s, "{v}");
}
