//! The sensors beside the drives' own (`[sensors]`) against first principles: a joint-side
//! encoder catches a drift when the drift passes its noise bound, the pins' load held still
//! is the plan's quasi-static prediction, a spasm departs from it by its factor and trips
//! the monitor where the muscle law says, and the noise is repeatable from its seed.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::sync::Arc;

use robot_model::ActuatorId;
use sim::twin::sensors::NOISE_SIGMAS;
use sim::twin::{Fault, FaultEffect};
use sim::{
    Anatomy, AnatomySpec, FaultSchedule, LoadPrediction, PinCompliance, SafetyLimits,
    SafetySection, SensorModel, SensorsSection, Trigger, Twin, TwinModel, TwinOptions,
};

mod common;
use common::{home_setpoints, robot};

/// A twin at the home pose with the default anatomy, `effect` from `start_s`, the monitor at
/// its defaults, the `sensors`, and the prediction from the true poses.
fn twin(effect: Option<FaultEffect>, sensors: &SensorsSection) -> (Twin, Arc<Anatomy>) {
    twin_on_pins(effect, 0.0, sensors, false, false)
}

/// [`twin`] on compliant pins (`compliant`), the prediction knowing they give or not
/// (`predicted_compliant`).
fn twin_on_pins(
    effect: Option<FaultEffect>,
    start_s: f64,
    sensors: &SensorsSection,
    compliant: bool,
    predicted_compliant: bool,
) -> (Twin, Arc<Anatomy>) {
    let options = TwinOptions::of_arms(TwinOptions::default().arms, compliant);
    twin_with(
        options,
        effect,
        start_s,
        sensors,
        compliant,
        predicted_compliant,
    )
}

/// [`twin_on_pins`] at the solver settings of `options`.
fn twin_with(
    options: TwinOptions,
    effect: Option<FaultEffect>,
    start_s: f64,
    sensors: &SensorsSection,
    compliant: bool,
    predicted_compliant: bool,
) -> (Twin, Arc<Anatomy>) {
    let robot = robot();
    // The scenario's default pins, 35 and 70 mm from the fracture.
    let spec = AnatomySpec {
        distal_pins: [0.035, 0.070]
            .map(|d| sim::anatomy::model::PinSpec {
                distance_from_fracture_m: d,
                stiffness_n_per_m: 18e3,
            })
            .to_vec(),
        ..AnatomySpec::default()
    };
    let anatomy = Arc::new(Anatomy::new(&spec).unwrap());
    let pins = PinCompliance::of_pins(&anatomy.distal_pins);
    let options = TwinOptions {
        pin_compliance: if compliant { pins } else { None },
        ..options
    };
    let at = robot.base_from_ring_home;
    let faults = FaultSchedule {
        faults: effect
            .map(|effect| Fault {
                effect,
                start_s,
                end_s: f64::INFINITY,
            })
            .into_iter()
            .collect(),
    };
    let model = TwinModel::new(robot, anatomy.clone(), &at, options).unwrap();
    let prediction = LoadPrediction {
        anatomy: anatomy.clone(),
        base_from_proximal: anatomy.base_from_proximal,
        ring_from_distal: model.ring_from_distal,
        pins: if predicted_compliant { pins } else { None },
    };
    let model = model
        .with_supervision(faults, Some(SafetyLimits::of(&SafetySection::default())))
        .with_sensors(SensorModel::of(sensors), Some(prediction));
    (Twin::new(Arc::new(model), &at).unwrap(), anatomy)
}

/// Hold the home pose for `steps` steps or until the monitor stops the robot.
fn hold(twin: &mut Twin, steps: usize) {
    let q = home_setpoints();
    for _ in 0..steps {
        twin.step(&q, &[0.0; 6]).unwrap();
    }
}

