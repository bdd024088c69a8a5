//! Why the twin could not start, or stopped.

use robot_model::KinematicsError;

/// Why the twin could not start, or stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TwinError {
    /// An option is out of range.
    #[error("twin option {field} = {value} must be a positive number")]
    InvalidOption {
        /// The option.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The start pose has no inverse kinematics.
    #[error("the moving ring's start pose: {source}")]
    Start {
        /// Why.
        #[source]
        source: KinematicsError,
    },
    /// A value became NaN or infinite.
    #[error(
        "diverged at step {step} (t = {time_s:.3} s): a state value is not finite; try a smaller step or more substeps"
    )]
    NonFinite {
        /// Step.
        step: usize,
        /// s.
        time_s: f64,
    },
    /// A ball closure opened.
    #[error(
        "diverged at step {step} (t = {time_s:.3} s): a ball closure opened by {:.3} mm (tolerance {:.3} mm); \
         try more substeps or a smaller step", residual_m * 1e3, tolerance_m * 1e3
    )]
    LoopOpened {
        /// Step.
        step: usize,
        /// s.
        time_s: f64,
        /// Gap, m.
        residual_m: f64,
        /// Tolerance, m.
        tolerance_m: f64,
    },
    /// An actuator stayed at its rating too long.
    #[error(
        "stopped at step {step} (t = {time_s:.3} s): actuator \"{actuator}\" has been at its rating {rating} \
         for {duration_s:.3} s: the load exceeds what it can hold"
    )]
    Saturated {
        /// Step.
        step: usize,
        /// s.
        time_s: f64,
        /// Actuator joint.
        actuator: String,
        /// N·m or N.
        rating: f64,
        /// s.
        duration_s: f64,
    },
    /// A joint left its range.
    #[error(
        "stopped at step {step} (t = {time_s:.3} s): joint \"{joint}\" at {value:.5} is outside \
         [{lower:.5}, {upper:.5}] (rad or m)"
    )]
    JointOutOfRange {
        /// Step.
        step: usize,
        /// s.
        time_s: f64,
        /// Joint or ball.
        joint: String,
        /// rad or m.
        value: f64,
        /// rad or m.
        lower: f64,
        /// rad or m.
        upper: f64,
    },
}
