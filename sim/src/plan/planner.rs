//! The five-step reduction path (DESIGN §8): from the estimated pose of the distal fragment
//! relative to the proximal one to sampled moving-ring poses and actuator setpoints.
//!
//! All steps are rigid motions of the distal fragment written in the proximal fragment's frame
//! and applied on the left of `proximal_from_distal`:
//! 1. distract along +z until the fracture faces keep a margin apart wherever they overlap
//!    across the shaft in steps 2 to 4 (for an oblique face that depends on the path:
//!    [`crate::plan::clearance`]);
//! 2. rotate about the distal fracture end until the axes are parallel (alpha, beta);
//! 3. translate in x-y until the axes coincide;
//! 4. rotate about the common axis to correct the axial rotation (gamma);
//! 5. approach along -z until the ends meet (or to a set compression).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use robot_model::{ACTUATOR_COUNT, RobotModel};
use serde::{Deserialize, Serialize};

use crate::error::PlanError;
use crate::plan::clearance::{Faces, POSES_PER_STEP};
use crate::plan::pose::PoseRecord;

/// The five steps, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum StepKind {
    /// 1: along +z until the ends clear.
    Distract,
    /// 2: angulation correction about the distal fracture end.
    Angulate,
    /// 3: x-y translation onto the proximal axis.
    Translate,
    /// 4: axial rotation about the common axis.
    Rotate,
    /// 5: back along -z until the ends meet.
    Approach,
}

impl StepKind {
    /// All five, in execution order.
    pub const ALL: [StepKind; 5] = [
        StepKind::Distract,
        StepKind::Angulate,
        StepKind::Translate,
        StepKind::Rotate,
        StepKind::Approach,
    ];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            StepKind::Distract => "distract",
            StepKind::Angulate => "angulate",
            StepKind::Translate => "translate",
            StepKind::Rotate => "rotate",
            StepKind::Approach => "approach",
        }
    }
}

/// Speeds, clearances and sampling of the planner.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanOptions {
    /// The least gap, along the shaft's axis, that step 1 leaves between the fracture faces
    /// wherever they overlap across the shaft while steps 2 to 4 move the distal fragment, m.
    pub distraction_margin_m: f64,
    /// The fracture faces (plane and extent), which set how far the ends must part for the
    /// margin to hold along the path.
    #[serde(default)]
    pub faces: Faces,
    /// How far past touching step 5 pushes the ends together, m (0 = they just meet).
    pub compression_m: f64,
    /// Peak translational speed of the distal fragment, m/s.
    pub max_speed_m_per_s: f64,
    /// Peak rotational speed of the distal fragment, rad/s.
    pub max_rate_rad_per_s: f64,
    /// Setpoint sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Most samples a plan may hold: a plan that needs more is refused before its samples are
    /// allocated (the caller's memory budget over the size of a [`Sample`]).
    pub max_samples: usize,
}

impl Default for PlanOptions {
    fn default() -> Self {
        Self {
            distraction_margin_m: 0.010,
            faces: Faces::default(),
            compression_m: 0.0,
            max_speed_m_per_s: 0.005,
            max_rate_rad_per_s: 2f64.to_radians(),
            sample_rate_hz: 100.0,
            max_samples: 10_000_000,
        }
    }
}

/// What the planner starts from: estimates, never the truth (except to test the planner).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanInput {
    /// Estimated pose of the proximal fragment in the marker frame.
    pub marker_from_proximal: Isometry3<f64>,
    /// Estimated pose of the distal fragment in the marker frame.
    pub marker_from_distal: Isometry3<f64>,
    /// The marker's pose in the base frame (the coin is mounted on the fixed ring).
    pub base_from_marker: Isometry3<f64>,
    /// The moving ring's pose when the images were taken.
    pub base_from_ring_start: Isometry3<f64>,
    /// Where the plan puts the distal frame, in the proximal frame: the identity for coaxial
    /// fragments, the template's intact relation of the two local axes for a bowed bone.
    pub proximal_from_distal_target: Isometry3<f64>,
}

/// One step of the plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Step {
    /// Which step.
    pub kind: StepKind,
    /// Start time, s.
    pub start_s: f64,
    /// End time, s.
    pub end_s: f64,
    /// `proximal_from_distal` at the start.
    pub start: Isometry3<f64>,
    /// `proximal_from_distal` at the end.
    pub end: Isometry3<f64>,
    /// Translation the step makes (proximal frame), m; zero for rotations.
    pub translation_m: Vector3<f64>,
    /// Rotation vector of the step (proximal frame), rad; zero for translations.
    pub rotation_rad: Vector3<f64>,
    /// Point the rotation is about (proximal frame), m.
    pub pivot_m: Vector3<f64>,
}

