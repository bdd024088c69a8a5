//! The quasi-static force budget of a plan: every sample through the inverse kinematics, the
//! muscle model and the statics, with peaks per step and actuator. The fast fidelity of
//! force-budget sweeps (the twin is the dynamic one).
//!
//! Unlike [`crate::check_plan`], nothing here stops at a rating: a budget reports how much force
//! a plan needs, whether or not the robot has it.

use robot_model::{ACTUATOR_COUNT, KinematicsError, RobotModel};
use serde::Serialize;

use crate::anatomy::model::Anatomy;
use crate::anatomy::muscles::MuscleState;
use crate::plan::checks::ring_load;
use crate::plan::planner::Plan;

/// Per-call scratch space of [`quasi_static_budget`].
#[derive(Debug, Default)]
pub struct BudgetWorkspace {
    muscles: MuscleState,
}

/// Peaks of one plan, quasi-static.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QuasiStaticBudget {
    /// Per step of the plan: peak |effort| per actuator (swing N·m, extend N, per arm).
    pub peak_efforts: Vec<[f64; ACTUATOR_COUNT]>,
    /// Per step: peak total muscle tension, N.
    pub peak_muscle_n: Vec<f64>,
    /// Samples evaluated.
    pub samples: usize,
}

impl QuasiStaticBudget {
    /// Peak |effort| per actuator over the whole plan, and the step it occurs in.
    pub fn overall(&self) -> [(f64, usize); ACTUATOR_COUNT] {
        let mut out = [(0.0, 0); ACTUATOR_COUNT];
        for (step, peaks) in self.peak_efforts.iter().enumerate() {
            for (o, &p) in out.iter_mut().zip(peaks) {
                if p > o.0 {
                    *o = (p, step);
                }
            }
        }
        out
    }
}

/// Why a budget could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BudgetError {
    /// A sample is out of reach or at a singularity.
    #[error("step {step}, t = {time_s:.2} s: {source}")]
    Sample {
        /// The step's name.
        step: &'static str,
        /// Sample time, s.
        time_s: f64,
        /// The kinematic failure.
        #[source]
        source: KinematicsError,
    },
}

/// The quasi-static efforts of every sample of `plan` with the muscles of `anatomy`: the load
/// of [`ring_load`] (muscles at the planned pose and velocity, gravity on the distal fragment
/// and the moving ring) and the arms' own weight ([`RobotModel::arm_weight_wrench`]) balanced
/// by the actuators.
pub fn quasi_static_budget(
    model: &RobotModel,
    anatomy: &Anatomy,
    plan: &Plan,
    workspace: &mut BudgetWorkspace,
) -> Result<QuasiStaticBudget, BudgetError> {
    let mut budget = QuasiStaticBudget {
        peak_efforts: vec![[0.0; ACTUATOR_COUNT]; plan.steps.len()],
        peak_muscle_n: vec![0.0; plan.steps.len()],
        samples: 0,
    };
    for sample in &plan.samples {
        let fail = |source| BudgetError::Sample {
            step: plan.steps[sample.step].kind.name(),
            time_s: sample.time_s,
            source,
        };
        let load = ring_load(
            model,
            anatomy,
            &plan.base_from_proximal,
            sample,
            &mut workspace.muscles,
        );
        let ik = model
            .inverse_kinematics(&sample.base_from_ring)
            .map_err(fail)?;
        let statics = model
            .statics_with_arm_weight(&ik, &load, &anatomy.gravity_in_base)
            .map_err(fail)?;
        for (peak, effort) in budget.peak_efforts[sample.step]
            .iter_mut()
            .zip(statics.actuator_efforts)
        {
            *peak = peak.max(effort.abs());
        }
        let muscle = &mut budget.peak_muscle_n[sample.step];
        *muscle = muscle.max(workspace.muscles.total_tension_n());
        budget.samples += 1;
    }
    Ok(budget)
}