#[test]
fn a_joint_encoder_catches_a_drift_when_the_drift_passes_its_noise_bound() {
    let drift = 0.05e-3; // m/s
    let (mut twin, _) = twin(
        Some(FaultEffect::EncoderOffset {
            actuator: ActuatorId::ALL[1],
            offset: 0.0,
            drift_per_s: drift,
        }),
        &SensorsSection::default(),
    );
    hold(&mut twin, 200);
    let safety = twin.summary().safety.unwrap();
    let first = safety.events.first().expect("the drift was not caught");
    assert_eq!(first.trigger, Trigger::EncoderDisagreement, "{first:?}");
    assert_eq!(first.subject, "arm1_extend");
    // The two readings part by drift * t plus the joint encoder's noise and rounding: the
    // trip comes once drift * t passes the bound less what the noise adds, within a few of its
    // standard deviations of the bound's own time.
    let s = SensorsSection::default();
    let (noise, resolution) = (
        s.joint_encoder_noise_mm * 1e-3,
        s.joint_encoder_resolution_mm * 1e-3,
    );
    let bound = NOISE_SIGMAS * noise + 0.5 * resolution;
    let at_bound = bound / drift;
    let earliest = (bound - 4.0 * noise - 0.5 * resolution) / drift;
    assert!(
        (earliest..=at_bound + 0.002).contains(&first.time_s),
        "tripped at {} s, the bound is passed at {at_bound} s",
        first.time_s
    );
}

#[test]
fn a_dual_loop_drive_closes_on_its_joint_side_encoder_when_its_motor_encoder_jumps() {
    // Arm 1's extend encoder jumps by 3 mm 20 ms in. A drive with only its own encoder
    // closes on the jump: its servo pulls towards 3 mm times its stiffness until the stop
    // takes it off. A drive with a joint-side encoder sees the two disagree beyond their bound and
    // closes on the joint side, so its effort stays the load's, and the monitor names the
    // cause.
    let jump = 3e-3;
    let rating = robot().actuator(ActuatorId::ALL[1]).effort_rating;
    let extend = |joint_encoders: bool| {
        let (mut twin, _) = twin_on_pins(
            Some(FaultEffect::EncoderOffset {
                actuator: ActuatorId::ALL[1],
                offset: jump,
                drift_per_s: 0.0,
            }),
            0.02,
            &SensorsSection {
                joint_encoders,
                ..SensorsSection::default()
            },
            false,
            false,
        );
        let held = twin.state().actuator_efforts[1].abs();
        hold(&mut twin, 50);
        let summary = twin.summary();
        let events = summary.safety.unwrap().events;
        (held, summary.peak_efforts[1], events)
    };
    let (held, single, _) = extend(false);
    assert!(
        single > held + 0.2 * rating,
        "the single-loop drive peaked at {single} N, held {held} N"
    );
    let (held, dual, events) = extend(true);
    assert!(
        dual < held + 0.05 * rating,
        "the dual-loop drive peaked at {dual} N, held {held} N"
    );
    // The stop's first step names the disagreement (the motor encoder is also 3 mm from its
    // setpoint, so tracking trips with it).
    let first = events.first().expect("the jump was not caught");
    assert!(
        events
            .iter()
            .any(|e| e.time_s == first.time_s && e.trigger == Trigger::EncoderDisagreement),
        "{events:?}"
    );
}

/// The mean effort of arm 1's extend drive over each of the first 16 steps after its motor
/// encoder jumps by 3 mm (no joint-side encoder), at the solver settings of `options`.
fn response_to_an_encoder_jump(options: TwinOptions) -> (Vec<f64>, usize) {
    let (mut twin, _) = twin_with(
        options,
        Some(FaultEffect::EncoderOffset {
            actuator: ActuatorId::ALL[1],
            offset: 3e-3,
            drift_per_s: 0.0,
        }),
        0.02,
        &SensorsSection {
            joint_encoders: false,
            ..SensorsSection::default()
        },
        false,
        false,
    );
    let q = home_setpoints();
    let efforts = (0..26)
        .map(|_| twin.step(&q, &[0.0; 6]).unwrap().actuator_efforts[1])
        .skip(9)
        .collect();
    (efforts, twin.summary().transient_steps)
}

