//! The intensifier-correction stage (between acquisition and estimation, DESIGN §2): with a
//! distorting image intensifier, the calibration-grid shot is fitted and both views are
//! resampled onto the ideal detector plane before detection.

use imaging::calibrate::{Correction, correct};
use imaging::calibrate::{GridCalibration, GridShot, calibrate};
use imaging::{Image16, ViewGeometry};
use sim::scenario::DistortionCorrection;

use crate::error::{Result, ResultExt};
use crate::pipeline::acquire::Acquired;
use crate::pipeline::prepare::Prepared;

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
