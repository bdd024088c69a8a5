//! Pre-flight checks of a plan, before anything moves: every sample reachable, inside every joint
//! range, well-conditioned, the fragments not interpenetrating (except the final contact), and
//! the quasi-static actuator efforts and speeds inside their ratings.
//!
//! The quasi-static load on the moving ring is the muscles' pull on the distal fragment (at the
//! planned pose and velocity), gravity on the distal fragment and the moving ring, and the
//! arms' own weight carried to the ring ([`RobotModel::arm_weight_wrench`]).

use nalgebra::{Isometry3, Vector3, Vector6};
use robot_model::{ACTUATOR_COUNT, RobotModel};
use serde::Serialize;

use crate::anatomy::model::Anatomy;
use crate::anatomy::muscles::MuscleState;
use crate::plan::planner::{Plan, Sample, StepKind};

/// Which check a violation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CheckKind {
    /// The inverse kinematics has no solution.
    Reach,
    /// A joint is outside its range.
    JointRange,
    /// The inverse condition number is below the threshold.
    Conditioning,
    /// The fragments interpenetrate.
    Interpenetration,
    /// An actuator's quasi-static effort exceeds its rating.
    ActuatorEffort,
    /// An actuator's planned speed exceeds its rating.
    ActuatorSpeed,
    /// The quasi-static pull on the distal pins, with the margin, passes the level at which
    /// the safety monitor stops the robot.
    BoneForce,
}

/// One failed check at one sample.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Violation {
    /// Which check.
    pub check: CheckKind,
    /// The step's name.
    pub step: &'static str,
    /// Sample time, s.
    pub time_s: f64,
    /// The joint, actuator or pair concerned.
    pub subject: String,
    /// The offending value (SI, see `unit`).
    pub value: f64,
    /// The limit it crossed (SI, see `unit`).
    pub limit: f64,
    /// Unit of `value` and `limit`.
    pub unit: &'static str,
    /// A one-line description with display units.
    pub message: String,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "step {}, t = {:.2} s: {}",
            self.step, self.time_s, self.message
        )
    }
}

/// Thresholds of the checks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CheckOptions {
    /// A sample conditioned worse than this is refused.
    pub min_inverse_condition: f64,
    /// Interpenetration deeper than this is refused, m.
    pub penetration_tolerance_m: f64,
    /// Collect every violation (true) or stop at the first (false).
    pub all_violations: bool,
    /// The safety monitor's bone-force trip level, N (`None`: no monitor to keep under).
    pub bone_force_trip_n: Option<f64>,
    /// The margin the quasi-static pull and efforts keep under the monitor's trip levels, a
    /// fraction of them.
    pub bone_force_margin_fraction: f64,
    /// The safety monitor's effort trip level, a fraction of each rating (`None`: the
    /// ratings themselves).
    pub effort_trip_fraction: Option<f64>,
    /// How far along the proximal axis the estimated poses may put the distal fragment from
    /// where it truly is, m (the alignment tolerance's length, within which the imaging accepts
    /// an estimate): the pull is checked with the fragment that much further out too, where the
    /// muscles pull harder.
    pub pose_error_along_axis_m: f64,
}

impl Default for CheckOptions {
    fn default() -> Self {
        Self {
            min_inverse_condition: 0.05,
            penetration_tolerance_m: 1e-4,
            all_violations: false,
            bone_force_trip_n: None,
            bone_force_margin_fraction: 0.0,
            effort_trip_fraction: None,
            pose_error_along_axis_m: 0.0,
        }
    }
}

/// Quasi-static values at one sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct QuasiStatic {
    /// Actuator efforts (swing N·m, extend N, per arm); `None` where unreachable.
    pub efforts: Option<[f64; ACTUATOR_COUNT]>,
    /// Sum of muscle tensions, N.
    pub total_muscle_tension_n: f64,
}