#[test]
fn regression_multibody_servos_response_to_an_encoder_jump_was_damped_by_18_percent() {
    // A servo's fast response to a jump of its target (an overdamped pole near 4.6 krad/s
    // behind an extend drive) is under-resolved at the multibody arms' 2 substeps: backward
    // Euler damped the step-mean effort over the jump's step 18 % under its limit. The twin
    // now takes a transient's steps at its transient substeps. The limit is extrapolated from
    // uniform runs at 80 and 160 substeps (the error is first order in the substep), and the
    // whole response over 16 steps, the jump's and the servo's settling after it, is held to
    // it.
    let multibody = TwinOptions::of_arms(sim::ArmFormulation::Multibody, false);
    let uniform = |n: usize| {
        response_to_an_encoder_jump(TwinOptions {
            substeps: n,
            transient_substeps: n,
            ..multibody
        })
        .0
    };
    let (coarse, fine) = (uniform(80), uniform(160));
    let limit: Vec<f64> = coarse.iter().zip(&fine).map(|(c, f)| 2.0 * f - c).collect();
    let peak = limit.iter().fold(0.0_f64, |m, e| m.max(e.abs()));
    let off = |efforts: &[f64]| {
        efforts
            .iter()
            .zip(&limit)
            .fold(0.0_f64, |m, (e, l)| m.max((e - l).abs()))
            / peak
    };
    let (default, transient_steps) = response_to_an_encoder_jump(multibody);
    assert!(
        off(&default) < 0.01,
        "the default multibody twin is {:.2} % of the peak off the limit",
        100.0 * off(&default)
    );
    assert!(
        (1..=25).contains(&transient_steps),
        "{transient_steps} steps in a transient"
    );
    // Without the transient substeps, the damping the regression pinned.
    let (usual, _) = response_to_an_encoder_jump(TwinOptions {
        transient_substeps: multibody.substeps,
        ..multibody
    });
    assert!(off(&usual) > 0.1, "{:.2} %", 100.0 * off(&usual));
    // The impulse twin, at its own 20 substeps throughout, is 2.4 % of the peak over the
    // limit in the step after the jump's.
    let (impulse, _) =
        response_to_an_encoder_jump(TwinOptions::of_arms(sim::ArmFormulation::Impulse, false));
    assert!(off(&impulse) < 0.03, "{:.2} %", 100.0 * off(&impulse));
}

#[test]
fn a_drive_weakened_under_its_load_trips_on_its_current_limit_at_once() {
    // Arm 1's extend weakened to 5 % of its rating 20 ms in, under the muscles' pull (about
    // 200 N on it, over the 75 N it can now give): its amplifier sits at its current limit
    // from the next step, far under the effort trigger's 95 % of the rating.
    let (mut twin, _) = twin_on_pins(
        Some(FaultEffect::ActuatorWeak {
            actuator: ActuatorId::ALL[1],
            fraction: 0.05,
        }),
        0.02,
        &SensorsSection::default(),
        false,
        false,
    );
    let held = twin.state().actuator_efforts[1].abs();
    let limit = 0.05 * robot().actuator(ActuatorId::ALL[1]).effort_rating;
    assert!(held > limit, "held {held} N, under the weakened {limit} N");
    hold(&mut twin, 50);
    let safety = twin.summary().safety.unwrap();
    // The drive gives way at once, so its speed trips with it.
    let first = safety
        .events
        .first()
        .expect("the weak drive was not caught");
    assert!(first.time_s <= 0.02 + 2.0 * 0.002 + 1e-9, "{first:?}");
    assert!(
        safety.events.iter().any(|e| e.time_s == first.time_s
            && e.trigger == Trigger::CurrentLimit
            && e.subject == "arm1_extend"),
        "{:?}",
        safety.events
    );
}

