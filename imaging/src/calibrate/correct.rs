//! The correction of a view for its intensifier's distortion: each ideal pixel read where the
//! calibration's map sees it, into a view whose field is the largest circle it fills.

use crate::geometry::view::ViewGeometry;
use crate::image::transmission::Image16;
use crate::render::distortion::{DetectorMap, bilinear};

/// Stage input: an observed view and the map found for its intensifier.
pub struct Correction<'a> {
    /// The image as the intensifier gave it.
    pub image: &'a Image16,
    /// Its sidecar geometry (the pinhole model of the ideal plane).
    pub geometry: &'a ViewGeometry,
    /// The intensifier's map (from a calibration grid).
    pub map: &'a dyn DetectorMap,
}

/// Stage output: the image on the ideal detector plane.
pub struct Corrected {
    /// Each pixel where the distortion had sent it (bilinear), 0 outside the field.
    pub image: Image16,
    /// The geometry, its circular field shrunk to the largest circle about the principal point
    /// that the corrected image fills.
    pub geometry: ViewGeometry,
}

/// The correction: resample an observed view onto the ideal detector plane, so that detection
/// and triangulation see the pinhole geometry the sidecar states.
pub fn correct(input: &Correction<'_>) -> Corrected {
    use rayon::prelude::*;
    let Correction {
        image,
        geometry,
        map,
    } = *input;
    let (w, h) = (image.width() as usize, image.height() as usize);
    let seen: Vec<f64> = image.as_raw().iter().map(|&v| f64::from(v)).collect();
    // The field the corrected image fills: the seen field's edge brought back to the ideal
    // plane, its nearest point to the principal point, less the one pixel bilinear reaches.
    let mut corrected_geometry = geometry.clone();
    if geometry.field_of_view_diameter_mm.is_some() {
        let r_seen = geometry.field_radius_px();
        let [pu, pv] = geometry.principal_point_px;
        let nearest = (0..720)
            .map(|k| {
                let a = std::f64::consts::TAU * f64::from(k) / 720.0;
                let p = map.ideal_from_seen([pu + r_seen * a.cos(), pv + r_seen * a.sin()]);
                (p[0] - pu).hypot(p[1] - pv)
            })
            .fold(f64::INFINITY, f64::min);
        corrected_geometry.field_of_view_diameter_mm =
            Some(2.0 * (nearest - 1.0).max(1.0) * geometry.pixel_pitch_mm);
    }
    let mut pixels = vec![0u16; w * h];
    pixels.par_chunks_mut(w).enumerate().for_each(|(j, row)| {
        for (i, o) in row.iter_mut().enumerate() {
            let (x, y) = (i as f64 + 0.5, j as f64 + 0.5);
            if !crate::image::transmission::in_field(&corrected_geometry, x, y) {
                continue;
            }
            let q = map.seen_from_ideal([x, y]);
            if let Some(v) = bilinear(&seen, w, h, q[0], q[1]) {
                *o = v.round().clamp(0.0, 65535.0) as u16;
            }
        }
    });
    let image = Image16::from_raw(w as u32, h as u32, pixels)
        .unwrap_or_else(|| Image16::new(w as u32, h as u32));
    Corrected {
        image,
        geometry: corrected_geometry,
    }
}
