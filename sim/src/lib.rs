//! The simulation side of the twin, in stages that each import only the ones below them:
//!
//! - [`anatomy`]: the femur (mesh or cylinder) and its anatomical frames, the fracture and its
//!   fragments with their mass properties, the thigh muscles that span the break, the pins,
//!   the alignment error of a reduction;
//! - [`plan`]: the five-step reduction planner, its actuator trajectory, its pre-flight checks
//!   and the quasi-static force budget;
//! - [`twin`]: the rapier physics twin as a small Drake diagram: the plant, the controller, the
//!   faults between them and the safety monitor, with the twin's model (shared, immutable) and
//!   state (per step) apart;
//! - [`scenario`]: the scenario file's types and their checked ranges, composing every stage's
//!   settings;
//! - [`export`]: the twin's model as MuJoCo MJCF, for the independent cross-check.
//!
//! SI units inside (m, rad, N, N·m, s). Fragment frames have their origin on the shaft axis at
//! the fracture end and z along the shaft pointing distally (DESIGN §4).

pub mod anatomy;
pub mod error;
pub mod export;
pub mod plan;
pub mod scenario;
pub mod twin;

pub use anatomy::{
    AlignmentError, Anatomy, AnatomySpec, FemurGeometry, FemurModel, FemurShape, Fracture,
    Fragment, FragmentModel, MassProperties, Muscle, MuscleSet, MuscleSpec, MuscleState, PinSpec,
};
pub use error::{AnatomyError, PlanError};
pub use plan::{
    ActuatorTrajectory, BudgetError, BudgetWorkspace, CheckKind, CheckOptions, CheckReport,
    CheckWorkspace, Faces, Plan, PlanInput, PlanOptions, PoseRecord, QuasiStaticBudget, Sample,
    Step, StepKind, TrajectoryError, Violation, check_plan, quasi_static_budget,
};
pub use twin::{
    ArmFormulation, FaultEntry, FaultKindChoice, FaultRecord, FaultSchedule, LoadPrediction,
    PinCompliance, RunSummary, SafetyEvent, SafetyLimits, SafetyRecord, SafetySection, SensorModel,
    SensorsSection, StopCategory, Trigger, Twin, TwinError, TwinEvent, TwinModel, TwinObserver,
    TwinOptions, TwinState,
};
