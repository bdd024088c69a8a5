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
    let (mut plan, mut report) = checked(&prep.plan_options)?;
    // The distraction bounded by the pull: the muscles' pull grows with the stretch, so a plan
    // whose distraction passes the monitor's bone-force trip level keeps the faces less far
    // apart, as far as the trip level allows, down to the least clearance that the estimate's
    // accepted error could take up.
    let pulls_too_hard =
        |r: &CheckReport| r.violations.iter().any(|v| v.check == CheckKind::BoneForce);
    if pulls_too_hard(&report) {
        let sought = prep.plan_options.distraction_margin_m;
        let least = least_clearance_m(prep);
        let at = |margin: f64| {
            checked(&sim::PlanOptions {
                distraction_margin_m: margin,
                ..prep.plan_options
            })
        };
        let (least_plan, least_report) = at(least.min(sought))?;
        if least < sought && !pulls_too_hard(&least_report) {
            // The peak pull grows with the clearance: bisect for the largest that passes.
            let (mut passing, mut failing) = ((least, least_plan, least_report), sought);
            for _ in 0..CLEARANCE_BISECTIONS {
                let middle = 0.5 * (passing.0 + failing);
                let (p, r) = at(middle)?;
                if pulls_too_hard(&r) {
                    failing = middle;
                } else {
                    passing = (middle, p, r);
                }
            }
            let (kept, p, mut r) = passing;
            r.clearance_shortened_to_m = Some(kept);
            (plan, report) = (p, r);
        } else {
            // The whole plan's peak (the checks stop at the first violation).
            let pull = sim::check_plan(
                &prep.robot,
                &prep.anatomy,
                &least_plan,
                &sim::CheckOptions {
                    all_violations: true,
                    ..prep.check_options
                },
                &mut CheckWorkspace::default(),
            )
            .peak_pin_pull_n;
            for v in &mut report.violations {
                if v.check == CheckKind::BoneForce {
                    v.message.push_str(&format!(
                        " (with the faces kept only {:.2} mm apart, the least that the tolerance's pose \
                         error could take up, its peak is {pull:.1} N: deeper muscle relaxation, \
                         or a higher bone_force_n where the bone can bear it, would let it pass)",
                        least * 1e3
                    ));
                }
            }
        }
    }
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
                max_speed_m_per_s: plan.options.max_speed_m_per_s * share,
                max_rate_rad_per_s: plan.options.max_rate_rad_per_s * share,
                ..plan.options
            };
            // A plan too long to sample is not a way out.
            let Ok((slow, mut slow_report)) = checked(&options) else {
                break;
            };
            if slow_report.passed() {
                slow_report.slowed_to = Some(share);
                slow_report.clearance_shortened_to_m = report.clearance_shortened_to_m;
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

/// Halvings of the clearance's bracket: from 10 mm down to 10 mm / 2^10, about 10 um.
const CLEARANCE_BISECTIONS: usize = 10;

/// The least clearance between the fracture faces that the distraction may keep, m: how far a
/// face point can be off where the estimated poses are off by the alignment tolerance (the
/// imaging refuses estimates whose uncertainty would carry the alignment past it). The length
/// tolerance moves every point along the axis; the angulation tolerance tilts the face about
/// its centre, moving its rim by the extent times the tangent; the rotation tolerance turns an
/// oblique face about the axis, moving its rim by its reach times the angle.
pub fn least_clearance_m(prep: &Prepared) -> f64 {
    let t = &prep.scenario.tolerance;
    let faces = &prep.plan_options.faces;
    t.length_mm * 1e-3
        + faces.radius_m * t.angulation_deg.to_radians().tan()
        + faces.reach_m() * t.rotation_deg.to_radians()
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
