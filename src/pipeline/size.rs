//! Stage 3b, size: with `femur.size_from = "views"`, the scenario's femur taken as a template
//! and scaled to the views. The measure is the shaft's half-width as detection reads it in each
//! view (`Centreline::half_width_px`), over the same measure on renders of the template at the
//! estimated poses in the same views: a ratio of like with like, so the half-maximum reading's
//! own bias (cortex, canal, blur) cancels. The femur is rescaled, the models prepared again,
//! and the fragments estimated again with the scaled femur (the registration matches the
//! fragments' size to the views; a template of the wrong size pulls its depth), until the
//! views agree with the femur within the ratios' 95 % interval.

use nalgebra::Point3;
use serde::Serialize;
use sim::scenario::{FemurSize, Scenario};

use crate::error::{Error, Result};
use crate::pipeline::acquire::{Acquired, phantom_at, render_options};
use crate::pipeline::estimate::{Estimated, estimate};
use crate::pipeline::prepare::{Prepared, prepare, true_poses};

/// At most this many passes of measure, rescale and estimate: each pass's ratio is the last
/// one's error in the scale, shrunk by the registration's re-estimate (a second pass is
/// normally within the spread; the third is a margin).
const MAX_PASSES: usize = 3;

/// Student's t at 97.5 % with three degrees of freedom: the two-sided 95 % interval of the
/// mean of four ratios in their standard errors.
const T_95_THREE_DOF: f64 = 3.182;

/// How the views sized the femur.
#[derive(Debug, Clone, Serialize)]
pub struct Sizing {
    /// The template's femur length as the scenario gave it, mm.
    pub template_length_mm: f64,
    /// The scale the views show: the sized femur over the template.
    pub scale: f64,
    /// The scale's standard uncertainty: the last pass's four ratios' standard error, times the
    /// scale.
    pub scale_sigma: f64,
    /// The sized femur's length, mm.
    pub length_mm: f64,
    /// The last pass's ratios, per view (proximal, distal): the shaft's half-width in the view
    /// over the sized femur's rendered at the estimated poses.
    pub ratios: [[f64; 2]; 2],
    /// The passes of measure, rescale and estimate made.
    pub passes: usize,
    /// Whether the last pass's ratios' 95 % interval held 1 (else the passes ran out).
    pub converged: bool,
}

/// Stage 3b's output: the models, the acquisition's truth and the estimate, all of the sized
/// femur (unchanged with `femur.size_from = "scenario"`).
pub struct Sized {
    /// The models of the sized femur.
    pub prep: Prepared,
    /// The views, with the twin's truth (the fragments' true poses) of the sized femur.
    pub acq: Acquired,
    /// The estimate made with the sized femur.
    pub est: Estimated,
    /// How the views sized the femur (`None` with `femur.size_from = "scenario"`).
    pub sizing: Option<Sizing>,
}

/// The ratios of one pass: per view (proximal, distal), the half-width in the views over the
/// half-width in renders of `prep`'s femur at `est`'s poses.
fn ratios(prep: &Prepared, est: &Estimated) -> Result<[[f64; 2]; 2]> {
    let phantom = phantom_at(
        &prep.scenario,
        &prep.anatomy,
        (&est.marker_from_proximal, &est.marker_from_distal),
    );
    let scene = phantom.scene();
    let c = &prep.scenario.carm;
    let renders: Vec<imaging::Image16> = (0..2)
        .map(|k| {
            imaging::render(
                &scene,
                &est.views.geometries[k],
                &est.detections[k].marker.pose,
                &render_options(c, k),
            )
        })
        .collect();
    let options = imaging::DetectOptions {
        axis_fit_length_mm: prep.scenario.femur.axis_fit_length_mm,
        ..imaging::DetectOptions::default()
    };
    let origin = |pose: &nalgebra::Isometry3<f64>| Point3::from(pose.translation.vector);
    let found = imaging::detect::both_views::detect_both_expecting(
        [
            (&renders[0], &est.views.geometries[0]),
            (&renders[1], &est.views.geometries[1]),
        ],
        &options,
        Some([
            origin(&est.marker_from_proximal),
            origin(&est.marker_from_distal),
        ]),
    );
    let mut out = [[f64::NAN; 2]; 2];
    for (k, template) in found.into_iter().enumerate() {
        let template = template.map_err(|e| {
            Error::check_failed(format!(
                "femur.size_from = \"views\": the femur rendered at the estimated poses in view {} \
                 could not be measured ({e}): size the femur in the scenario (femur.size_from = \
                 \"scenario\", femur.length_mm)",
                k + 1
            ))
        })?;
        let seen = &est.detections[k];
        out[k] = [
            seen.proximal.half_width_px / template.proximal.half_width_px,
            seen.distal.half_width_px / template.distal.half_width_px,
        ];
    }
    Ok(out)
}

