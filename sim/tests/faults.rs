//! Each injected fault against what is expected of it independently (the statics, the
//! Jacobian, the muscle law, the pins' stiffness), the safety monitor's thresholds and stop
//! times, and bitwise-identical repeated runs.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::sync::Arc;

use nalgebra::{Vector3, Vector6};
use robot_model::{ActuatorId, ActuatorKind};
use sim::twin::PushTarget;
use sim::twin::{Fault, FaultEffect};
use sim::{
    Anatomy, AnatomySpec, FaultSchedule, SafetyLimits, SafetySection, StopCategory, Twin,
    TwinModel, TwinOptions, TwinState,
};

mod common;
use common::{home_setpoints, relaxed_weightless, robot};

fn fault(effect: FaultEffect, start_s: f64, end_s: f64) -> FaultSchedule {
    FaultSchedule {
        faults: vec![Fault {
            effect,
            start_s,
            end_s,
        }],
    }
}

/// A twin at the home pose with `faults` and the monitor (`safety`), options `options`.
fn twin(
    anatomy: Arc<Anatomy>,
    faults: FaultSchedule,
    safety: Option<SafetyLimits>,
    options: TwinOptions,
) -> Twin {
    let robot = robot();
    let at = robot.base_from_ring_home;
    let model = TwinModel::new(robot, anatomy, &at, options)
        .unwrap()
        .with_supervision(faults, safety);
    Twin::new(Arc::new(model), &at).unwrap()
}

/// Hold `q` for `steps` steps.
fn hold(twin: &mut Twin, q: &[f64; 6], steps: usize) -> TwinState {
    for _ in 0..steps {
        twin.step(q, &[0.0; 6]).unwrap();
    }
    twin.state().clone()
}

/// The statics of the ring at the actuated values the twin measured, under `load` (force,
/// moment about the ring origin).
fn statics_at_measured(state: &TwinState, load: &Vector6<f64>) -> [f64; 6] {
    let robot = robot();
    let q: [f64; 6] = std::array::from_fn(|k| {
        let id = ActuatorId::ALL[k];
        state.joint_values[id.arm][if id.kind == ActuatorKind::Swing { 0 } else { 2 }]
    });
    let ik = robot
        .forward_kinematics(&q, Some(&state.base_from_ring))
        .unwrap();
    robot.statics(&ik, load).unwrap().actuator_efforts
}

/// Each effort within 1 % of the statics, or of a tenth of the largest of its kind where the
/// statics value is smaller than that (as in the twin's own equilibrium test).
fn assert_efforts_match(got: &[f64; 6], want: &[f64; 6], what: &str) {
    for id in ActuatorId::ALL {
        let k = id.index();
        let largest = ActuatorId::ALL
            .iter()
            .filter(|o| o.kind == id.kind)
            .map(|o| want[o.index()].abs())
            .fold(0.0, f64::max);
        // Never below 1 mN or mN·m: the iterative solver's noise around a zero effort.
        let tolerance = (0.01 * want[k].abs().max(0.1 * largest)).max(1e-3);
        assert!(
            (got[k] - want[k]).abs() <= tolerance,
            "{what}: actuator {k}: twin {:.4}, statics {:.4} (tolerance {tolerance:.4})\n twin {got:?}\n statics {want:?}",
            got[k],
            want[k]
        );
    }
}

#[test]
fn after_a_stall_the_efforts_equal_the_statics_with_that_joint_locked() {
    for base in common::each_formulation() {
        // Arm 2's extend jams; then a new load comes on. Five servos and the jammed screw hold it:
        // every effort, the jammed joint's reaction included, is the statics at the measured pose.
        let stalled = ActuatorId {
            arm: 1,
            kind: ActuatorKind::Extend,
        };
        let mut twin = twin(
            relaxed_weightless(),
            fault(
                FaultEffect::ActuatorStall { actuator: stalled },
                0.1,
                f64::INFINITY,
            ),
            None,
            base,
        );
        let q = home_setpoints();
        hold(&mut twin, &q, 100);
        let (force, moment) = (
            Vector3::new(40.0, -30.0, -400.0),
            Vector3::new(3.0, -2.0, 4.0),
        );
        twin.set_extra_load(Some((force, moment)));
        let state = hold(&mut twin, &q, 1500);
        let load = Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z);
        let want = statics_at_measured(&state, &load);
        assert_efforts_match(&state.actuator_efforts, &want, "stalled arm 2 extend");
        // The jammed screw did not move under the new load (it is held, not servoed).
        let moved = (state.joint_values[1][2] - q[stalled.index()]).abs();
        assert!(moved < 2e-5, "the jammed joint moved {moved} m");
    }
}

