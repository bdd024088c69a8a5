//! The JSON report's parts built from the stages' outputs: the alignment error in report
//! units, the imaging against the truth with the propagated uncertainty, the intensifier's fit,
//! the plan's checks.

use imaging::Triangulation;
use serde_json::json;
use sim::AlignmentError;

use crate::pipeline::acquire::Acquired;
use crate::pipeline::estimate::{Estimated, axis_errors};
use crate::pipeline::intensifier::DetectorViews;
use crate::pipeline::prepare::Prepared;

/// Alignment error in report units.
pub fn error_json(e: &AlignmentError) -> serde_json::Value {
    json!({
        "translation_mm": e.translation_m * 1e3,
        "angulation_deg": e.angulation_rad.to_degrees(),
        "rotation_deg": e.rotation_rad.to_degrees(),
        "length_mm": e.length_m * 1e3,
    })
}

/// Imaging estimates against the truth.
pub fn imaging_json(acq: &Acquired, est: &Estimated, prep: &Prepared) -> serde_json::Value {
    let views: Vec<_> = est
        .detections
        .iter()
        .zip(&prep.scenario.carm.view_angles_deg)
        .map(|(d, truth)| json!({ "theta_deg": d.marker.theta_deg, "theta_paper_deg": d.marker.theta_paper_deg, "theta_true_deg": truth }))
        .collect();
    let [proximal, distal] =
        axis_errors(acq, est).map(|(deg, mm)| json!({ "direction_deg": deg, "point_mm": mm }));
    json!({
        "method": prep.scenario.imaging.method,
        "triangulation": est.triangulation.method,
        "registration": est.registration,
        "views": views,
        "proximal_axis_error": proximal,
        "distal_axis_error": distal,
        "axis_uncertainty": uncertainty_json(
            [
                (&est.views.geometries[0], &est.detections[0]),
                (&est.views.geometries[1], &est.detections[1]),
            ],
            &est.triangulation,
        ),
        "alignment_uncertainty": est.alignment_uncertainty,
        "intensifier": intensifier_json(prep, acq, &est.views),
        "rotation_from": prep.scenario.plan.rotation_from,
        "shaft_half_width_px": est.detections.iter().map(|d| [d.proximal.half_width_px, d.distal.half_width_px]).collect::<Vec<_>>(),
    })
}

/// The axes' standard uncertainties propagated from the fits' residuals, or why they could not
/// be (JSON `{"refused": reason}`).
pub fn uncertainty_json(
    views: [(&imaging::ViewGeometry, &imaging::Detection); 2],
    triangulation: &Triangulation,
) -> serde_json::Value {
    match imaging::locate::propagate(views, triangulation.method, triangulation) {
        Ok(u) => json!(u),
        Err(e) => json!({ "refused": e.to_string() }),
    }
}

/// The intensifier's part of the run report: what was done and, for a correction, the grid
/// fit's figures and how its correction differs from the true distortion's.
pub fn intensifier_json(
    prep: &Prepared,
    acq: &Acquired,
    views: &DetectorViews,
) -> serde_json::Value {
    let Some(intensifier) = &acq.intensifier else {
        return json!({ "distortion": "none" });
    };
    let truth = &intensifier.truth;
    let mut value = json!({
        "distortion": truth,
        "correction": prep.scenario.carm.distortion_correction,
        "largest_shift_px": imaging::render::largest_shift_px(truth, &acq.geometries[0]),
    });
    if let Some(cal) = &views.calibration {
        value["calibration"] = json!(cal);
        value["correction_against_truth"] = json!(imaging::render::compare_maps(
            &cal.correction,
            truth,
            &acq.geometries[0]
        ));
    }
    value
}

/// The plan's pre-flight checks in report form: passed, the samples checked, the violations.
pub fn checks_json(report: &sim::CheckReport) -> serde_json::Value {
    json!({ "passed": report.passed(), "samples_checked": report.samples_checked, "peak_pin_pull_n": report.peak_pin_pull_n, "peak_pin_pull_off_n": report.peak_pin_pull_off_n, "slowed_to": report.slowed_to, "clearance_shortened_to_mm": report.clearance_shortened_to_m.map(|m| m * 1e3), "violations": report.violations })
}

/// One line of the run summary: each alignment component's 95 % bound from the images'
/// uncertainty against its tolerance, and what dominates the tightest.
pub fn consequence_line(u: &crate::pipeline::consequence::AlignmentUncertainty) -> String {
    if let Some(why) = &u.unbounded {
        return format!("alignment from the images' uncertainty: not bounded ({why})");
    }
    let parts: Vec<String> = u
        .components
        .iter()
        .map(|c| {
            format!(
                "{} {:.2} / {} {}",
                c.component, c.bound_95, c.tolerance, c.unit
            )
        })
        .collect();
    let led = u
        .tightest()
        .and_then(|c| c.dominant.as_ref().map(|d| (c.component, d)))
        .map(|(name, d)| {
            format!(
                "; {:.0} % of the {name}'s comes from the {} in view {}",
                100.0 * d.share,
                d.name,
                d.view,
            )
        })
        .unwrap_or_default();
    format!(
        "alignment from the images' uncertainty (95 % bound / tolerance): {}{led}",
        parts.join(", ")
    )
}