/// The outcome of the checks.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckReport {
    /// What failed; empty when the plan passes.
    pub violations: Vec<Violation>,
    /// Samples examined.
    pub samples_checked: usize,
    /// Per sample (up to the first violation unless all are collected).
    pub quasi_static: Vec<QuasiStatic>,
    /// Peak |effort| per step and actuator, N·m or N.
    pub peak_efforts: Vec<[f64; ACTUATOR_COUNT]>,
    /// Peak quasi-static pull on the distal pins (the muscles' force on the fragment), N.
    pub peak_pin_pull_n: f64,
    /// The same with the fragment as far out along the axis as the estimate's accepted error
    /// could put it ([`CheckOptions::pose_error_along_axis_m`]), N: what the bone-force check
    /// holds under the monitor's trip level.
    pub peak_pin_pull_off_n: f64,
    /// The share of the scenario's speeds the plan was slowed to so that it passes (`None`:
    /// as planned).
    pub slowed_to: Option<f64>,
    /// The faces' clearance the distraction was shortened to so that the muscles' pull stays
    /// under the monitor's trip level, m (`None`: the plan's `distraction_margin_m` as set).
    pub clearance_shortened_to_m: Option<f64>,
}

impl CheckReport {
    /// Whether every check passed.
    pub fn passed(&self) -> bool {
        self.violations.is_empty()
    }
}

/// Per-call scratch space of the checks (never serialized).
#[derive(Debug, Default)]
pub struct CheckWorkspace {
    muscles: MuscleState,
    /// The muscles with the fragment where the estimate's error could put it.
    muscles_off: MuscleState,
}

/// The load on the moving ring (force N, moment about the ring origin N·m, base frame) with the
/// distal fragment at `sample`: the muscles' pull and gravity on the distal fragment and ring.
pub fn ring_load(
    model: &RobotModel,
    anatomy: &Anatomy,
    base_from_proximal: &Isometry3<f64>,
    sample: &Sample,
    muscles: &mut MuscleState,
) -> Vector6<f64> {
    ring_load_at(
        model,
        anatomy,
        base_from_proximal,
        &sample.proximal_from_distal,
        Some(sample.twist_in_proximal),
        &sample.base_from_ring,
        muscles,
    )
}

/// [`ring_load`] for any pose: the distal fragment at `proximal_from_distal` moving with
/// `twist` (m/s, rad/s, proximal frame; `None` at rest), the ring at `base_from_ring`.
pub fn ring_load_at(
    model: &RobotModel,
    anatomy: &Anatomy,
    base_from_proximal: &Isometry3<f64>,
    proximal_from_distal: &Isometry3<f64>,
    twist: Option<(Vector3<f64>, Vector3<f64>)>,
    base_from_ring: &Isometry3<f64>,
    muscles: &mut MuscleState,
) -> Vector6<f64> {
    anatomy
        .muscles
        .evaluate(proximal_from_distal, twist, muscles);
    let rotation = base_from_proximal.rotation;
    let base_from_distal = base_from_proximal * proximal_from_distal;
    let p_ring = base_from_ring.translation.vector;
    let p_distal = base_from_distal.translation.vector;
    let force_muscles = rotation * muscles.force_on_distal_n;
    let mut force = force_muscles;
    let mut moment =
        rotation * muscles.moment_on_distal_nm + (p_distal - p_ring).cross(&force_muscles);
    let g = anatomy.gravity_in_base;
    let p_distal_com = base_from_distal * anatomy.distal.p_com_in_fragment;
    let ring = &model.moving_ring_inertial;
    let p_ring_com = base_from_ring * ring.p_com_in_link;
    for (mass, com) in [
        (anatomy.distal.mass_kg, p_distal_com),
        (ring.mass_kg, p_ring_com),
    ] {
        let weight = g * mass;
        force += weight;
        moment += (com.coords - p_ring).cross(&weight);
    }
    Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z)
}

/// The moving ring's twist (velocity of its origin, angular velocity; base frame).
fn ring_twist(base_from_proximal: &Isometry3<f64>, sample: &Sample) -> Vector6<f64> {
    let (v, w) = sample.twist_in_proximal;
    let rotation = base_from_proximal.rotation;
    let p_ring_in_proximal =
        base_from_proximal.inverse() * sample.base_from_ring.translation.vector;
    let lever: Vector3<f64> = p_ring_in_proximal - sample.proximal_from_distal.translation.vector;
    let v_ring = rotation * (v + w.cross(&lever));
    let w_ring = rotation * w;
    Vector6::new(v_ring.x, v_ring.y, v_ring.z, w_ring.x, w_ring.y, w_ring.z)
}