#[test]
fn held_still_the_pins_load_is_the_plans_quasi_static_prediction() {
    // With the prediction made from the true poses, what is left is the estimate's own error
    // (virtual work through the efforts, 1 % in the monitor's own test) and the settling.
    let (mut twin, _) = twin(None, &SensorsSection::default());
    hold(&mut twin, 500);
    let safety = twin.summary().safety.unwrap();
    assert!(!safety.stopped, "{:?}", safety.events);
    let pull = twin.state().bone_force_n;
    assert!(pull > 100.0, "{pull} N");
    assert!(
        safety.pin_load_departure_n <= 0.01 * pull,
        "departure {} N of a {pull} N pull",
        safety.pin_load_departure_n
    );
}

#[test]
fn a_spasm_departs_from_the_prediction_by_its_factor_and_trips_where_the_muscle_law_says() {
    // Tone x 1.35 ramped over 0.5 s: the muscles' pull (linear in the tone, the fragment held
    // still) departs from the prediction by 0.35 of it times the ramp's share, and passes the
    // stated 30 % at 0.30 / 0.35 of the ramp. The bone force is 1.3 times the pull there,
    // still under its own trip level.
    let (factor, ramp_s) = (1.35, 0.5);
    let (mut twin, _) = twin(
        Some(FaultEffect::MuscleSpasm { factor, ramp_s }),
        &SensorsSection::default(),
    );
    hold(&mut twin, 400);
    let safety = twin.summary().safety.unwrap();
    let first = safety.events.first().expect("the spasm was not caught");
    assert_eq!(first.trigger, Trigger::PinLoad, "{first:?}");
    assert_eq!(first.subject, "distal pins");
    let fraction = SensorsSection::default().force_model_uncertainty_fraction;
    let expected = fraction / (factor - 1.0) * ramp_s;
    assert!(
        (first.time_s - expected).abs() <= 0.01,
        "tripped at {} s, the muscle law says {expected} s",
        first.time_s
    );
}

#[test]
fn the_sensors_noise_is_the_same_from_the_same_seed_and_differs_from_another() {
    let run = |seed: u64| {
        let sensors = SensorsSection {
            force_torque: true,
            seed,
            ..SensorsSection::default()
        };
        let (mut twin, _) = twin(None, &sensors);
        hold(&mut twin, 100);
        let s = twin.summary().safety.unwrap();
        (s.pin_load_departure_n, s.bone_force_estimate_n)
    };
    let a = run(1);
    assert_eq!(a.0.to_bits(), run(1).0.to_bits());
    assert_eq!(a.1.to_bits(), run(1).1.to_bits());
    assert_ne!(a.1.to_bits(), run(2).1.to_bits());
}

#[test]
fn on_compliant_pins_the_prediction_follows_the_fragments_sag_on_them() {
    // The pins give under the muscles (about 10 mm at 400 N on two 18 N/mm pins), the muscles
    // shorten and pull less: a prediction that takes the pins as rigid departs by that, one
    // that balances the muscles against the pins' springs does not.
    let sensors = SensorsSection::default();
    let departure = |predicted_compliant: bool| {
        let (mut twin, _) = twin_on_pins(None, 0.0, &sensors, true, predicted_compliant);
        hold(&mut twin, 1000);
        let safety = twin.summary().safety.unwrap();
        (
            safety.pin_load_departure_n,
            safety.bone_force_estimate_n,
            safety.stopped,
        )
    };
    let (sagged, pull, stopped) = departure(true);
    let (rigid, _, _) = departure(false);
    eprintln!(
        "departure on compliant pins: {sagged:.2} N sagged, {rigid:.2} N rigid, pull {pull:.1} N"
    );
    assert!(!stopped, "the monitor stopped a fault-free hold");
    // The plant on compliant pins flickers from step to step (its muscle pull alternates
    // between about 140 and 211 N, the efforts' estimate between 173.3 and 177.3 N, seen in
    // this hold): the prediction, 172.8 N, lies within that flicker and no closer.
    assert!(
        sagged <= 0.05 * pull,
        "departure {sagged} N of a {pull} N pull"
    );
    assert!(rigid >= 3.0 * sagged, "rigid {rigid} N, sagged {sagged} N");
}