#[test]
fn an_encoder_offset_moves_the_ring_by_the_offset_mapped_through_the_kinematics() {
    for options in common::each_formulation() {
        encoder_offset_moves_the_ring(options);
    }
}

fn encoder_offset_moves_the_ring(options: TwinOptions) {
    // The controller holds what it believes: the true joint sits `offset` short of the
    // setpoint, and the ring moves where the forward kinematics of the true joints put it.
    let robot = robot();
    let actuator = ActuatorId {
        arm: 0,
        kind: ActuatorKind::Extend,
    };
    let offset = 1e-3;
    let mut twin = twin(
        relaxed_weightless(),
        fault(
            FaultEffect::EncoderOffset {
                actuator,
                offset,
                drift_per_s: 0.0,
            },
            0.2,
            f64::INFINITY,
        ),
        None,
        options,
    );
    let q = home_setpoints();
    let before = hold(&mut twin, &q, 50);
    let after = hold(&mut twin, &q, 1500);
    // The exact answer: the forward kinematics of the true joints (the setpoints, the faulted
    // one `offset` short) against that of the setpoints. (The Jacobian's first-order answer is
    // 1.27 um, 0.25 %, off it in y: too coarse for a 1 % check.)
    let mut q_true = q;
    q_true[actuator.index()] -= offset;
    let fk = |q: &[f64; 6]| {
        robot
            .forward_kinematics(q, Some(&before.base_from_ring))
            .unwrap()
            .base_from_ring
    };
    let (exact_before, exact_after) = (fk(&q), fk(&q_true));
    let linear = exact_after.translation.vector - exact_before.translation.vector;
    let angular = (exact_after.rotation * exact_before.rotation.inverse()).scaled_axis();
    let moved = after.base_from_ring.translation.vector - before.base_from_ring.translation.vector;
    let turned =
        (after.base_from_ring.rotation * before.base_from_ring.rotation.inverse()).scaled_axis();
    // Measured: 5e-9 of the motion off, with either formulation of the arms. At 6af3302 the
    // ring moved 0.98 % more than this, at every solver setting. The one change on this path
    // since is 4e50343: faults no longer act on the settling twin. This fault is due at 0.2 s,
    // inside the 0.5 s settling, so it used to wind the servo integrators up against the
    // offset before t = 0, and the "before" pose was not the setpoints' one. (Not re-run at the
    // old commit.)
    assert!(
        (moved - linear).norm() <= 1e-6 * linear.norm(),
        "{:?} arms: ring moved {moved:?} m, the kinematics say {linear:?} m",
        options.arms
    );
    assert!(
        (turned - angular).norm() <= 1e-6 * angular.norm() + 1e-12,
        "{:?} arms: ring turned {turned:?} rad, the kinematics say {angular:?} rad",
        options.arms
    );
    let true_joint = after.joint_values[0][2];
    assert!(
        (true_joint - (q[actuator.index()] - offset)).abs() < 1e-5,
        "the joint is at {true_joint} m, setpoint {} m less the offset",
        q[actuator.index()]
    );
}