/// One sample of the plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// Time, s.
    pub time_s: f64,
    /// Index into [`Plan::steps`].
    pub step: usize,
    /// The distal fragment relative to the proximal one.
    pub proximal_from_distal: Isometry3<f64>,
    /// Its velocity: of the distal origin and angular, proximal frame (m/s, rad/s).
    pub twist_in_proximal: (Vector3<f64>, Vector3<f64>),
    /// The moving ring's pose.
    pub base_from_ring: Isometry3<f64>,
    /// The six actuated joint setpoints (swing rad, extend m, per arm); `None` where the pose
    /// is out of reach of the inverse kinematics (the checks report it).
    pub actuated: Option<[f64; ACTUATOR_COUNT]>,
}

/// A planned reduction: steps and sampled setpoints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plan {
    /// The options used.
    pub options: PlanOptions,
    /// The five steps, in order (a step with nothing to do has zero duration).
    pub steps: Vec<Step>,
    /// Samples at the sample rate, the last one at the end of step 5.
    pub samples: Vec<Sample>,
    /// Estimated proximal fragment pose in the base frame.
    pub base_from_proximal: Isometry3<f64>,
    /// Where the distal fragment sits on the moving ring (from the estimates).
    pub ring_from_distal: Isometry3<f64>,
}

/// Quintic smoothstep: position, and its derivative, at normalised time `tau` in [0, 1]; zero
/// velocity and acceleration at both ends. Its peak derivative is 1.875 (at tau = 0.5).
pub fn quintic(tau: f64) -> (f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let s = t * t * t * (10.0 + t * (-15.0 + 6.0 * t));
    let ds = 30.0 * t * t * (1.0 - t) * (1.0 - t);
    (s, ds)
}

/// Peak of `quintic`'s derivative.
pub const QUINTIC_PEAK_RATE: f64 = 1.875;

fn finite(field: &'static str, pose: &Isometry3<f64>) -> Result<(), PlanError> {
    let ok = pose
        .translation
        .vector
        .iter()
        .chain(pose.rotation.coords.iter())
        .all(|v| v.is_finite());
    if ok {
        Ok(())
    } else {
        Err(PlanError::InvalidInput {
            field,
            problem: "contains NaN or infinity".into(),
        })
    }
}

impl Step {
    /// The step's rigid motion at progress `s` in [0, 1], in the proximal frame.
    fn motion(&self, s: f64) -> Isometry3<f64> {
        let rotation = UnitQuaternion::from_scaled_axis(self.rotation_rad * s);
        let pivot = self.pivot_m;
        // Trans(pivot) * R * Trans(-pivot), then the translation.
        Isometry3::from_parts(
            Translation3::from(self.translation_m * s + pivot - rotation * pivot),
            rotation,
        )
    }
}

/// Decompose the estimated relative pose into the five steps and their durations, with the
/// least distraction that keeps the faces `distraction_margin_m` apart along the path.
fn steps(start: &Isometry3<f64>, options: &PlanOptions) -> Vec<Step> {
    // Moving the distal fragment further along +z in step 1 moves all of steps 2 to 4 along +z
    // by as much (step 2 turns about the distal end, step 4 about the proximal axis), so the
    // lift each overlap needs is read off one path and the path built again; the gaps under the
    // distal face rise slightly slower than the lift, hence a few rounds.
    let margin = options.distraction_margin_m;
    let mut lift = (margin - start.translation.z).max(0.0);
    let mut built = steps_lifted(start, options, lift);
    for _ in 0..MAX_LIFT_ROUNDS {
        let path = built[1..4].iter().flat_map(|step| {
            (0..POSES_PER_STEP)
                .map(move |k| step.motion(k as f64 / (POSES_PER_STEP - 1) as f64) * step.start)
        });
        let Some(more) = options.faces.lift_needed_m(path, margin) else {
            break;
        };
        let next = (lift + more).max(0.0);
        if (next - lift).abs() <= LIFT_TOLERANCE_M {
            if next > lift {
                built = steps_lifted(start, options, next);
            }
            break;
        }
        lift = next;
        built = steps_lifted(start, options, lift);
    }
    built
}

/// Rounds of [`steps`]'s lift: each closes all but the cosine of the fragments' relative tilt
/// of what is left (under 1 % at 8 deg), so three reach a nanometre.
const MAX_LIFT_ROUNDS: usize = 8;

/// When the lift is found, m.
const LIFT_TOLERANCE_M: f64 = 1e-9;

