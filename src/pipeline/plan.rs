//! Stage 4, plan: the five-step plan from the fragments' poses in the marker frame, its
//! pre-flight checks, and where it would put the true fragment with a perfect robot.

use nalgebra::Isometry3;
use sim::{CheckKind, CheckReport, CheckWorkspace, Plan, PlanInput};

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
    let checked = |options: &sim::PlanOptions| -> Result<(Plan, CheckReport)> {
        let plan = Plan::new(&prep.robot, &input, options).bad_input("the plan")?;
        let report = sim::check_plan(
            &prep.robot,
            &prep.anatomy,
            &plan,
            &prep.check_options,
            &mut CheckWorkspace::default(),
        );
        Ok((plan, report))
    };
    let (plan, mut report) = checked(&prep.plan_options)?;
    // Slowed where slowing helps: the muscles' damping is the part of a load the speed sets, so
    // a plan that passes a trip level only by its loads is tried at a half and a quarter of its
    // speeds. A load that comes from the pose (a stretch) stays, and the plan is refused.
    let by_load = |r: &CheckReport| {
        !r.passed()
            && r.violations
                .iter()
                .all(|v| matches!(v.check, CheckKind::BoneForce | CheckKind::ActuatorEffort))
    };
    if by_load(&report) {
        for share in SLOWER {
            let options = sim::PlanOptions {
                max_speed_m_per_s: prep.plan_options.max_speed_m_per_s * share,
                max_rate_rad_per_s: prep.plan_options.max_rate_rad_per_s * share,
                ..prep.plan_options
            };
            // A plan too long to sample is not a way out.
            let Ok((slow, mut slow_report)) = checked(&options) else {
                break;
            };
            if slow_report.passed() {
                slow_report.slowed_to = Some(share);
                return Ok((slow, slow_report));
            }
        }
        for v in &mut report.violations {
            v.message.push_str(&format!(
                " (at {:.0} % of the speeds it still does: the load comes from the pose, not the speed)",
                100.0 * SLOWER[SLOWER.len() - 1]
            ));
        }
    }
    Ok((plan, report))
}

/// The shares of the scenario's speeds a plan over a trip level is tried at.
const SLOWER: [f64; 2] = [0.5, 0.25];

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
