//! The twin's per-step state, its run summary, the observer that sinks plug in, and its errors.

use nalgebra::{Isometry3, Vector3};
use robot_model::{ACTUATOR_COUNT, ARM_COUNT};
use serde::Serialize;

use crate::anatomy::alignment::AlignmentError;
use crate::twin::model::TwinModel;

/// The force on the bone and its parts at one moment, N.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BoneLoadParts {
    /// The force the pins carry to the bone, N.
    pub total_n: f64,
    /// The muscles' pull, which the robot's traction holds: the robot's own share, N.
    pub muscles_n: f64,
    /// The push on the fragment, N.
    pub push_n: f64,
}

/// Everything the twin knows after a step (the `mjData` of this project).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TwinState {
    /// Steps taken.
    pub step: usize,
    /// Simulated time, s.
    pub time_s: f64,
    /// The moving ring's pose.
    pub base_from_ring: Isometry3<f64>,
    /// The distal fragment's pose.
    pub base_from_distal: Isometry3<f64>,
    /// Per arm: swing rad, tilt rad, extend m, measured from the bodies.
    pub joint_values: [[f64; 3]; ARM_COUNT],
    /// Per arm: angle between the ball's cone axes, rad.
    pub cone_rad: [f64; ARM_COUNT],
    /// The setpoints of this step (swing rad, extend m, per arm).
    pub setpoints: [f64; ACTUATOR_COUNT],
    /// Actuator efforts (swing N·m, extend N, per arm): the servo impulses of the last substep
    /// over its duration.
    pub actuator_efforts: [f64; ACTUATOR_COUNT],
    /// Per arm: force of the ball joint on the moving ring, base frame, N.
    pub ball_forces_n: [Vector3<f64>; ARM_COUNT],
    /// Per arm: force of the fixed ring on the arm through the universal joint, base frame, N.
    pub universal_forces_n: [Vector3<f64>; ARM_COUNT],
    /// Per muscle, m.
    pub muscle_lengths_m: Vec<f64>,
    /// Per muscle, N.
    pub muscle_tensions_n: Vec<f64>,
    /// Widest gap of the three ball closures, m.
    pub loop_residual_m: f64,
    /// Alignment error against the true anatomy.
    pub alignment: AlignmentError,
    /// The force the distal pins carry to the bone (the muscles' pull and any push on the
    /// fragment), N: the truth the safety monitor estimates.
    pub bone_force_n: f64,
    /// The muscles' part of it, N: the pull that the robot's traction holds.
    pub muscle_pull_n: f64,
    /// A push's part of it (a fault's force on the fragment), N.
    pub push_n: f64,
    /// Whether the last step was taken at the transient substeps
    /// (`TwinOptions::transient_substeps`).
    pub transient: bool,
}

impl TwinState {
    pub(crate) fn empty(model: &TwinModel) -> Self {
        let muscles = model.anatomy.muscles.muscles.len();
        Self {
            step: 0,
            time_s: 0.0,
            base_from_ring: Isometry3::identity(),
            base_from_distal: Isometry3::identity(),
            joint_values: [[0.0; 3]; ARM_COUNT],
            cone_rad: [0.0; ARM_COUNT],
            setpoints: [0.0; ACTUATOR_COUNT],
            actuator_efforts: [0.0; ACTUATOR_COUNT],
            ball_forces_n: [Vector3::zeros(); ARM_COUNT],
            universal_forces_n: [Vector3::zeros(); ARM_COUNT],
            muscle_lengths_m: vec![0.0; muscles],
            muscle_tensions_n: vec![0.0; muscles],
            loop_residual_m: 0.0,
            alignment: AlignmentError::default(),
            bone_force_n: 0.0,
            muscle_pull_n: 0.0,
            push_n: 0.0,
            transient: false,
        }
    }

    /// Sum of the muscle tensions, N.
    pub fn total_muscle_tension_n(&self) -> f64 {
        self.muscle_tensions_n.iter().sum()
    }

