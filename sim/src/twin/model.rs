//! The twin's model: everything a run shares and never changes (robot, anatomy, how the
//! fragment sits on the ring, the options, the compiled faults, the monitor's limits and the sensors), as
//! MuJoCo's `mjModel` is to its `mjData`.

use std::sync::Arc;

use nalgebra::Isometry3;
use robot_model::{ACTUATOR_COUNT, ActuatorId, JointKind, RobotModel};
use serde::{Deserialize, Serialize};

use crate::anatomy::model::Anatomy;
use crate::anatomy::muscles::MuscleState;
use crate::twin::control::ServoSettings;
use crate::twin::error::TwinError;
use crate::twin::fault::FaultSchedule;
pub use crate::twin::pins::PinCompliance;
use crate::twin::safety::{SafetyLimits, Watched};
use crate::twin::sensors::{LoadPrediction, SensorModel};

/// How the twin models the arms.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ArmFormulation {
    /// Every arm joint an impulse joint, solved as a constraint with the ball closures; the
    /// drives are rapier's force-limited motors, their efforts read from the motor impulses.
    Impulse,
    /// Each arm a multibody in reduced coordinates (swing, tilt, extend), only the ball
    /// closures solved as constraints; the plant applies each drive's effort itself (the
    /// default: it matches the impulse arms and MuJoCo, closer to MuJoCo, at 7 times their
    /// speed).
    #[default]
    Multibody,
}

impl ArmFormulation {
    /// Solver substeps per 2 ms step that meet the twin's accuracy (hold efforts within 0.1 %
    /// of the statics, closures within 0.01 mm) and the MuJoCo cross-check's limits, from the
    /// settings tables of `cargo bench -p sim --bench twin_speed` (README, "Speed"): 20 for
    /// impulse arms; 2 for multibody arms (one substep misses the cross-check's 0.25 % on one
    /// swing effort), 4 on `compliant_pins` (the pins are impulse-joint springs: at 2 substeps
    /// the fragment slips 2.2 % more than load over stiffness, at 4 by 0.0 %;
    /// `sim/tests/faults.rs`).
    pub fn substeps(self, compliant_pins: bool) -> usize {
        match (self, compliant_pins) {
            (ArmFormulation::Impulse, _) => 20,
            (ArmFormulation::Multibody, false) => 2,
            (ArmFormulation::Multibody, true) => 4,
        }
    }

    /// Substeps per 2 ms step around a transient (multibody arms only; see
    /// [`TwinOptions::transient_substeps`]): 80. A servo whose encoder jumps by 3 mm peaks,
    /// over the step of the jump, 18, 2.3, 1.2, 0.6 and 0.3 % under the extrapolated limit
    /// at 2, 20, 40, 80 and 160 substeps (first order: the error halves with the substep); the
    /// impulse arms at their 20 are 0.8 % over it (`sim/tests/sensors.rs`). Impulse arms take
    /// every step at their one count.
    pub fn transient_substeps(self, compliant_pins: bool) -> usize {
        match self {
            ArmFormulation::Impulse => self.substeps(compliant_pins),
            ArmFormulation::Multibody => 80,
        }
    }

    /// Projected Gauss-Seidel passes per substep, chosen with [`Self::substeps`]: two for
    /// impulse arms (one leaves the closures unconverged under a high muscle load); four for
    /// multibody arms, whose two substeps with two passes leave a closure 0.02 mm open under a
    /// 500 N hold (`sim/tests/twin.rs`), for no measurable time.
    pub fn pgs_iterations(self) -> usize {
        match self {
            ArmFormulation::Impulse => 2,
            ArmFormulation::Multibody => 4,
        }
    }
}

/// Step, solver, servo and divergence settings of the twin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwinOptions {
    /// How the arms are modelled.
    pub arms: ArmFormulation,
    /// Fixed time step, s.
    pub dt_s: f64,
    /// Solver substeps per step.
    pub substeps: usize,
    /// Solver substeps of a step in a transient (multibody arms; at least `substeps`). The
    /// servos' fast response (an overdamped pole near 4.6 krad/s behind an extend drive) is
    /// under-resolved at a few substeps per step: backward Euler damps it, so the step-mean
    /// effort after an encoder's jump comes out 18 % low at 2. A step is in a transient when
    /// a drive's effort would jump at its start or within it by more than
    /// `transient_tolerance` of its rating, or the load on the ring or the fragment changes by
    /// that share of the least extend rating, and it stays in one while a drive's step-mean
    /// effort still moves by that much per step.
    pub transient_substeps: usize,
    /// See `transient_substeps`: a share of each drive's rating (0.01: 1 %).
    pub transient_tolerance: f64,
    /// Projected Gauss-Seidel iterations inside each substep.
    pub pgs_iterations: usize,
    /// Swing servo stiffness, N·m/rad.
    pub swing_stiffness_nm_per_rad: f64,
    /// Swing servo damping, N·m·s/rad.
    pub swing_damping_nm_s_per_rad: f64,
    /// Extend servo stiffness, N/m.
    pub extend_stiffness_n_per_m: f64,
    /// Extend servo damping, N·s/m.
    pub extend_damping_n_s_per_m: f64,
    /// Reflected rotor inertia of each swing motor about its axis (MuJoCo's joint `armature`),
    /// kg·m². A geared 80 N·m drive has some 0.01 to 0.1 kg·m²; besides being real, it keeps
    /// the iterative solver well conditioned next to the cardan cross's tiny own inertia.
    pub swing_armature_kg_m2: f64,
    /// Integral action of the servos: the position error is integrated at this rate, 1/s
    /// (0 = pure PD, which leaves a load-dependent tracking error).
    pub integral_rate_per_s: f64,
    /// The run stops when a ball closure opens wider than this, m.
    pub loop_tolerance_m: f64,
    /// The run stops when an actuator stays at its rating longer than this, s.
    pub saturation_limit_s: f64,
    /// How the distal pins give way (`None`: rigid pins; see [`PinCompliance::of_pins`]).
    pub pin_compliance: Option<PinCompliance>,
    /// Pass every n-th step to the observer.
    pub record_every: usize,
    /// Before t = 0 the twin holds the start pose this long, s, so that the servos have taken
    /// up the arms' own weight and the run starts at rest in equilibrium (0 = no settling).
    pub settle_s: f64,
    /// A brake or a jammed joint holds with this times its servo's stiffness.
    pub lock_stiffness_scale: f64,
    /// ... and this times its servo's damping.
    pub lock_damping_scale: f64,
}