/// The five steps with step 1 moving the distal fragment `lift` along +z.
fn steps_lifted(start: &Isometry3<f64>, options: &PlanOptions, lift: f64) -> Vec<Step> {
    let mut steps = Vec::with_capacity(5);
    let mut pose = *start;
    let mut time = 0.0;
    let mut push = |kind: StepKind,
                    translation: Vector3<f64>,
                    rotation: Vector3<f64>,
                    pivot: Vector3<f64>,
                    pose: &mut Isometry3<f64>| {
        let duration = (translation.norm() / options.max_speed_m_per_s)
            .max(rotation.norm() / options.max_rate_rad_per_s)
            * QUINTIC_PEAK_RATE;
        let mut step = Step {
            kind,
            start_s: time,
            end_s: time + duration,
            start: *pose,
            end: *pose,
            translation_m: translation,
            rotation_rad: rotation,
            pivot_m: pivot,
        };
        step.end = step.motion(1.0) * *pose;
        *pose = step.end;
        time = step.end_s;
        steps.push(step);
    };
    let zero = Vector3::zeros();
    push(
        StepKind::Distract,
        Vector3::z() * lift,
        zero,
        zero,
        &mut pose,
    );
    // 2. The smallest rotation that makes the distal axis parallel to the proximal one,
    //    about the distal fracture end.
    let axis = pose.rotation * Vector3::z();
    let align = UnitQuaternion::rotation_between(&axis, &Vector3::z()).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    let pivot = pose.translation.vector;
    push(
        StepKind::Angulate,
        zero,
        align.scaled_axis(),
        pivot,
        &mut pose,
    );
    // 3. Onto the proximal axis.
    let p = pose.translation.vector;
    push(
        StepKind::Translate,
        Vector3::new(-p.x, -p.y, 0.0),
        zero,
        zero,
        &mut pose,
    );
    // 4. The remaining rotation is about z alone.
    let gamma = {
        let x = pose.rotation * Vector3::x();
        x.y.atan2(x.x)
    };
    push(
        StepKind::Rotate,
        zero,
        Vector3::z() * -gamma,
        zero,
        &mut pose,
    );
    // 5. Back until the ends meet, then the compression.
    let approach = -(pose.translation.z + options.compression_m);
    push(
        StepKind::Approach,
        Vector3::z() * approach,
        zero,
        zero,
        &mut pose,
    );
    steps
}