    /// Whether every number in the state is finite.
    pub fn is_finite(&self) -> bool {
        let pose_ok = |p: &Isometry3<f64>| {
            p.translation
                .vector
                .iter()
                .chain(p.rotation.coords.iter())
                .all(|v| v.is_finite())
        };
        pose_ok(&self.base_from_ring)
            && pose_ok(&self.base_from_distal)
            && self.joint_values.iter().flatten().all(|v| v.is_finite())
            && self.actuator_efforts.iter().all(|v| v.is_finite())
            && self
                .ball_forces_n
                .iter()
                .chain(&self.universal_forces_n)
                .all(|v| v.iter().all(|x| x.is_finite()))
            && self.muscle_tensions_n.iter().all(|v| v.is_finite())
            && self.loop_residual_m.is_finite()
    }
}

/// Receives the twin's states as it runs: the sinks (rerun, CSV) implement it in the root crate.
pub trait TwinObserver {
    /// A recorded state (every `record_every` steps, the first and the last).
    fn on_state(&mut self, state: &TwinState);
    /// A fault started or ended, a safety limit was crossed, a stop ended or the plan resumed.
    fn on_event(&mut self, event: &crate::twin::events::TwinEvent) {
        let _ = event;
    }
    /// Progress: `done` of `total` steps.
    fn on_progress(&mut self, done: usize, total: usize) {
        let _ = (done, total);
    }
}

/// An observer that keeps nothing.
impl TwinObserver for () {
    fn on_state(&mut self, _: &TwinState) {}
}

/// Every recorded state, kept in memory.
impl TwinObserver for Vec<TwinState> {
    fn on_state(&mut self, state: &TwinState) {
        self.push(state.clone());
    }
}

/// Peaks over every step of a run (not only the recorded ones).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// Steps taken.
    pub steps: usize,
    /// Largest |effort| per actuator, N·m or N.
    pub peak_efforts: [f64; ACTUATOR_COUNT],
    /// Largest total muscle tension, N.
    pub peak_muscle_total_n: f64,
    /// Widest closure gap, m.
    pub worst_loop_residual_m: f64,
    /// Largest force on the bone, N.
    pub peak_bone_force_n: f64,
    /// The faults injected, in the order they started.
    pub faults: Vec<crate::twin::fault::FaultRecord>,
    /// The safety monitor's record (`None`: no monitor).
    pub safety: Option<crate::twin::safety::SafetyRecord>,
    /// When an actuator's effort first reached its rating (within 0.1 %), s.
    pub first_at_rating_s: Option<f64>,
    /// When the force on the bone first passed the monitor's limit, s.
    pub first_over_bone_limit_s: Option<f64>,
    /// The bone force at that moment and its parts: the total, the muscles' pull the robot's traction
    /// holds (the robot's own share), and a push's, N.
    pub bone_force_at_overload: Option<BoneLoadParts>,
    /// The largest force on the bone once the monitor's stop had ended (the robot held), N.
    pub peak_bone_force_after_stop_n: f64,
    /// The state when the safety monitor's stop ended.
    pub state_at_stop: Option<TwinState>,
    /// The last state.
    pub final_state: Option<TwinState>,
    /// Steps taken at the transient substeps (multibody arms; `TwinOptions::transient_substeps`).
    pub transient_steps: usize,
}

impl RunSummary {
    pub(crate) fn new(_: &TwinModel) -> Self {
        Self {
            steps: 0,
            peak_efforts: [0.0; ACTUATOR_COUNT],
            peak_muscle_total_n: 0.0,
            worst_loop_residual_m: 0.0,
            peak_bone_force_n: 0.0,
            faults: Vec::new(),
            safety: None,
            first_at_rating_s: None,
            first_over_bone_limit_s: None,
            bone_force_at_overload: None,
            peak_bone_force_after_stop_n: 0.0,
            state_at_stop: None,
            final_state: None,
            transient_steps: 0,
        }
    }

    pub(crate) fn absorb(&mut self, s: &TwinState) {
        self.steps += 1;
        self.transient_steps += usize::from(s.transient);
        for (peak, e) in self.peak_efforts.iter_mut().zip(&s.actuator_efforts) {
            *peak = peak.max(e.abs());
        }
        self.peak_muscle_total_n = self.peak_muscle_total_n.max(s.total_muscle_tension_n());
        self.worst_loop_residual_m = self.worst_loop_residual_m.max(s.loop_residual_m);
        self.peak_bone_force_n = self.peak_bone_force_n.max(s.bone_force_n);
    }
}