impl Default for TwinOptions {
    fn default() -> Self {
        Self {
            arms: ArmFormulation::Multibody,
            dt_s: 0.002,
            // The arms' own solver settings, each chosen from its convergence table (see
            // `ArmFormulation::substeps`, `transient_substeps` and `pgs_iterations`).
            substeps: ArmFormulation::Multibody.substeps(false),
            transient_substeps: ArmFormulation::Multibody.transient_substeps(false),
            transient_tolerance: 0.01,
            pgs_iterations: ArmFormulation::Multibody.pgs_iterations(),
            swing_stiffness_nm_per_rad: 2.0e4,
            swing_damping_nm_s_per_rad: 100.0,
            extend_stiffness_n_per_m: 2.0e6,
            extend_damping_n_s_per_m: 5.0e3,
            swing_armature_kg_m2: 0.02,
            integral_rate_per_s: 5.0,
            loop_tolerance_m: 1e-3,
            saturation_limit_s: 0.5,
            pin_compliance: None,
            record_every: 10,
            settle_s: 0.5,
            // A holding brake or a seized screw is far stiffer than the position loop: 100x
            // the servo stiffness, with ten times its damping (about critical for the rod and
            // ring behind an extend drive), is stiff and still well inside the implicit
            // spring's stable range at 100 us substeps.
            lock_stiffness_scale: 100.0,
            lock_damping_scale: 10.0,
        }
    }
}

impl TwinOptions {
    /// The defaults with `arms` at their own solver settings (substeps, transient substeps and
    /// Gauss-Seidel passes), on compliant pins or not.
    pub fn of_arms(arms: ArmFormulation, compliant_pins: bool) -> Self {
        Self {
            arms,
            substeps: arms.substeps(compliant_pins),
            transient_substeps: arms.transient_substeps(compliant_pins),
            pgs_iterations: arms.pgs_iterations(),
            ..Self::default()
        }
    }
}

/// Everything a run shares and never changes.
#[derive(Debug, Clone)]
pub struct TwinModel {
    /// The robot.
    pub robot: Arc<RobotModel>,
    /// The true anatomy.
    pub anatomy: Arc<Anatomy>,
    /// How the distal fragment truly sits on the moving ring.
    pub ring_from_distal: Isometry3<f64>,
    /// Settings.
    pub options: TwinOptions,
    /// The faults injected into a run (none by default).
    pub faults: FaultSchedule,
    /// The safety monitor's limits (`None`: no monitor).
    pub safety: Option<SafetyLimits>,
    /// The sensors beside the drives' own (none by default).
    pub sensors: SensorModel,
    /// The plan's prediction of the pins' load, that the monitor holds the measured one
    /// against (`None`: no prediction).
    pub load_prediction: Option<LoadPrediction>,
}

