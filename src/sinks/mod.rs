//! Where the stages' outputs go (the stages never learn of them): the rerun recording of a run,
//! the JSON report's parts, the faults and safety part of the report and summary, and the short
//! summaries of `xray detect` and `xray locate`. `sim`,
//! `imaging` and `robot_model` know none of these.

pub mod blueprint_axes;
pub mod html;
pub mod recording;
pub mod report;
pub mod safety_report;
pub mod xray_summary;
