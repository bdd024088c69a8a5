//! DICOM input: uncompressed grayscale radiographs (16 bits allocated, any bits stored) read into
//! the transmission image of the contract, with their geometry tags; the JSON sidecar fills in
//! what DICOM does not say (the marker, which side is proximal, the field).
//!
//! Each tag and what it fills:
//! - BitsStored (0028,0101): the stored range, 0 to 2^BitsStored - 1 (the bits above are
//!   masked off); left out, BitsAllocated.
//! - RescaleSlope, RescaleIntercept (0028,1053 / 0028,1052): the modality LUT, out = slope *
//!   stored + intercept, taken as linear in the detected intensity (a "for processing" image);
//!   slope must be > 0.
//! - PhotometricInterpretation (0028,0004): MONOCHROME2, intensity rises with the value: the
//!   transmission is out / out_max; MONOCHROME1, it falls: (out_max - out) / (out_max - out_min),
//!   where out_min and out_max are the rescaled ends of the stored range. The image holds
//!   round(65535 x transmission).
//! - ImagerPixelSpacing (0018,1164): `pixel_pitch_mm` (at the detector).
//! - DistanceSourceToDetector (0018,1110): `source_to_detector_mm`.
//! - DistanceSourceToIsocenter (0018,9402): `source_to_isocenter_mm`. DistanceSourceToPatient
//!   (0018,1111) is the distance to the patient's surface, not the isocentre, and is not used.
//! - PositionerPrimaryAngle (0018,1510): the C-arm's reported angle, `reported_angle_deg`
//!   (its uncertainty from the sidecar's `reported_angle_sigma_deg`, else a mobile C-arm's
//!   degree), and the sign of the view angle, `angle_sign`.
//! - Rows, Columns: `height_px`, `width_px`.
//!
//! Compressed transfer syntaxes are refused with the command that converts them.

use std::path::Path;

use dicom_dictionary_std::tags;
use dicom_object::{DefaultDicomObject, open_file};

use crate::error::ImagingError;
use crate::geometry::sidecar::{Sidecar, sidecar_path};
use crate::geometry::view::{MarkerSize, Projection, ProximalSide, ViewGeometry};
use crate::image::transmission::Image16;

/// Whether a file looks like DICOM (the `DICM` magic after the 128-byte preamble).
pub fn is_dicom(path: &Path) -> bool {
    std::fs::read(path).is_ok_and(|bytes| bytes.len() > 132 && &bytes[128..132] == b"DICM")
}

fn number(obj: &DefaultDicomObject, tag: dicom_core::Tag) -> Option<f64> {
    obj.element(tag)
        .ok()?
        .value()
        .to_multi_float64()
        .ok()?
        .first()
        .copied()
}

fn integer(obj: &DefaultDicomObject, tag: dicom_core::Tag) -> Option<u32> {
    obj.element(tag).ok()?.value().to_int::<u32>().ok()
}

