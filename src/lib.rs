//! The Robossis digital twin's pipeline as a library, in three layers that each import only
//! the ones below them:
//!
//! - [`pipeline`]: the typed stages of DESIGN §2, each a function from an input struct to an
//!   output struct: prepare (scenario to models), acquire (the X-ray views), the intensifier's
//!   correction, estimate (detection and triangulation), plan (five steps, checked), simulate
//!   (the twin), with the scenario loader and the run budgets;
//! - [`sinks`]: what the stages' outputs are written to: the rerun recording and the JSON
//!   report's parts;
//! - [`commands`]: the commands built on both (`run`, `check`, `xray`, `export`, `sweep`,
//!   `fault-sweep`, `robot info`).
//!
//! One error type ([`Error`]) whose kinds the binary maps to exit codes. `src/main.rs` and
//! `src/cli.rs` are only the command line.

pub mod commands;
pub mod error;
pub mod pipeline;
pub mod sinks;

pub use error::{Error, ErrorKind, Result};