#[test]
fn a_weak_drive_gives_no_more_than_its_fraction_of_the_rating_and_falls_behind() {
    for base in common::each_formulation() {
        let robot = robot();
        let actuator = ActuatorId {
            arm: 0,
            kind: ActuatorKind::Extend,
        };
        let fraction = 0.05;
        let limit = fraction * robot.actuator(actuator).effort_rating;
        let mut twin = twin(
            relaxed_weightless(),
            fault(
                FaultEffect::ActuatorWeak { actuator, fraction },
                0.1,
                f64::INFINITY,
            ),
            None,
            TwinOptions {
                // The twin's own saturation stop is what this drive would hit: keep it out of the way.
                saturation_limit_s: 100.0,
                ..base
            },
        );
        let q = home_setpoints();
        hold(&mut twin, &q, 50);
        // A load that needs more than the weakened drive has.
        let force = Vector3::new(0.0, 0.0, -600.0);
        twin.set_extra_load(Some((force, Vector3::zeros())));
        let mut peak: f64 = 0.0;
        // Until the joint, unable to hold, runs to its end stop (the twin stops there).
        for _ in 0..500 {
            let Ok(s) = twin.step(&q, &[0.0; 6]) else {
                break;
            };
            peak = peak.max(s.actuator_efforts[actuator.index()].abs());
        }
        let state = twin.state();
        let need = statics_at_measured(state, &Vector6::new(0.0, 0.0, -600.0, 0.0, 0.0, 0.0));
        assert!(
            need[actuator.index()].abs() > limit,
            "the load must need more than the limit"
        );
        assert!(
            peak <= limit * 1.001,
            "peak {peak} N over the weakened limit {limit} N"
        );
        assert!(
            peak >= limit * 0.99,
            "peak {peak} N: the drive should be at its limit {limit} N"
        );
        let lag = (state.joint_values[0][2] - q[actuator.index()]).abs();
        assert!(lag > 1e-4, "the weak drive should fall behind: {lag} m");
    }
}

#[test]
fn a_spasm_multiplies_every_muscle_tension_by_its_factor() {
    let spec = AnatomySpec {
        gravity_in_base: Vector3::zeros(),
        ..AnatomySpec::default()
    };
    let anatomy = Arc::new(Anatomy::new(&spec).unwrap());
    let factor = 1.8;
    let mut twin = twin(
        anatomy.clone(),
        fault(
            FaultEffect::MuscleSpasm {
                factor,
                ramp_s: 0.2,
            },
            0.1,
            f64::INFINITY,
        ),
        None,
        TwinOptions::default(),
    );
    let q = home_setpoints();
    let before = hold(&mut twin, &q, 40);
    let after = hold(&mut twin, &q, 400);
    // The law at the lengths after, from the muscle model itself (not the twin's tensions).
    for (i, m) in anatomy.muscles.muscles.iter().enumerate() {
        let law = m.tension(after.muscle_lengths_m[i], 0.0);
        let want = (factor * law).min(m.max_force_n);
        let got = after.muscle_tensions_n[i];
        assert!(
            (got - want).abs() <= 1e-3 * want.max(1.0),
            "{}: {got} N under the spasm, {want} N expected (before {} N)",
            m.name,
            before.muscle_tensions_n[i]
        );
    }
    assert!(after.total_muscle_tension_n() > 1.5 * before.total_muscle_tension_n());
}

#[test]
fn loosened_pins_let_the_fragment_slip_by_the_push_over_the_remaining_stiffness() {
    for base in common::each_formulation() {
        // An axial push on the fragment through its axis: the pins' anchor gives way by F / k, and
        // by F / (fraction k) once they have loosened.
        let stiffness = 2.0e5;
        let anatomy = relaxed_weightless();
        let axis = anatomy.base_from_proximal * anatomy.proximal_from_distal_start * Vector3::z();
        let force = axis * 150.0;
        let fraction = 0.25;
        let faults = FaultSchedule {
            faults: vec![
                Fault {
                    effect: FaultEffect::ExternalPush {
                        force_n: force,
                        on: PushTarget::Fragment,
                    },
                    start_s: 0.0,
                    end_s: f64::INFINITY,
                },
                Fault {
                    effect: FaultEffect::PinLoosening {
                        fraction,
                        ramp_s: 0.0,
                    },
                    start_s: 1.5,
                    end_s: f64::INFINITY,
                },
            ],
        };
        let options = TwinOptions {
            pin_compliance: Some(sim::PinCompliance {
                stiffness_n_per_m: stiffness,
                rotational_stiffness_nm_per_rad: 1e5,
                anchor_from_fracture_m: 0.05,
            }),
            substeps: base.arms.substeps(true),
            ..base
        };
        let mut twin = twin(anatomy, faults, None, options);
        let q = home_setpoints();
        let slip = |s: &TwinState| {
            let ring_from_distal = s.base_from_ring.inverse() * s.base_from_distal;
            let start = {
                let robot = robot();
                let a = relaxed_weightless();
                robot.base_from_ring_home.inverse()
                    * a.base_from_proximal
                    * a.proximal_from_distal_start
            };
            (start.inverse() * ring_from_distal)
                .translation
                .vector
                .norm()
        };
        let firm = hold(&mut twin, &q, 700);
        let loose = hold(&mut twin, &q, 1500);
        let (d_firm, d_loose) = (slip(&firm), slip(&loose));
        let (want_firm, want_loose) = (
            force.norm() / stiffness,
            force.norm() / (fraction * stiffness),
        );
        assert!(
            (d_firm - want_firm).abs() <= 0.02 * want_firm,
            "firm pins: slip {d_firm} m, F/k {want_firm} m"
        );
        assert!(
            (d_loose - want_loose).abs() <= 0.02 * want_loose,
            "loosened pins: slip {d_loose} m, F/(fraction k) {want_loose} m"
        );
    }
}

