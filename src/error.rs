//! The pipeline library's one error type: what went wrong, in which class, and so which exit
//! code the binary ends with.
//!
//! Each error belongs to one [`ErrorKind`], decided where it is found (a scenario field out of
//! range is bad input; a refused plan is a failed check; a write that fails is an I/O failure).
//! Context added on the way up keeps the kind, so the binary maps it to its exit code in one
//! place and never guesses from the message.

use std::fmt;

/// The boxed cause of an error: a library crate's typed error, an I/O error, or another
/// [`Error`].
pub type Cause = Box<dyn std::error::Error + Send + Sync + 'static>;

/// The class of a failure, which decides the exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// A scenario, sweep, image, mesh or URDF that is malformed or out of range (exit 2).
    BadInput,
    /// A check failed: a plan refused, a detection refused, an error beyond tolerance (exit 1).
    CheckFailed,
    /// The simulation stopped: it diverged while settling or while running (exit 1).
    Stopped,
    /// The environment failed: a file that cannot be read or written, a viewer that is not
    /// there (exit 3).
    Environment,
}

impl ErrorKind {
    /// The process exit code of this class: 1 a check failed or the simulation stopped, 2 bad
    /// input, 3 an environment or I/O failure.
    pub fn exit_code(self) -> u8 {
        match self {
            ErrorKind::CheckFailed | ErrorKind::Stopped => 1,
            ErrorKind::BadInput => 2,
            ErrorKind::Environment => 3,
        }
    }
}

/// A failure of the pipeline, a sweep or an export, with its class and its chain of causes.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct Error {
    /// The class of the failure.
    pub kind: ErrorKind,
    /// What failed, in the user's terms (a file, a field, a stage).
    pub message: String,
    /// What caused it, if another error did.
    #[source]
    pub cause: Option<Cause>,
    /// What the command had to show before it failed (a run's summary table): it goes to
    /// standard output, the failure to standard error.
    pub output: Option<String>,
}

/// The pipeline's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An error of `kind` with no cause.
    pub fn new(kind: ErrorKind, message: impl fmt::Display) -> Self {
        Error {
            kind,
            message: message.to_string(),
            cause: None,
            output: None,
        }
    }

    /// Bad input (exit 2).
    pub fn bad_input(message: impl fmt::Display) -> Self {
        Self::new(ErrorKind::BadInput, message)
    }

    /// A failed check (exit 1).
    pub fn check_failed(message: impl fmt::Display) -> Self {
        Self::new(ErrorKind::CheckFailed, message)
    }

    /// The simulation stopped (exit 1).
    pub fn stopped(message: impl fmt::Display) -> Self {
        Self::new(ErrorKind::Stopped, message)
    }

    /// An environment or I/O failure (exit 3).
    pub fn environment(message: impl fmt::Display) -> Self {
        Self::new(ErrorKind::Environment, message)
    }

    /// An error of `kind` caused by `cause`.
    pub fn caused(kind: ErrorKind, message: impl fmt::Display, cause: impl Into<Cause>) -> Self {
        Error {
            kind,
            message: message.to_string(),
            cause: Some(cause.into()),
            output: None,
        }
    }

    /// The same failure, of the same kind, with `message` put in front of it.
    pub fn context(self, message: impl fmt::Display) -> Self {
        Error {
            kind: self.kind,
            output: None,
            message: message.to_string(),
            cause: Some(Box::new(self)),
        }
    }

    /// The same failure, with what the command shows before it (`output`, for standard
    /// output).
    pub fn with_output(self, output: impl Into<String>) -> Self {
        Error {
            output: Some(output.into()),
            ..self
        }
    }

    /// The process exit code.
    pub fn exit_code(&self) -> u8 {
        self.kind.exit_code()
    }

    /// The message and its causes on one line, `what: why: why`.
    pub fn chain(&self) -> String {
        let mut text = self.message.clone();
        let mut cause = std::error::Error::source(self);
        while let Some(c) = cause {
            // A message that ends a block (a summary table) is followed by its cause on the
            // next line; a one-line message by `: cause`.
            if !text.ends_with('\n') {
                text.push_str(": ");
            }
            text.push_str(&c.to_string());
            cause = c.source();
        }
        text
    }
}

/// Classify a library error where it is found, with the context that says what failed.
pub trait ResultExt<T> {
    /// The error is bad input (exit 2), with `message` in front.
    fn bad_input(self, message: impl fmt::Display) -> Result<T>;
    /// The error is a failed check (exit 1), with `message` in front.
    fn check_failed(self, message: impl fmt::Display) -> Result<T>;
    /// The error stopped the simulation (exit 1), with `message` in front.
    fn stopped(self, message: impl fmt::Display) -> Result<T>;
    /// The error is an environment or I/O failure (exit 3), with `message` in front.
    fn environment(self, message: impl fmt::Display) -> Result<T>;
}

impl<T, E> ResultExt<T> for std::result::Result<T, E>
where
    E: std::error::Error + Send + Sync + 'static,
{
    fn bad_input(self, message: impl fmt::Display) -> Result<T> {
        self.map_err(|e| Error::caused(ErrorKind::BadInput, message, e))
    }
    fn check_failed(self, message: impl fmt::Display) -> Result<T> {
        self.map_err(|e| Error::caused(ErrorKind::CheckFailed, message, e))
    }
    fn stopped(self, message: impl fmt::Display) -> Result<T> {
        self.map_err(|e| Error::caused(ErrorKind::Stopped, message, e))
    }
    fn environment(self, message: impl fmt::Display) -> Result<T> {
        self.map_err(|e| Error::caused(ErrorKind::Environment, message, e))
    }
}

/// Add context to an [`Error`] result, keeping its kind.
pub trait Context<T> {
    /// `message` in front of the error, of the same kind.
    fn context(self, message: impl fmt::Display) -> Result<T>;
    /// As [`Context::context`], with the message built only on failure.
    fn with_context<M: fmt::Display>(self, message: impl FnOnce() -> M) -> Result<T>;
}

impl<T> Context<T> for Result<T> {
    fn context(self, message: impl fmt::Display) -> Result<T> {
        self.map_err(|e| e.context(message))
    }
    fn with_context<M: fmt::Display>(self, message: impl FnOnce() -> M) -> Result<T> {
        self.map_err(|e| e.context(message()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn context_keeps_the_kind_and_the_chain_reads_outside_in() {
        let io = std::io::Error::new(std::io::ErrorKind::PermissionDenied, "denied");
        let Err(e) = Err::<(), _>(io)
            .environment("cannot write out/report.json")
            .context("the report")
        else {
            panic!("an error became a success");
        };
        assert_eq!(e.kind, ErrorKind::Environment);
        assert_eq!(e.exit_code(), 3);
        assert_eq!(
            e.chain(),
            "the report: cannot write out/report.json: denied"
        );
    }

    #[test]
    fn each_kind_has_the_documented_exit_code() {
        assert_eq!(Error::bad_input("x").exit_code(), 2);
        assert_eq!(Error::check_failed("x").exit_code(), 1);
        assert_eq!(Error::stopped("x").exit_code(), 1);
        assert_eq!(Error::environment("x").exit_code(), 3);
    }
}
