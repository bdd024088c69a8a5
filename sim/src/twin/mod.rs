//! The physics twin (DESIGN §9): takes the robot, the anatomy and a plan's actuator trajectory,
//! gives the run's states, events and summary. The Robossis robot holds the distal fragment
//! under muscle load in rapier3d-f64 and is driven along the trajectory with a fixed step, every
//! force read back each step, divergence stopped with a diagnosis.
//!
//! It is a small Drake diagram: the plant ([`plant`], the rapier world under a
//! [`PlantInput`](input::PlantInput)), the controller ([`control`]), the faults between them
//! ([`fault`], compiled from the scenario's [`spec`]) the safety monitor ([`safety`]) and the sensors it reads ([`sensors`]).
//! The controller and the monitor see only [`Sensed`](control::Sensed) readings and the robot's
//! model, never the [`TwinModel`] they run in. Model and state are split as in MuJoCo: a
//! [`TwinModel`] is built once and shared; each [`Twin`] owns its rapier world and per-step
//! [`TwinState`], so runs can go in parallel.

pub mod brakes;
pub(crate) mod build;
pub mod control;
mod convert;
pub mod error;
pub mod events;
pub mod fault;
pub mod input;
pub mod model;
pub mod pins;
pub(crate) mod plant;
pub(crate) mod reduced;
pub mod safety;
pub mod sensors;
pub mod series;
pub mod spec;
pub mod state;
pub mod stepper;

pub use brakes::Brakes;
pub use error::TwinError;
pub use events::{EventLevel, TwinEvent};
pub use fault::{Fault, FaultEffect, FaultRecord, FaultSchedule};
pub use model::{ArmFormulation, PinCompliance, TwinModel, TwinOptions};
pub use safety::{SafetyEvent, SafetyLimits, SafetyRecord, Trigger};
pub use sensors::{LoadPrediction, SensorModel, SensorsSection};
pub use series::{trajectory_csv, twin_header, twin_row};
pub use spec::{
    ActuatorChoice, FaultEntry, FaultKindChoice, PushTarget, SafetySection, StopCategory,
};
pub use state::{BoneLoadParts, RunSummary, TwinObserver, TwinState};
pub use stepper::Twin;