#[test]
fn a_push_on_the_ring_adds_its_statics_to_the_efforts() {
    for base in common::each_formulation() {
        let force = Vector3::new(-80.0, 60.0, 150.0);
        let mut twin = twin(
            relaxed_weightless(),
            fault(
                FaultEffect::ExternalPush {
                    force_n: force,
                    on: PushTarget::Ring,
                },
                0.1,
                f64::INFINITY,
            ),
            None,
            base,
        );
        let q = home_setpoints();
        let state = hold(&mut twin, &q, 1500);
        let want = statics_at_measured(
            &state,
            &Vector6::new(force.x, force.y, force.z, 0.0, 0.0, 0.0),
        );
        assert_efforts_match(&state.actuator_efforts, &want, "push on the ring");
    }
}

#[test]
fn regression_a_slipping_brake_pulled_back_to_where_it_engaged_at_its_full_rating() {
    // The multibody drives once kept a slipping brake's lock anchored where it engaged for the
    // rest of the control step: its pull back, 100 times a servo's stiffness, passed the
    // holding effort either way, and the brake swung its joint at its full rating from side to
    // side (the default reduction's power loss at 25.17 s: an extend at 1500 N, then -1500 N,
    // 2 mm of slip). Power is cut while the ring moves; the brakes must take it and hold.
    for base in common::each_formulation() {
        brakes_take_a_moving_ring_and_hold_it(base);
    }
}

#[test]
fn regression_a_brake_that_slipped_in_part_of_a_step_was_pulled_back_at_its_full_rating() {
    // Then the slip was kept for the step only: the plant moves a brake's anchor when a whole
    // step's mean effort is at its limit, and at fine substeps (a transient's 80) a step that
    // slipped in some substeps and held in others left the anchor where the brake engaged;
    // the next step pulled back to it at 1500 N, and the ring crept 0.17 mm.
    let multibody = TwinOptions::of_arms(sim::ArmFormulation::Multibody, false);
    brakes_take_a_moving_ring_and_hold_it(TwinOptions {
        substeps: multibody.transient_substeps,
        ..multibody
    });
}

/// Power cut while the ring moves under a load: once the brakes have engaged, no drive is near
/// its rating and the ring is still.
fn brakes_take_a_moving_ring_and_hold_it(base: TwinOptions) {
    let robot = robot();
    let rating = robot.actuators().map(|a| a.effort_rating);
    let mut twin = twin(
        relaxed_weightless(),
        fault(FaultEffect::PowerLoss { brakes: true }, 0.2, f64::INFINITY),
        None,
        base,
    );
    twin.set_extra_load(Some((Vector3::new(0.0, 0.0, -300.0), Vector3::zeros())));
    let q0 = home_setpoints();
    // The extends moving out at 5 mm/s, as during a distraction.
    let rate: [f64; 6] = std::array::from_fn(|k| if k % 2 == 1 { 5e-3 } else { 0.0 });
    let mut states = Vec::new();
    for step in 1..=300 {
        let t = step as f64 * base.dt_s;
        let q: [f64; 6] = std::array::from_fn(|k| q0[k] + rate[k] * t);
        states.push(twin.step(&q, &rate).unwrap().clone());
    }
    // Once the brakes have engaged (10 ms after the cut) no drive is at its rating, and the
    // ring is held.
    let engaged = states
        .iter()
        .filter(|s| s.time_s > 0.2 + 0.010 + 2.0 * base.dt_s)
        .collect::<Vec<_>>();
    for s in &engaged {
        for (e, r) in s.actuator_efforts.iter().zip(rating) {
            assert!(
                e.abs() < 0.5 * r,
                "{:?} arms: an effort of {e} at {} s against a rating of {r}",
                base.arms,
                s.time_s
            );
        }
    }
    let (first, last) = (engaged[0], engaged[engaged.len() - 1]);
    let crept =
        (last.base_from_ring.translation.vector - first.base_from_ring.translation.vector).norm();
    assert!(
        crept < 1e-6,
        "{:?} arms: the braked ring crept {crept} m",
        base.arms
    );
}