/// Run every check over every sample of `plan`.
pub fn check_plan(
    model: &RobotModel,
    anatomy: &Anatomy,
    plan: &Plan,
    options: &CheckOptions,
    workspace: &mut CheckWorkspace,
) -> CheckReport {
    let mut report = CheckReport {
        violations: Vec::new(),
        samples_checked: 0,
        quasi_static: Vec::with_capacity(plan.samples.len()),
        peak_efforts: vec![[0.0; ACTUATOR_COUNT]; plan.steps.len()],
        peak_pin_pull_n: 0.0,
        peak_pin_pull_off_n: 0.0,
        slowed_to: None,
        clearance_shortened_to_m: None,
    };
    let start_overlap = (-plan.steps[0].start.translation.z).max(0.0);
    let reach = start_overlap
        + plan.options.distraction_margin_m
        + 2.0 * plan.options.faces.reach_m()
        + 0.02;
    let actuators = model.actuators();
    let start_depth = plan.samples.first().map_or(0.0, |s| {
        anatomy.penetration_m(&s.proximal_from_distal, reach)
    });
    for sample in &plan.samples {
        report.samples_checked += 1;
        let step = plan.steps[sample.step].kind;
        let mut found: Vec<(CheckKind, String, f64, f64, &'static str, String)> = Vec::new();
        let mut efforts = None;
        let load = ring_load(
            model,
            anatomy,
            &plan.base_from_proximal,
            sample,
            &mut workspace.muscles,
        );
        // What the monitor's bone-force estimate reads at this sample (the muscles' pull; the
        // weights are taken out of it), with the margin.
        let pull = workspace.muscles.force_on_distal_n.norm();
        report.peak_pin_pull_n = report.peak_pin_pull_n.max(pull);
        if let Some(trip) = options.bone_force_trip_n {
            // The fragment may truly be further out than estimated by the accepted error.
            let error = options.pose_error_along_axis_m;
            let off = if error > 0.0 {
                let further =
                    nalgebra::Translation3::new(0.0, 0.0, error) * sample.proximal_from_distal;
                anatomy.muscles.evaluate(
                    &further,
                    Some(sample.twist_in_proximal),
                    &mut workspace.muscles_off,
                );
                workspace.muscles_off.force_on_distal_n.norm()
            } else {
                pull
            };
            let worst = pull.max(off);
            report.peak_pin_pull_off_n = report.peak_pin_pull_off_n.max(worst);
            let with_margin = worst * (1.0 + options.bone_force_margin_fraction);
            if with_margin > trip {
                let further = if off > pull {
                    format!(
                        " ({off:.1} N with the fragment {:.2} mm further out, as far as the tolerance's length error could put it)",
                        error * 1e3
                    )
                } else {
                    String::new()
                };
                let margin = if options.bone_force_margin_fraction > 0.0 {
                    format!(
                        ", with its {:.0} % margin {with_margin:.1} N,",
                        100.0 * options.bone_force_margin_fraction
                    )
                } else {
                    String::new()
                };
                found.push((CheckKind::BoneForce, "distal pins".into(), with_margin, trip, "N", format!(
                    "the quasi-static pull on the bone {pull:.1} N{further}{margin} passes the safety monitor's trip level {trip:.1} N: the monitor would stop the robot here"
                )));
            }
        }
        match model.inverse_kinematics(&sample.base_from_ring) {
            Err(e) => found.push((
                CheckKind::Reach,
                "moving ring".into(),
                f64::NAN,
                f64::NAN,
                "",
                format!("unreachable: {e}"),
            )),
            Ok(ik) => {
                for v in model.limit_violations(&ik.joints) {
                    found.push((
                        CheckKind::JointRange,
                        v.joint.clone(),
                        v.value,
                        if v.value > v.upper { v.upper } else { v.lower },
                        v.unit,
                        v.to_string(),
                    ));
                }
                let conditioning = model.inverse_condition(&ik);
                if conditioning < options.min_inverse_condition {
                    found.push((CheckKind::Conditioning, "mechanism".into(), conditioning, options.min_inverse_condition, "", format!(
                        "inverse condition number {conditioning:.4} is below {:.4} (near a singularity)",
                        options.min_inverse_condition
                    )));
                }
                match model.statics_with_arm_weight(&ik, &load, &anatomy.gravity_in_base) {
                    Err(e) => found.push((
                        CheckKind::Conditioning,
                        "mechanism".into(),
                        0.0,
                        options.min_inverse_condition,
                        "",
                        e.to_string(),
                    )),
                    Ok(statics) => {
                        efforts = Some(statics.actuator_efforts);
                        for (k, joint) in actuators.iter().enumerate() {
                            let effort = statics.actuator_efforts[k];
                            let peak = &mut report.peak_efforts[sample.step][k];
                            *peak = peak.max(effort.abs());
                            let unit = robot_model::ActuatorId::ALL[k].kind.effort_unit();
                            if effort.abs() > joint.effort_rating {
                                found.push((CheckKind::ActuatorEffort, joint.name.clone(), effort, joint.effort_rating, unit, format!(
                                    "actuator \"{}\": quasi-static effort {effort:.1} {unit} exceeds its rating {:.1} {unit}",
                                    joint.name, joint.effort_rating
                                )));
                            } else if let Some(fraction) = options.effort_trip_fraction {
                                let trip = fraction * joint.effort_rating;
                                let with_margin =
                                    effort.abs() * (1.0 + options.bone_force_margin_fraction);
                                if with_margin > trip {
                                    found.push((CheckKind::ActuatorEffort, joint.name.clone(), with_margin, trip, unit, format!(
                                        "actuator \"{}\": quasi-static effort {:.1} {unit}, with its {:.0} % margin {with_margin:.1} {unit}, passes the safety monitor's trip level {trip:.1} {unit}",
                                        joint.name, effort.abs(), 100.0 * options.bone_force_margin_fraction
                                    )));
                                }
                            }
                        }
                    }
                }
                let rates = model.jacobian(&ik) * ring_twist(&plan.base_from_proximal, sample);
                for (k, joint) in actuators.iter().enumerate() {
                    if rates[k].abs() > joint.velocity_rating * (1.0 + 1e-9) {
                        let kind = robot_model::ActuatorId::ALL[k].kind;
                        let (scale, unit) = match kind {
                            robot_model::ActuatorKind::Swing => (1f64.to_degrees(), "deg/s"),
                            robot_model::ActuatorKind::Extend => (1e3, "mm/s"),
                        };
                        found.push((CheckKind::ActuatorSpeed, joint.name.clone(), rates[k], joint.velocity_rating, kind.speed_unit(), format!(
                            "actuator \"{}\": planned speed {:.2} {unit} exceeds its rating {:.2} {unit}",
                            joint.name,
                            rates[k].abs() * scale,
                            joint.velocity_rating * scale
                        )));
                    }
                }
            }
        }
        // The start pose is the patient's as estimated; an overlap there (often imaging error of
        // fragments side by side) is not the plan's doing, and distraction only reduces it.
        let allowed = match step {
            StepKind::Approach => plan.options.compression_m + options.penetration_tolerance_m,
            StepKind::Distract => start_depth + options.penetration_tolerance_m,
            _ => options.penetration_tolerance_m,
        };
        let depth = anatomy.penetration_m(&sample.proximal_from_distal, reach);
        if depth > allowed {
            found.push((CheckKind::Interpenetration, "proximal and distal fragments".into(), depth, allowed, "m", format!(
                "the proximal and distal fragments interpenetrate by {:.3} mm (at most {:.3} mm)",
                depth * 1e3,
                allowed * 1e3
            )));
        }
        report.quasi_static.push(QuasiStatic {
            efforts,
            total_muscle_tension_n: workspace.muscles.total_tension_n(),
        });
        for (check, subject, value, limit, unit, message) in found {
            report.violations.push(Violation {
                check,
                step: step.name(),
                time_s: sample.time_s,
                subject,
                value,
                limit,
                unit,
                message,
            });
        }
        if !report.violations.is_empty() && !options.all_violations {
            report.violations.truncate(1);
            break;
        }
    }
    report
}
