//! The intensifier-correction stage (between acquisition and estimation, DESIGN §2): with a
//! distorting image intensifier, the calibration-grid shot is fitted and both views are
//! resampled onto the ideal detector plane before detection.

use imaging::calibration_grid::{GridCalibration, GridShot, calibrate};
use imaging::distortion::{Correction, correct};
use imaging::{Image16, ViewGeometry};
use serde_json::json;
use sim::scenario::DistortionCorrection;

use crate::acquisition::Acquired;
use crate::error::{Result, ResultExt};
use crate::pipeline::Prepared;

/// The stage's output: the views as detection sees them.
pub struct DetectorViews {
    /// The images (corrected, or as acquired).
    pub images: Vec<Image16>,
    /// Their geometry (a corrected view's field is the circle the correction fills).
    pub geometries: Vec<ViewGeometry>,
    /// The grid calibration, when the views were corrected.
    pub calibration: Option<GridCalibration>,
}

/// The stage: the views as acquired when the detector does not distort or the scenario leaves
/// them uncorrected; otherwise the grid shot's calibration (a refused calibration is a failed
/// check) and both views corrected with it.
pub fn detector_views(prep: &Prepared, acq: &Acquired) -> Result<DetectorViews> {
    let as_acquired = || DetectorViews {
        images: acq.images.clone(),
        geometries: acq.geometries.clone(),
        calibration: None,
    };
    let Some(intensifier) = &acq.intensifier else {
        return Ok(as_acquired());
    };
    if prep.scenario.carm.distortion_correction == DistortionCorrection::Uncorrected {
        return Ok(as_acquired());
    }
    let calibration = calibrate(&GridShot {
        image: &intensifier.grid_shot,
        geometry: &acq.geometries[0],
        plate: &intensifier.plate,
    })
    .check_failed("the calibration-grid shot")?;
    let (images, geometries) = acq
        .images
        .iter()
        .zip(&acq.geometries)
        .map(|(image, geometry)| {
            let corrected = correct(&Correction {
                image,
                geometry,
                map: &calibration.correction,
            });
            (corrected.image, corrected.geometry)
        })
        .unzip();
    Ok(DetectorViews {
        images,
        geometries,
        calibration: Some(calibration),
    })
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
        "largest_shift_px": imaging::distortion::largest_shift_px(truth, &acq.geometries[0]),
    });
    if let Some(cal) = &views.calibration {
        value["calibration"] = json!(cal);
        value["correction_against_truth"] = json!(imaging::distortion::compare_maps(
            &cal.correction,
            truth,
            &acq.geometries[0]
        ));
    }
    value
}