#[test]
fn power_loss_with_brakes_holds_the_load_and_without_them_the_drives_carry_nothing() {
    for base in common::each_formulation() {
        let force = Vector3::new(0.0, 0.0, -300.0);
        let q = home_setpoints();
        let run = |brakes: bool| {
            let mut twin = twin(
                relaxed_weightless(),
                fault(FaultEffect::PowerLoss { brakes }, 0.2, f64::INFINITY),
                None,
                base,
            );
            twin.set_extra_load(Some((force, Vector3::zeros())));
            let before = hold(&mut twin, &q, 100);
            let mut after = Vec::new();
            for _ in 0..400 {
                match twin.step(&q, &[0.0; 6]) {
                    Ok(s) => after.push(s.clone()),
                    Err(_) => break,
                }
            }
            (before, after)
        };
        let (before, after) = run(true);
        let last = after.last().unwrap();
        let want = statics_at_measured(last, &Vector6::new(0.0, 0.0, force.z, 0.0, 0.0, 0.0));
        assert_efforts_match(&last.actuator_efforts, &want, "braked");
        let moved = (last.base_from_ring.translation.vector
            - before.base_from_ring.translation.vector)
            .norm();
        // The brakes' friction builds from nothing over their engagement time, so the ring gives
        // way at first: by less than the ring alone would fall under the load in that time (the
        // arms' inertia and the growing friction only slow it), 1/2 (F / m) t^2.
        let engage_s = SafetySection::default().brake_engage_ms * 1e-3;
        let ring_kg = robot().moving_ring_inertial.mass_kg;
        let free_fall = 0.5 * force.norm() / ring_kg * engage_s * engage_s;
        assert!(
            moved < free_fall,
            "the braked ring moved {moved} m, free fall {free_fall} m"
        );
        // Once engaged, it holds: still over the last 0.4 s.
        let settled = (last.base_from_ring.translation.vector
            - after[after.len() - 200].base_from_ring.translation.vector)
            .norm();
        assert!(settled < 1e-7, "the braked ring crept {settled} m");
        let (_, limp) = run(false);
        let first = &limp[0];
        assert!(
            first.actuator_efforts.iter().all(|e| e.abs() < 1e-9),
            "limp drives carry {:?}",
            first.actuator_efforts
        );
    }
}

#[test]
fn a_brake_loaded_past_its_holding_effort_slips_at_it_and_never_loads_its_drive_past_the_rating() {
    for base in common::each_formulation() {
        // Power lost with brakes under a load on the ring that the extends' brakes cannot hold
        // (they hold their rating): the ring keeps moving, and no drive carries more than its
        // rating at any step.
        let robot = robot();
        let rating = robot.actuators().map(|a| a.effort_rating);
        // A load whose statics at home ask each extend for more than its rating (the three share
        // it), put on once the brakes have engaged (the power goes at 0.2 s, and they take 10 ms).
        let force = Vector3::new(0.0, 0.0, -3.3 * rating[1]);
        let mut twin = twin(
            relaxed_weightless(),
            fault(FaultEffect::PowerLoss { brakes: true }, 0.2, f64::INFINITY),
            None,
            base,
        );
        let q = home_setpoints();
        hold(&mut twin, &q, 110);
        twin.set_extra_load(Some((force, Vector3::zeros())));
        let mut rings = Vec::new();
        for _ in 0..40 {
            // The slipping ring runs out of an extend's range in a few tens of ms.
            let Ok(s) = twin.step(&q, &[0.0; 6]) else {
                break;
            };
            for (e, r) in s.actuator_efforts.iter().zip(rating) {
                assert!(
                    e.abs() <= r * (1.0 + 1e-6),
                    "an effort of {e} against a rating of {r}"
                );
            }
            rings.push(s.base_from_ring.translation.vector);
        }
        // Under the load it keeps moving: the brakes slip.
        assert!(rings.len() > 3, "{} steps", rings.len());
        let late = (rings[rings.len() - 1] - rings[rings.len() - 2]).norm();
        assert!(
            late > 1e-6,
            "the ring held ({late} m in the last step): the brakes did not slip"
        );
    }
}