/// The mean of the four ratios and its standard error.
fn mean_and_error(ratios: &[[f64; 2]; 2]) -> (f64, f64) {
    let all: Vec<f64> = ratios.iter().flatten().copied().collect();
    let n = all.len() as f64;
    let mean = all.iter().sum::<f64>() / n;
    let variance = all.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (variance / n).sqrt())
}

/// `scenario` with its femur scaled by `scale` (its length and both diameters; the pins, the
/// coin and the thigh are the patient's and stay), its ranges checked.
fn scaled(scenario: &Scenario, scale: f64) -> Result<Scenario> {
    let mut out = scenario.clone();
    let f = &mut out.femur;
    f.length_mm *= scale;
    f.shaft_diameter_mm *= scale;
    f.canal_diameter_mm *= scale;
    if let Some(e) = out.out_of_range() {
        return Err(Error::bad_input(format!(
            "femur.size_from = \"views\": the views show the femur at {scale:.3} times the \
             scenario's, which puts {e}: check the views' pixel pitch and the coin's size \
             (marker.diameter_mm), or size the femur in the scenario (femur.size_from = \
             \"scenario\")"
        )));
    }
    Ok(out)
}

/// Stage 3b: size the femur to the views when the scenario asks (`femur.size_from = "views"`),
/// else hand the stages' outputs on as they are.
pub fn size(prep: Prepared, mut acq: Acquired, est: Estimated) -> Result<Sized> {
    if prep.scenario.femur.size_from == FemurSize::Scenario {
        return Ok(Sized {
            prep,
            acq,
            est,
            sizing: None,
        });
    }
    let template = prep.scenario.clone();
    let dir = prep.scenario_dir.clone();
    let (mut prep, mut est) = (prep, est);
    let mut scale = 1.0;
    let mut sizing = None;
    for pass in 1..=MAX_PASSES {
        let r = ratios(&prep, &est)?;
        let (mean, error) = mean_and_error(&r);
        if !(mean.is_finite() && mean > 0.0) {
            return Err(Error::check_failed(format!(
                "femur.size_from = \"views\": the shaft's widths gave no scale (ratios {r:?}): \
                 size the femur in the scenario (femur.size_from = \"scenario\")"
            )));
        }
        // Within the ratios' 95 % interval of 1: the views do not tell the femur from the one
        // sized.
        let converged = (mean - 1.0).abs() <= T_95_THREE_DOF * error;
        scale *= mean;
        prep = prepare(scaled(&template, scale)?, dir.as_deref())?;
        (acq.marker_from_proximal, acq.marker_from_distal) = true_poses(&prep);
        if !converged {
            est = estimate(&prep, &acq)?;
        }
        if converged || pass == MAX_PASSES {
            sizing = Some(Sizing {
                template_length_mm: template.femur.length_mm,
                scale,
                scale_sigma: error * scale,
                length_mm: prep.scenario.femur.length_mm,
                ratios: r,
                passes: pass,
                converged,
            });
            break;
        }
    }
    Ok(Sized {
        prep,
        acq,
        est,
        sizing,
    })
}

/// Stages 3 and 3b: estimate, then size the femur to the views when the scenario asks.
pub fn estimate_sized(prep: Prepared, acq: Acquired) -> Result<Sized> {
    let est = estimate(&prep, &acq)?;
    size(prep, acq, est)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_scale_is_the_ratios_mean_with_its_standard_error_by_hand() {
        // Mean 2.5; deviations ±1.5 and ±0.5, so a sample variance of 5/3 and a standard
        // error of sqrt(5/12).
        let (mean, error) = mean_and_error(&[[1.0, 2.0], [3.0, 4.0]]);
        assert_eq!(mean, 2.5);
        assert!((error - (5.0_f64 / 12.0).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn a_scale_that_puts_the_femur_out_of_its_range_is_bad_input_naming_the_field() {
        let scenario = Scenario::default();
        let ok = scaled(&scenario, 1.1).unwrap();
        assert!((ok.femur.length_mm - 1.1 * scenario.femur.length_mm).abs() < 1e-9);
        assert!((ok.femur.canal_diameter_mm - 1.1 * scenario.femur.canal_diameter_mm).abs() < 1e-9);
        assert_eq!(ok.pins, scenario.pins);
        let e = scaled(&scenario, 2.0).unwrap_err();
        assert_eq!(e.kind, crate::error::ErrorKind::BadInput);
        let text = e.to_string();
        assert!(
            text.contains("femur.length_mm") && text.contains("2.000 times"),
            "{text}"
        );
    }
}