impl Plan {
    /// Plan the reduction for `model` from `input`. Never fails on an unreachable pose: those
    /// samples carry `actuated: None` and the pre-flight checks refuse the plan.
    pub fn new(
        model: &RobotModel,
        input: &PlanInput,
        options: &PlanOptions,
    ) -> Result<Self, PlanError> {
        finite("marker_from_proximal", &input.marker_from_proximal)?;
        finite("marker_from_distal", &input.marker_from_distal)?;
        finite("base_from_marker", &input.base_from_marker)?;
        finite("base_from_ring_start", &input.base_from_ring_start)?;
        finite(
            "proximal_from_distal_target",
            &input.proximal_from_distal_target,
        )?;
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(PlanError::InvalidInput {
                    field,
                    problem: format!("{v} must be a positive number"),
                })
            }
        };
        positive("max_speed_m_per_s", options.max_speed_m_per_s)?;
        positive("max_rate_rad_per_s", options.max_rate_rad_per_s)?;
        positive("sample_rate_hz", options.sample_rate_hz)?;
        for (field, v) in [
            ("distraction_margin_m", options.distraction_margin_m),
            ("compression_m", options.compression_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(PlanError::InvalidInput {
                    field,
                    problem: format!("{v} must be a number >= 0"),
                });
            }
        }
        model
            .inverse_kinematics(&input.base_from_ring_start)
            .map_err(|source| PlanError::Start { source })?;

        let base_from_proximal = input.base_from_marker * input.marker_from_proximal;
        let base_from_distal = input.base_from_marker * input.marker_from_distal;
        let ring_from_distal = input.base_from_ring_start.inverse() * base_from_distal;
        let distal_from_ring = ring_from_distal.inverse();
        // The steps bring a virtual distal frame, `target` off the real one, onto the proximal
        // frame; the samples and steps carry the real frame.
        let target = input.proximal_from_distal_target;
        let start = base_from_proximal.inverse() * base_from_distal * target.inverse();
        let mut steps = steps(&start, options);
        let total = steps.last().map_or(0.0, |s| s.end_s);
        let dt = 1.0 / options.sample_rate_hz;
        let count = (total / dt).ceil();
        if !count.is_finite() || count >= options.max_samples as f64 {
            return Err(PlanError::TooLong {
                duration_s: total,
                samples: count,
                limit: options.max_samples,
            });
        }
        let count = count as usize;
        let mut samples = Vec::with_capacity(count + 1);
        for k in 0..=count {
            let time = (k as f64 * dt).min(total);
            // The last step that has started (zero-length steps are passed over).
            let index = steps
                .iter()
                .rposition(|s| s.start_s <= time && s.end_s > s.start_s)
                .unwrap_or(0);
            let step = &steps[index];
            let length = step.end_s - step.start_s;
            let (s, ds) = if length > 0.0 {
                let (s, ds) = quintic((time - step.start_s) / length);
                (s, ds / length)
            } else {
                (1.0, 0.0)
            };
            let proximal_from_distal = step.motion(s) * step.start * target;
            // Velocity of the distal origin under the screw motion.
            let omega = step.rotation_rad * ds;
            let r = proximal_from_distal.translation.vector - step.pivot_m - step.translation_m * s;
            let velocity = step.translation_m * ds + omega.cross(&r);
            let base_from_ring = base_from_proximal * proximal_from_distal * distal_from_ring;
            let actuated = model
                .inverse_kinematics(&base_from_ring)
                .ok()
                .map(|ik| ik.joints.actuated());
            samples.push(Sample {
                time_s: time,
                step: index,
                proximal_from_distal,
                twist_in_proximal: (velocity, omega),
                base_from_ring,
                actuated,
            });
            if time >= total {
                break;
            }
        }
        for step in &mut steps {
            step.start *= target;
            step.end *= target;
        }
        Ok(Self {
            options: *options,
            steps,
            samples,
            base_from_proximal,
            ring_from_distal,
        })
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.steps.last().map_or(0.0, |s| s.end_s)
    }

    /// The plan as serializable data: steps with poses in mm and degrees, and the setpoints.
    pub fn record(&self) -> PlanRecord {
        PlanRecord {
            options: self.options,
            duration_s: self.duration_s(),
            steps: self
                .steps
                .iter()
                .map(|s| StepRecord {
                    name: s.kind.name(),
                    start_s: s.start_s,
                    end_s: s.end_s,
                    start: PoseRecord::from(&s.start),
                    end: PoseRecord::from(&s.end),
                })
                .collect(),
            samples: self
                .samples
                .iter()
                .map(|s| SampleRecord {
                    time_s: s.time_s,
                    step: self.steps[s.step].kind.name(),
                    ring: PoseRecord::from(&s.base_from_ring),
                    actuated: s.actuated,
                })
                .collect(),
        }
    }

    /// A plain-text table of the steps.
    pub fn table(&self) -> String {
        let mut out = String::from(
            "  step        start (s)   end (s)   translation (mm)           rotation (deg)\n",
        );
        for s in &self.steps {
            let t = s.translation_m * 1e3;
            let r = s.rotation_rad.map(f64::to_degrees);
            out.push_str(&format!(
                "  {:<10} {:>9.2} {:>9.2}   {:>7.2} {:>7.2} {:>7.2}   {:>7.2} {:>7.2} {:>7.2}\n",
                s.kind.name(),
                s.start_s,
                s.end_s,
                t.x + 0.0,
                t.y + 0.0,
                t.z + 0.0,
                r.x + 0.0,
                r.y + 0.0,
                r.z + 0.0
            ));
        }
        out
    }
}

/// A step as serialized.
#[derive(Debug, Clone, Serialize)]
pub struct StepRecord {
    /// Step name.
    pub name: &'static str,
    /// s.
    pub start_s: f64,
    /// s.
    pub end_s: f64,
    /// `proximal_from_distal` at the start.
    pub start: PoseRecord,
    /// `proximal_from_distal` at the end.
    pub end: PoseRecord,
}

/// A sample as serialized.
#[derive(Debug, Clone, Serialize)]
pub struct SampleRecord {
    /// s.
    pub time_s: f64,
    /// Step name.
    pub step: &'static str,
    /// `base_from_ring`.
    pub ring: PoseRecord,
    /// Setpoints: swing rad, extend m, per arm.
    pub actuated: Option<[f64; ACTUATOR_COUNT]>,
}

/// The plan as serialized (JSON).
#[derive(Debug, Clone, Serialize)]
pub struct PlanRecord {
    /// Options used.
    pub options: PlanOptions,
    /// s.
    pub duration_s: f64,
    /// The steps.
    pub steps: Vec<StepRecord>,
    /// The samples.
    pub samples: Vec<SampleRecord>,
}
