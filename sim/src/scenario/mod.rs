//! Scenario files as types: every section with units in its field names, every field
//! defaulted, unknown fields refused, every number's range in one table ([`ranges`]). A
//! scenario composes the stages' own settings (the faults and the safety section are the
//! twin's, [`crate::twin::spec`]) and turns into the SI models of the pipeline. Parsing (TOML)
//! and error reporting live in the root crate.

pub mod femur_section;
pub mod imaging_section;
pub mod ranges;
pub mod sections;

pub use crate::twin::spec::{
    ActuatorChoice, FaultEntry, FaultKindChoice, PushTarget, SafetySection, StopCategory,
};
pub use femur_section::*;
pub use imaging_section::*;
pub use ranges::RANGES;
pub use sections::*;
