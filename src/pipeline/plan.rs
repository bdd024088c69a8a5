//! Stage 4, plan: the five-step plan from the fragments' poses in the marker frame, its
//! pre-flight checks, and where it would put the true fragment with a perfect robot.

use nalgebra::Isometry3;
use sim::{CheckReport, CheckWorkspace, Plan, PlanInput};

use crate::error::{Result, ResultExt};
use crate::pipeline::prepare::Prepared;

/// Stage 4: the plan from fragment poses in the marker frame, and its checks.
pub fn plan(
    prep: &Prepared,
    marker_from_proximal: &Isometry3<f64>,
    marker_from_distal: &Isometry3<f64>,
) -> Result<(Plan, CheckReport)> {
    plan_from(
        prep,
        &prep.robot.base_from_ring_home,
        marker_from_proximal,
        marker_from_distal,
    )
}

/// The plan from the ring's pose as the robot believes it (`base_from_ring_start`, where its
/// encoders say it is), and its checks.
pub fn plan_from(
    prep: &Prepared,
    base_from_ring_start: &Isometry3<f64>,
    marker_from_proximal: &Isometry3<f64>,
    marker_from_distal: &Isometry3<f64>,
) -> Result<(Plan, CheckReport)> {
    let input = PlanInput {
        marker_from_proximal: *marker_from_proximal,
        marker_from_distal: *marker_from_distal,
        base_from_marker: prep.base_from_marker,
        base_from_ring_start: *base_from_ring_start,
        proximal_from_distal_target: prep.proximal_from_distal_target,
    };
    let plan = Plan::new(&prep.robot, &input, &prep.plan_options).bad_input("the plan")?;
    let report = sim::check_plan(
        &prep.robot,
        &prep.anatomy,
        &plan,
        &prep.check_options,
        &mut CheckWorkspace::default(),
    );
    Ok((plan, report))
}

/// Where the plan would put the true distal fragment (in the true proximal frame) if the
/// robot tracked it exactly: its last ring pose carrying the fragment as it is held.
pub fn planned_end(prep: &Prepared, plan: &Plan) -> Isometry3<f64> {
    let a = &prep.anatomy;
    let ring_from_distal = prep.robot.base_from_ring_home.inverse()
        * a.base_from_proximal
        * a.proximal_from_distal_start;
    let ring = plan
        .samples
        .last()
        .map_or(prep.robot.base_from_ring_home, |s| s.base_from_ring);
    a.base_from_proximal.inverse() * ring * ring_from_distal
}
