//! The simulation side of the twin: the fracture and anatomy (fragments and the muscles that
//! span the break), the five-step reduction planner with its pre-flight checks, and (with the
//! twin issue) the rapier physics twin.
//!
//! SI units inside (m, rad, N, N·m, s). Fragment frames have their origin on the shaft axis at
//! the fracture end and z along the shaft pointing distally (DESIGN §4).

pub mod anatomy;
pub mod budget;
pub mod checks;
pub mod control;
mod convert;
pub mod error;
pub mod fault;
pub mod femur;
pub mod fracture;
pub mod mass;
pub mod mjcf;
pub mod muscles;
pub mod outcome;
pub mod penetration;
pub mod plan;
pub mod pose;
pub mod safety;
pub mod scenario;
pub mod scenario_faults;
pub mod scenario_ranges;
pub mod series;
pub mod trajectory;
pub mod twin;

pub use anatomy::{Anatomy, AnatomySpec, FemurGeometry, Fragment, PinSpec};
pub use budget::{BudgetError, BudgetWorkspace, QuasiStaticBudget, quasi_static_budget};
pub use checks::{CheckKind, CheckOptions, CheckReport, CheckWorkspace, Violation, check_plan};
pub use error::{AnatomyError, PlanError};
pub use fault::{FaultRecord, FaultSchedule};
pub use femur::{FemurModel, FemurShape, FragmentModel};
pub use fracture::Fracture;
pub use mass::MassProperties;
pub use muscles::{Muscle, MuscleSet, MuscleSpec, MuscleState};
pub use outcome::AlignmentError;
pub use plan::{Plan, PlanInput, PlanOptions, Sample, Step, StepKind};
pub use pose::PoseRecord;
pub use safety::{SafetyEvent, SafetyLimits, SafetyRecord, Trigger};
pub use scenario_faults::{FaultEntry, FaultKindChoice, SafetySection, StopCategory};
pub use trajectory::{ActuatorTrajectory, TrajectoryError};
pub use twin::{
    PinCompliance, RunSummary, Twin, TwinError, TwinEvent, TwinModel, TwinObserver, TwinOptions,
    TwinState,
};
