//! Error types of the simulation crate.

use robot_model::KinematicsError;

/// Why an anatomy or muscle model could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnatomyError {
    /// A parameter is outside its allowed range.
    #[error("{field} = {value} is out of range: {allowed}")]
    OutOfRange {
        /// The parameter.
        field: String,
        /// Its value, in the parameter's SI unit.
        value: f64,
        /// What is allowed.
        allowed: String,
    },
    /// A femur mesh is unusable (open, not manifold, in the wrong units).
    #[error("femur mesh ({origin}): {problem}")]
    Mesh {
        /// Where the mesh came from.
        origin: String,
        /// What is wrong.
        problem: String,
    },
    /// The fracture plane does not cut the femur into two pieces.
    #[error(
        "the fracture plane does not cut the femur ({origin}): {problem}; move fracture.level inside the bone or lower fracture.obliquity_deg"
    )]
    FractureMissesBone {
        /// Where the femur came from.
        origin: String,
        /// What the cut found.
        problem: String,
    },
    /// The muscle table could not be read.
    #[error("muscle table, line {line}: {problem}")]
    MuscleTable {
        /// 1-based line in the CSV.
        line: usize,
        /// What is wrong.
        problem: String,
    },
    /// A muscle override names a muscle the model does not have.
    #[error("unknown muscle \"{name}\"; the muscles spanning this fracture are: {known}")]
    UnknownMuscle {
        /// The name given.
        name: String,
        /// The names available.
        known: String,
    },
}

impl AnatomyError {
    /// `Ok` when `value` is finite and `ok`, else [`AnatomyError::OutOfRange`] naming the field
    /// and what is allowed.
    pub fn check(field: &str, value: f64, ok: bool, allowed: &str) -> Result<(), Self> {
        if value.is_finite() && ok {
            Ok(())
        } else {
            Err(Self::OutOfRange {
                field: field.to_string(),
                value,
                allowed: allowed.to_string(),
            })
        }
    }
}

/// Why a plan could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// An input pose or option is not usable.
    #[error("invalid planner input: {field}: {problem}")]
    InvalidInput {
        /// Which input.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// The plan would need more samples than its budget allows.
    #[error(
        "the plan lasts {duration_s:.1} s and needs {samples} samples; at most {limit} fit the memory budget (lower plan.sample_rate_hz or raise the speeds)"
    )]
    TooLong {
        /// The plan's duration, s.
        duration_s: f64,
        /// Samples it would need.
        samples: f64,
        /// The most allowed.
        limit: usize,
    },
    /// The start pose of the moving ring cannot be evaluated.
    #[error("the moving ring's start pose: {source}")]
    Start {
        /// The kinematic failure.
        #[source]
        source: KinematicsError,
    },
}
