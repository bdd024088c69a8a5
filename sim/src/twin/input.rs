//! The plant's inputs for one step (MuJoCo's `ctrl`, `xfrc_applied` and `eq_active`): what each
//! drive does, external wrenches, muscle tone and pin stiffness. Controllers, faults and the
//! safety monitor act on the robot only through these.

use nalgebra::Vector3;
use robot_model::ACTUATOR_COUNT;

/// An effort at this share of its limit counts as at the limit: a force-limited rapier motor
/// reaches its limit only to within the solver's rounding.
pub(crate) const AT_LIMIT: f64 = 0.999;

/// What one drive does during a step. Positions are in the plant's true joint coordinates
/// (rad for a swing, m for an extend); a faulty encoder is mapped in before the plant sees them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// A force-limited position servo (rapier's implicit PD motor): its target moves linearly
    /// from `target_start` to `target_end` over the step's substeps.
    Servo {
        /// Target at the step's start, rad or m.
        target_start: f64,
        /// Target at the step's end, rad or m.
        target_end: f64,
        /// Target velocity, rad/s or m/s.
        rate: f64,
        /// N·m/rad or N/m.
        stiffness: f64,
        /// N·m·s/rad or N·s/m.
        damping: f64,
        /// Largest effort the drive gives, N·m or N.
        max_effort: f64,
    },
    /// No power: no effort at all.
    Limp,
    /// The holding brake: holds the joint where it engaged, slipping above `holding_effort`.
    Brake {
        /// N·m or N.
        holding_effort: f64,
    },
    /// Jammed (a seized gearbox or screw): locked where it jammed, with no limit.
    Jammed,
}

impl Drive {
    /// Whether the drive holds its joint mechanically (brake or jam).
    pub fn is_held(&self) -> bool {
        matches!(self, Drive::Brake { .. } | Drive::Jammed)
    }
}

/// A force and a moment about a point, base frame (N, N·m).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    /// N.
    pub force_n: Vector3<f64>,
    /// N·m.
    pub moment_nm: Vector3<f64>,
}

impl Wrench {
    /// Whether both parts are zero.
    pub fn is_zero(&self) -> bool {
        self.force_n == Vector3::zeros() && self.moment_nm == Vector3::zeros()
    }
}

/// Everything the plant takes for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantInput {
    /// Per actuator (swing, extend per arm).
    pub drives: [Drive; ACTUATOR_COUNT],
    /// Extra wrench on the moving ring, moment about the ring's origin.
    pub ring_wrench: Wrench,
    /// Extra wrench on the distal fragment, moment about the fragment's origin.
    pub fragment_wrench: Wrench,
    /// Multiplies every muscle's tension (1 = the anatomy's tone).
    pub muscle_tone: f64,
    /// Multiplies the compliant pins' stiffness (1 = as built).
    pub pin_stiffness_scale: f64,
}

impl PlantInput {
    /// Whether `other` has the same loads, tone, pins and drive kinds and limits as this (the
    /// servo targets aside).
    pub fn same_loads_and_limits(&self, other: &Self) -> bool {
        let limits = |d: &Drive| match *d {
            Drive::Servo { max_effort, .. } => (0, max_effort),
            Drive::Limp => (1, 0.0),
            Drive::Brake { holding_effort } => (2, holding_effort),
            Drive::Jammed => (3, 0.0),
        };
        self.ring_wrench == other.ring_wrench
            && self.fragment_wrench == other.fragment_wrench
            && self.muscle_tone == other.muscle_tone
            && self.pin_stiffness_scale == other.pin_stiffness_scale
            && self
                .drives
                .iter()
                .map(limits)
                .eq(other.drives.iter().map(limits))
    }

    /// Every drive limp, no extra load, the anatomy's own tone and pins.
    pub fn idle() -> Self {
        Self {
            drives: [Drive::Limp; ACTUATOR_COUNT],
            ring_wrench: Wrench::default(),
            fragment_wrench: Wrench::default(),
            muscle_tone: 1.0,
            pin_stiffness_scale: 1.0,
        }
    }
}