/// Read a DICOM view: the pixels as transmission and the geometry from its tags, completed by
/// the sidecar `<file>.json` where present (the DICOM tags win where both say something).
pub fn read_dicom_view(path: &Path) -> Result<(Image16, Sidecar), ImagingError> {
    let decode = |message: String| ImagingError::Decode {
        path: path.to_path_buf(),
        message,
    };
    let obj = open_file(path).map_err(|e| decode(e.to_string()))?;
    let syntax = obj
        .meta()
        .transfer_syntax()
        .trim_end_matches('\0')
        .to_string();
    const UNCOMPRESSED: [&str; 2] = ["1.2.840.10008.1.2", "1.2.840.10008.1.2.1"];
    if !UNCOMPRESSED.contains(&syntax.as_str()) {
        return Err(decode(format!(
            "transfer syntax {syntax} is compressed; only uncompressed little-endian DICOM is read (convert it with dcmdjpeg or gdcmconv --raw)"
        )));
    }
    let rows = integer(&obj, tags::ROWS).ok_or_else(|| decode("no Rows (0028,0010)".into()))?;
    let columns =
        integer(&obj, tags::COLUMNS).ok_or_else(|| decode("no Columns (0028,0011)".into()))?;
    let bits = integer(&obj, tags::BITS_ALLOCATED).unwrap_or(0);
    let stored = integer(&obj, tags::BITS_STORED).unwrap_or(bits);
    let signed = integer(&obj, tags::PIXEL_REPRESENTATION).unwrap_or(0);
    let photometric = obj
        .element(tags::PHOTOMETRIC_INTERPRETATION)
        .ok()
        .and_then(|e| e.value().to_str().ok().map(|s| s.trim().to_string()))
        .unwrap_or_default();
    if bits != 16
        || !(1..=16).contains(&stored)
        || signed != 0
        || !(photometric == "MONOCHROME2" || photometric == "MONOCHROME1")
    {
        return Err(ImagingError::Format {
            path: path.to_path_buf(),
            found: format!(
                "DICOM with {bits} bits allocated, {stored} stored, pixel representation {signed}, {photometric} (16 allocated, 1 to 16 stored, unsigned, MONOCHROME1 or MONOCHROME2 are read)"
            ),
        });
    }
    let slope = number(&obj, tags::RESCALE_SLOPE).unwrap_or(1.0);
    let intercept = number(&obj, tags::RESCALE_INTERCEPT).unwrap_or(0.0);
    let max_stored = f64::from((1u32 << stored) - 1);
    let (out_min, out_max) = (intercept, slope * max_stored + intercept);
    let monochrome1 = photometric == "MONOCHROME1";
    // MONOCHROME2 is out / out_max: its top must be a positive intensity.
    if !(slope.is_finite() && slope > 0.0 && intercept.is_finite())
        || (!monochrome1 && out_max <= 0.0)
    {
        return Err(decode(format!(
            "RescaleSlope {slope} and RescaleIntercept {intercept}: the slope must be > 0, and for MONOCHROME2 the rescaled top of the stored range must be > 0"
        )));
    }
    let bytes = obj
        .element(tags::PIXEL_DATA)
        .map_err(|_| decode("no Pixel Data (7FE0,0010)".into()))?
        .value()
        .to_bytes()
        .map_err(|e| decode(e.to_string()))?;
    let count = rows as usize * columns as usize;
    if bytes.len() < 2 * count {
        return Err(decode(format!(
            "Pixel Data holds {} bytes, {rows} x {columns} x 2 needed",
            bytes.len()
        )));
    }
    let mask = ((1u32 << stored) - 1) as u16;
    let pixels: Vec<u16> = bytes[..2 * count]
        .chunks_exact(2)
        .map(|b| {
            let out = slope * f64::from(u16::from_le_bytes([b[0], b[1]]) & mask) + intercept;
            let transmission = if monochrome1 {
                (out_max - out) / (out_max - out_min)
            } else {
                out / out_max
            };
            (65535.0 * transmission.clamp(0.0, 1.0)).round() as u16
        })
        .collect();
    let image = Image16::from_raw(columns, rows, pixels)
        .ok_or_else(|| decode("pixel buffer size".into()))?;

    let side = sidecar_path(path);
    let sidecar: Option<Sidecar> = match std::fs::read_to_string(&side) {
        Ok(text) => Some(
            serde_json::from_str(&text).map_err(|e| ImagingError::Sidecar {
                path: side.clone(),
                problem: format!("line {}, column {}: {e}", e.line(), e.column()),
            })?,
        ),
        Err(_) => None,
    };
    let base = sidecar.as_ref().map(|s| s.geometry.clone());
    let need = |what: &str| ImagingError::Sidecar {
        path: side.clone(),
        problem: format!("the DICOM file does not give the {what}; a sidecar must"),
    };
    let pitch = number(&obj, tags::IMAGER_PIXEL_SPACING)
        .or(base.as_ref().map(|g| g.pixel_pitch_mm))
        .ok_or_else(|| need("pixel pitch"))?;
    let sid = number(&obj, tags::DISTANCE_SOURCE_TO_DETECTOR)
        .or(base.as_ref().map(|g| g.source_to_detector_mm))
        .ok_or_else(|| need("source-to-detector distance"))?;
    let sod = number(&obj, tags::DISTANCE_SOURCE_TO_ISOCENTER)
        .or(base.as_ref().map(|g| g.source_to_isocenter_mm))
        .ok_or_else(|| need("source-to-isocentre distance"))?;
    let primary_angle = number(&obj, tags::POSITIONER_PRIMARY_ANGLE);
    let angle_sign = match primary_angle {
        Some(a) if a < 0.0 => -1,
        Some(_) => 1,
        None => base
            .as_ref()
            .map(|g| g.angle_sign)
            .ok_or_else(|| need("angle sign"))?,
    };
    let marker: MarkerSize = base
        .as_ref()
        .map(|g| g.marker)
        .ok_or_else(|| need("marker size"))?;
    let geometry = ViewGeometry {
        projection: base
            .as_ref()
            .map_or(Projection::Perspective, |g| g.projection),
        source_to_detector_mm: sid,
        source_to_isocenter_mm: sod,
        pixel_pitch_mm: pitch,
        width_px: columns,
        height_px: rows,
        principal_point_px: base
            .as_ref()
            .map_or([0.5 * f64::from(columns), 0.5 * f64::from(rows)], |g| {
                g.principal_point_px
            }),
        field_of_view_diameter_mm: base.as_ref().and_then(|g| g.field_of_view_diameter_mm),
        angle_sign,
        reported_angle_deg: primary_angle.or(base.as_ref().and_then(|g| g.reported_angle_deg)),
        reported_angle_sigma_deg: base.as_ref().and_then(|g| g.reported_angle_sigma_deg),
        marker,
        proximal_side: base.as_ref().map_or(ProximalSide::Top, |g| g.proximal_side),
        intensity: "transmission".into(),
        pixel_center_convention: "i+0.5".into(),
    };
    geometry
        .validate()
        .map_err(|(field, problem)| ImagingError::Sidecar {
            path: path.to_path_buf(),
            problem: format!("{field}: {problem}"),
        })?;
    Ok((
        image,
        Sidecar {
            geometry,
            truth: sidecar.and_then(|s| s.truth),
        },
    ))
}