#[test]
fn regression_a_fault_in_the_first_half_second_acted_on_the_settling_twin() {
    // The twin settles for 0.5 s before t = 0 on the same clock the faults read, so a drive
    // weakened at 0.2 s was already weak when the run began. Settled, the drive still carries
    // its full share of the muscles' pull, and the fault starts when it is set to.
    let robot = robot();
    let rating = robot.actuator(ActuatorId::ALL[1]).effort_rating;
    let weak = FaultEffect::ActuatorWeak {
        actuator: ActuatorId::ALL[1],
        fraction: 1e-3,
    };
    let q = home_setpoints();
    let (mut twin, clean) = (
        twin(
            Arc::new(Anatomy::new(&AnatomySpec::default()).unwrap()),
            fault(weak, 0.2, f64::INFINITY),
            None,
            TwinOptions::default(),
        ),
        twin(
            Arc::new(Anatomy::new(&AnatomySpec::default()).unwrap()),
            FaultSchedule::default(),
            None,
            TwinOptions::default(),
        ),
    );
    let (held, expected) = (
        twin.state().actuator_efforts[1],
        clean.state().actuator_efforts[1],
    );
    assert!(
        expected.abs() > 1e-3 * rating,
        "the load on the drive, {expected} N"
    );
    assert_eq!(held, expected, "settled under the fault's effect");
    // 20 ms after the fault (the drive then gives way and, unmonitored, runs out of range).
    hold(&mut twin, &q, 110);
    assert!(
        twin.state().actuator_efforts[1].abs() <= 1e-3 * rating * 1.000_001,
        "the weakness did not start at 0.2 s"
    );
}

/// The monitor's limits with a category and the rest at their defaults.
fn limits(category: StopCategory) -> SafetyLimits {
    SafetyLimits {
        stop_category: category,
        ..SafetyLimits::of(&SafetySection::default())
    }
}

#[test]
fn the_monitor_trips_at_the_first_step_over_a_limit_and_never_before() {
    // A load on the ring growing step by step: the effort limit is crossed once, at the step
    // where the largest effort first passes its fraction of the rating.
    let robot = robot();
    // The estimated bone force and the servos' lag would see this load first: lift their
    // limits out of the way.
    let safety = SafetyLimits {
        bone_force_n: 5000.0,
        tracking_error_m: 0.05,
        tracking_error_rad: 0.5,
        ..limits(StopCategory::Category2)
    };
    let mut twin = twin(
        relaxed_weightless(),
        FaultSchedule::default(),
        Some(safety),
        TwinOptions::default(),
    );
    let q = home_setpoints();
    let ratings: Vec<f64> = robot.actuators().iter().map(|a| a.effort_rating).collect();
    let mut history = Vec::new();
    for k in 0..3000 {
        let f = -2.0 * k as f64;
        twin.set_extra_load(Some((Vector3::new(0.0, 0.0, f), Vector3::zeros())));
        let s = twin.step(&q, &[0.0; 6]).unwrap().clone();
        history.push(s);
        if twin.summary().safety.unwrap().stopped {
            break;
        }
    }
    let record = twin.summary().safety.unwrap();
    assert!(record.stopped, "the load should have tripped the monitor");
    let event = &record.events[0];
    assert_eq!(event.trigger, sim::Trigger::Effort);
    let at = history.iter().position(|s| s.step == event.step).unwrap();
    let ratio = |s: &TwinState| {
        s.actuator_efforts
            .iter()
            .zip(&ratings)
            .map(|(e, r)| e.abs() / r)
            .fold(0.0, f64::max)
    };
    assert!(ratio(&history[at]) > safety.effort_fraction);
    assert!(
        history[..at]
            .iter()
            .all(|s| ratio(s) <= safety.effort_fraction),
        "an earlier step was already over the limit"
    );
    let subject = robot
        .actuators()
        .iter()
        .position(|a| a.name == event.subject)
        .unwrap();
    assert!((event.limit - safety.effort_fraction * ratings[subject]).abs() < 1e-9);
    assert!((event.value - history[at].actuator_efforts[subject].abs()).abs() < 1e-9);
}

