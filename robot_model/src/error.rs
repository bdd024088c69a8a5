//! Error types of the robot model: loading a URDF and evaluating kinematics.

use std::path::PathBuf;

/// Why a URDF could not be turned into a [`crate::RobotModel`].
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file that was asked for.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// The text is not well-formed XML.
    #[error("not well-formed XML at line {line}, column {column}: {message}")]
    Xml {
        /// 1-based line of the fault.
        line: u32,
        /// 1-based column of the fault.
        column: u32,
        /// The XML parser's words.
        message: String,
    },
    /// urdf-rs rejected the document (a missing required attribute, a bad number, ...).
    #[error("not a valid URDF: {message}")]
    Urdf {
        /// urdf-rs's words.
        message: String,
    },
    /// The URDF is valid but does not describe a Robossis-style 3-RRPS mechanism.
    #[error("{element} (line {line}): {problem}")]
    Invalid {
        /// The element at fault, e.g. `joint "arm2_extend"`.
        element: String,
        /// 1-based line of that element in the file (0 when it is missing altogether).
        line: u32,
        /// What is wrong and what is allowed.
        problem: String,
    },
    /// An override of the compiled model is out of range.
    #[error("{field} = {value}: {allowed}")]
    Override {
        /// The override.
        field: &'static str,
        /// Its value, in its SI unit.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A fault in a named file: the inner error with the file's path in front.
    #[error("{path}: {source}")]
    InFile {
        /// The URDF file.
        path: PathBuf,
        /// What is wrong inside it.
        #[source]
        source: Box<ModelError>,
    },
}

/// Why a kinematic or static evaluation has no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinematicsError {
    /// A pose puts an arm in a configuration its joints cannot represent.
    #[error("arm {arm}: {reason}")]
    DegenerateArm {
        /// 1-based arm number.
        arm: usize,
        /// What is degenerate, with numbers.
        reason: String,
    },
    /// A pose or joint vector contains NaN or infinity.
    #[error("non-finite input: {what}")]
    NonFinite {
        /// Which input.
        what: &'static str,
    },
    /// Forward kinematics did not converge.
    #[error(
        "forward kinematics did not converge in {iterations} Newton iterations \
         (largest actuated-joint residual {residual:.3e}, in rad or m); \
         the joint values may be outside the workspace, or the guess too far"
    )]
    NoConvergence {
        /// Iterations spent.
        iterations: usize,
        /// Largest residual left, rad or m.
        residual: f64,
    },
    /// The mechanism is at or too close to a singularity.
    #[error(
        "the pose is singular: inverse condition number {inverse_condition:.3e} \
         is below {threshold:.1e}"
    )]
    Singular {
        /// Inverse condition number of the homogenised Jacobian at the pose.
        inverse_condition: f64,
        /// The threshold that was applied.
        threshold: f64,
    },
    /// A linear system of the statics or the Newton step has no solution at this pose.
    #[error(
        "{what} has no solution: the mechanism is singular here \
         (inverse condition number {inverse_condition:.3e})"
    )]
    SingularSystem {
        /// Which computation.
        what: &'static str,
        /// Inverse condition number of the homogenised Jacobian at the pose.
        inverse_condition: f64,
    },
}