impl TwinModel {
    /// The twin of `anatomy` held by `robot`, with the distal fragment pinned to the moving ring
    /// while the ring is at `base_from_ring_start` (so the fragment starts at its true pose).
    pub fn new(
        robot: Arc<RobotModel>,
        anatomy: Arc<Anatomy>,
        base_from_ring_start: &Isometry3<f64>,
        options: TwinOptions,
    ) -> Result<Self, TwinError> {
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(TwinError::InvalidOption { field, value: v })
            }
        };
        positive("dt_s", options.dt_s)?;
        positive("substeps", options.substeps as f64)?;
        positive("pgs_iterations", options.pgs_iterations as f64)?;
        positive("transient_substeps", options.transient_substeps as f64)?;
        positive("transient_tolerance", options.transient_tolerance)?;
        positive("record_every", options.record_every as f64)?;
        positive("loop_tolerance_m", options.loop_tolerance_m)?;
        positive("saturation_limit_s", options.saturation_limit_s)?;
        for (field, v) in [
            (
                "swing_stiffness_nm_per_rad",
                options.swing_stiffness_nm_per_rad,
            ),
            ("extend_stiffness_n_per_m", options.extend_stiffness_n_per_m),
        ] {
            positive(field, v)?;
        }
        if !(options.swing_armature_kg_m2.is_finite() && options.swing_armature_kg_m2 >= 0.0) {
            return Err(TwinError::InvalidOption {
                field: "swing_armature_kg_m2",
                value: options.swing_armature_kg_m2,
            });
        }
        if let Some(p) = options.pin_compliance {
            positive("pin_compliance.stiffness_n_per_m", p.stiffness_n_per_m)?;
            positive(
                "pin_compliance.rotational_stiffness_nm_per_rad",
                p.rotational_stiffness_nm_per_rad,
            )?;
            positive(
                "pin_compliance.anchor_from_fracture_m",
                p.anchor_from_fracture_m,
            )?;
        }
        let base_from_distal = anatomy.base_from_proximal * anatomy.proximal_from_distal_start;
        let ring_from_distal = base_from_ring_start.inverse() * base_from_distal;
        Ok(Self {
            robot,
            anatomy,
            ring_from_distal,
            options,
            faults: FaultSchedule::default(),
            safety: None,
            sensors: SensorModel::default(),
            load_prediction: None,
        })
    }

    /// This model with `faults` injected and the monitor watching with `safety`.
    pub fn with_supervision(mut self, faults: FaultSchedule, safety: Option<SafetyLimits>) -> Self {
        self.faults = faults;
        self.safety = safety;
        self
    }

    /// This model with the extra `sensors` fitted and the plan's `load_prediction` for the
    /// monitor.
    pub fn with_sensors(
        mut self,
        sensors: SensorModel,
        load_prediction: Option<LoadPrediction>,
    ) -> Self {
        self.sensors = sensors;
        self.load_prediction = load_prediction;
        self
    }

    /// The holding brakes (the monitor's settings, else their defaults).
    pub(crate) fn brakes(&self) -> crate::twin::brakes::Brakes {
        self.safety
            .unwrap_or_else(|| SafetyLimits::of(&crate::twin::spec::SafetySection::default()))
            .brakes()
    }

    /// The servo integrators that hold `base_from_ring_start` at rest in static equilibrium
    /// against the muscles and gravity on the ring and the distal fragment (the statics of the
    /// start pose, the arms' weight included, over each servo's stiffness; rad or m); zeros
    /// where the statics cannot be solved.
    pub fn servo_preload(&self, base_from_ring_start: &Isometry3<f64>) -> [f64; ACTUATOR_COUNT] {
        let anatomy = &self.anatomy;
        let mut integral = [0.0; ACTUATOR_COUNT];
        let Ok(ik) = self.robot.inverse_kinematics(base_from_ring_start) else {
            return integral;
        };
        let load = crate::plan::checks::ring_load_at(
            &self.robot,
            anatomy,
            &anatomy.base_from_proximal,
            &(anatomy.base_from_proximal.inverse() * base_from_ring_start * self.ring_from_distal),
            None,
            base_from_ring_start,
            &mut MuscleState::default(),
        );
        if let Ok(statics) =
            self.robot
                .statics_with_arm_weight(&ik, &load, &anatomy.gravity_in_base)
        {
            for ((i, effort), joint) in integral
                .iter_mut()
                .zip(statics.actuator_efforts)
                .zip(self.robot.actuators())
            {
                *i = effort / self.servo_gains(joint.kind).0;
            }
        }
        integral
    }

    /// What the controller runs with: the integral rate and each drive's gains and rating.
    pub fn servo_settings(&self) -> ServoSettings {
        ServoSettings {
            integral_rate_per_s: self.options.integral_rate_per_s,
            gains: std::array::from_fn(|k| {
                self.servo_gains(self.robot.actuator(ActuatorId::ALL[k]).kind)
            }),
            max_effort: std::array::from_fn(|k| {
                self.robot.actuator(ActuatorId::ALL[k]).effort_rating
            }),
        }
    }

    /// What the safety monitor knows of the robot besides its sensors.
    pub fn watched(&self) -> Watched<'_> {
        Watched {
            robot: &self.robot,
            gravity_in_base: self.anatomy.gravity_in_base,
            distal_mass_kg: self.anatomy.distal.mass_kg,
            sensors: &self.sensors,
            load_prediction: self.load_prediction.as_ref(),
        }
    }

    /// The servo stiffness and damping of an actuator kind: (N·m/rad, N·m·s/rad) or (N/m, N·s/m).
    pub fn servo_gains(&self, kind: JointKind) -> (f64, f64) {
        match kind {
            JointKind::Revolute => (
                self.options.swing_stiffness_nm_per_rad,
                self.options.swing_damping_nm_s_per_rad,
            ),
            JointKind::Prismatic => (
                self.options.extend_stiffness_n_per_m,
                self.options.extend_damping_n_s_per_m,
            ),
        }
    }
}