#[test]
fn each_stop_category_ends_in_its_own_time_after_the_trip() {
    for base in common::each_formulation() {
        // A stall that trips the tracking limit; the stop ends after the brake engagement (0), the
        // ramp and the engagement (1), or the ramp (2), to within one step.
        let q = home_setpoints();
        let stalled = ActuatorId {
            arm: 1,
            kind: ActuatorKind::Extend,
        };
        for category in [
            StopCategory::Category0,
            StopCategory::Category1,
            StopCategory::Category2,
        ] {
            let safety = limits(category);
            let mut twin = twin(
                relaxed_weightless(),
                fault(
                    FaultEffect::ActuatorStall { actuator: stalled },
                    0.05,
                    f64::INFINITY,
                ),
                Some(safety),
                base,
            );
            // Move the stalled joint's setpoint away at 5 mm/s until the tracking limit trips.
            let mut target = q;
            for _ in 0..400 {
                target[stalled.index()] += 5e-3 * 0.002;
                twin.step(&target, &[0.0; 6]).unwrap();
            }
            let record = twin.summary().safety.unwrap();
            let trip = record.events[0].time_s;
            let done = record.stop_completed_s.unwrap();
            let expected = safety.stop_duration_s();
            assert!(
                (done - trip - expected).abs() <= 0.002 + 1e-9,
                "{category:?}: stopped {} ms after the trip, expected {} ms",
                (done - trip) * 1e3,
                expected * 1e3
            );
            assert!(done - trip <= 0.050, "{category:?}: over 50 ms");
        }
    }
}

#[test]
fn the_same_fault_run_is_bitwise_identical() {
    for base in common::each_formulation() {
        let run = || {
            let spec = AnatomySpec::default();
            let anatomy = Arc::new(Anatomy::new(&spec).unwrap());
            let mut twin = twin(
                anatomy,
                fault(
                    FaultEffect::MuscleSpasm {
                        factor: 2.5,
                        ramp_s: 0.1,
                    },
                    0.1,
                    f64::INFINITY,
                ),
                Some(limits(StopCategory::Category1)),
                base,
            );
            let q = home_setpoints();
            let mut states: Vec<TwinState> = Vec::new();
            for _ in 0..600 {
                states.push(twin.step(&q, &[0.0; 6]).unwrap().clone());
            }
            (states, twin.summary().safety)
        };
        let (a, sa) = run();
        let (b, sb) = run();
        assert_eq!(a, b);
        assert_eq!(sa, sb);
    }
}

#[test]
fn the_monitor_estimates_the_bone_force_from_the_efforts_by_virtual_work() {
    // Held still under the muscles and gravity: the estimate from the six efforts through
    // J^T, less the arms', ring's and fragment's weight, is the pull the pins carry.
    let anatomy = Arc::new(Anatomy::new(&AnatomySpec::default()).unwrap());
    let mut twin = twin(
        anatomy,
        FaultSchedule::default(),
        Some(limits(StopCategory::Category1)),
        TwinOptions::default(),
    );
    let state = hold(&mut twin, &home_setpoints(), 500);
    let estimate = twin.summary().safety.unwrap().bone_force_estimate_n;
    assert!(state.bone_force_n > 100.0, "{} N", state.bone_force_n);
    assert!(
        (estimate - state.bone_force_n).abs() <= 0.01 * state.bone_force_n,
        "estimate {estimate} N, true {} N",
        state.bone_force_n
    );
}
