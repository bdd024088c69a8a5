//! The pipeline's stages (DESIGN §2), in order, each a function from its input to its output:
//!
//! | stage | function | in | out |
//! |---|---|---|---|
//! | prepare | [`prepare()`] | `Scenario` | [`Prepared`]: robot, anatomy, options |
//! | acquire | [`acquire()`] | `&Prepared` | [`Acquired`]: two views and their geometry (+ a grid shot) |
//! | intensifier | [`detector_views`] | `&Prepared`, `&Acquired` | [`DetectorViews`]: corrected views |
//! | estimate | [`estimate()`] | `&Prepared`, `&Acquired` | [`Estimated`]: detections, axes, fragment poses |
//! | size | [`size()`] | `Prepared`, `Acquired`, `Estimated` | [`Sized`]: the three again, of the femur scaled to the views (`femur.size_from = "views"`) |
//! | plan | [`plan()`] | `&Prepared`, fragment poses | `Plan` and its `CheckReport` |
//! | simulate | [`simulate()`] | `&Prepared`, `&Plan` | [`Simulated`]: end, peaks, summary |
//! | check | [`check()`] | `&Prepared`, `&Simulated` | [`Checked`]: check shots, corrections, end |
//!
//! Below them: the scenario loader ([`scenario_file`]) and the run budgets ([`budget`]).

pub mod acquire;
pub mod budget;
pub mod check;
pub mod consequence;
pub mod estimate;
pub mod intensifier;
pub mod plan;
pub mod prepare;
pub mod register;
pub mod scenario_file;
pub mod simulate;
pub mod size;
pub mod timings;

pub use acquire::{Acquired, acquire};
pub use check::{CheckShot, Checked, check};
pub use estimate::{Estimated, axis_errors, estimate};
pub use intensifier::{DetectorViews, detector_views};
pub use plan::{plan, planned_end};
pub use prepare::{Prepared, prepare, true_poses};
pub use simulate::{
    Ended, Peaks, Simulated, estimate_simulations, simulate, supervision, within_tolerance,
};
pub use size::{Sized, Sizing, estimate_sized, size};
pub use timings::Timings;
