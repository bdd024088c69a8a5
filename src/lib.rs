//! The Robossis digital twin's pipeline as a library: the typed stages of DESIGN §2
//! (`pipeline`, `acquisition`), the commands built on them (`run`, `xray`, `export`, `sweep`),
//! the sinks (the rerun recording, the report), and the one error type whose kinds the binary
//! maps to exit codes. `src/main.rs` is only the command line.

pub mod acquisition;
pub mod budget;
pub mod error;
pub mod export;
pub mod fault_sweep;
pub mod intensifier;
pub mod pipeline;
pub mod recording;
pub mod robot_info;
pub mod run;
pub mod safety_report;
pub mod scenario_file;
pub mod sweep;
pub mod xray;

pub use error::{Error, ErrorKind, Result};
