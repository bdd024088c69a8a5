//! The planning stage: takes the fragments' estimated poses and the anatomy, gives the five-step
//! [`Plan`] (distract, angulate, rotate, translate, approach) as ring poses and the actuators'
//! trajectory, checks it before it runs (reach, ratings, speeds, collisions, the fragments'
//! penetration), and sizes its forces quasi-statically.

pub mod budget;
pub mod checks;
pub mod clearance;
pub mod planner;
pub mod pose;
pub mod trajectory;

pub use budget::{BudgetError, BudgetWorkspace, QuasiStaticBudget, quasi_static_budget};
pub use checks::{
    CheckKind, CheckOptions, CheckReport, CheckWorkspace, Violation, check_plan, ring_load_at,
};
pub use clearance::Faces;
pub use planner::{Plan, PlanInput, PlanOptions, Sample, Step, StepKind};
pub use pose::PoseRecord;
pub use trajectory::{ActuatorTrajectory, TrajectoryError};
