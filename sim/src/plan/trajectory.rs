//! Actuator trajectories: timed setpoints of the six actuated joints, linearly interpolated.

use robot_model::ACTUATOR_COUNT;
use serde::Serialize;

use crate::plan::planner::Plan;

/// Why a trajectory cannot be driven.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// Too few samples, or times not increasing.
    #[error("trajectory: {problem}")]
    Malformed {
        /// What is wrong.
        problem: String,
    },
    /// A plan sample is out of reach, so it has no setpoints.
    #[error(
        "the plan has no setpoints at t = {time_s:.3} s (pose out of reach); check the plan first"
    )]
    Unreachable {
        /// Sample time, s.
        time_s: f64,
    },
}

/// Setpoints of the six actuated joints over time (swing rad, extend m, per arm).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ActuatorTrajectory {
    /// Strictly increasing sample times, s.
    pub times_s: Vec<f64>,
    /// Setpoints at those times.
    pub setpoints: Vec<[f64; ACTUATOR_COUNT]>,
}

impl ActuatorTrajectory {
    /// A trajectory from samples; times must increase strictly.
    pub fn new(
        times_s: Vec<f64>,
        setpoints: Vec<[f64; ACTUATOR_COUNT]>,
    ) -> Result<Self, TrajectoryError> {
        if times_s.is_empty() || times_s.len() != setpoints.len() {
            return Err(TrajectoryError::Malformed {
                problem: format!(
                    "{} times for {} setpoints (at least one of each, as many of each)",
                    times_s.len(),
                    setpoints.len()
                ),
            });
        }
        if let Some(k) = times_s
            .windows(2)
            .position(|w| w[1] <= w[0] || w[1].is_nan())
        {
            return Err(TrajectoryError::Malformed {
                problem: format!(
                    "times must increase: sample {} at {} s follows {} s",
                    k + 1,
                    times_s[k + 1],
                    times_s[k]
                ),
            });
        }
        if times_s
            .iter()
            .chain(setpoints.iter().flatten())
            .any(|v| !v.is_finite())
        {
            return Err(TrajectoryError::Malformed {
                problem: "contains NaN or infinity".into(),
            });
        }
        Ok(Self { times_s, setpoints })
    }

    /// The setpoints of a plan (which must be reachable everywhere).
    pub fn from_plan(plan: &Plan) -> Result<Self, TrajectoryError> {
        let mut times = Vec::with_capacity(plan.samples.len());
        let mut setpoints = Vec::with_capacity(plan.samples.len());
        for s in &plan.samples {
            let q = s
                .actuated
                .ok_or(TrajectoryError::Unreachable { time_s: s.time_s })?;
            if times.last().is_some_and(|&t| s.time_s <= t) {
                continue;
            }
            times.push(s.time_s);
            setpoints.push(q);
        }
        Self::new(times, setpoints)
    }

    /// A constant setpoint held from t = 0.
    pub fn hold(setpoint: [f64; ACTUATOR_COUNT]) -> Self {
        Self {
            times_s: vec![0.0],
            setpoints: vec![setpoint],
        }
    }

    /// Last sample time, s.
    pub fn end_s(&self) -> f64 {
        self.times_s.last().copied().unwrap_or(0.0)
    }

    /// Setpoints and their rates at time `t` (held constant outside the samples).
    pub fn at(&self, t: f64) -> ([f64; ACTUATOR_COUNT], [f64; ACTUATOR_COUNT]) {
        let n = self.times_s.len();
        if n == 1 || t <= self.times_s[0] {
            return (self.setpoints[0], [0.0; ACTUATOR_COUNT]);
        }
        if t >= self.times_s[n - 1] {
            return (self.setpoints[n - 1], [0.0; ACTUATOR_COUNT]);
        }
        let k = self.times_s.partition_point(|&s| s <= t) - 1;
        let (t0, t1) = (self.times_s[k], self.times_s[k + 1]);
        let f = (t - t0) / (t1 - t0);
        let (a, b) = (&self.setpoints[k], &self.setpoints[k + 1]);
        (
            std::array::from_fn(|i| a[i] + f * (b[i] - a[i])),
            std::array::from_fn(|i| (b[i] - a[i]) / (t1 - t0)),
        )
    }
}
