//! Images for people: the radiograph in the clinical convention (bone bright), and an overlay of
//! it with the field mask, the coin's outline and
//! fitted ellipse, both centrelines with their fracture ends, and the pins (in their fragment's
//! colour, a circle at the free end) drawn on it.

use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_cross_mut, draw_hollow_circle_mut, draw_line_segment_mut};

use crate::detect::centreline::Centreline;
use crate::detect::chain::{Detection, Survey};
use crate::detect::pins::Holder;
use crate::image::transmission::Image16;

/// A radiograph in the clinical convention, bone bright: the log attenuation `-ln(I / I0)`
/// windowed between its 1st and 99th percentiles over the exposed pixels, as 8 bits; mirrored
/// left to right if asked. (The files keep the transmission values of the contract.)
pub fn clinical_view(image: &Image16, mirrored: bool) -> Vec<u8> {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let attenuation: Vec<Option<f64>> = image
        .as_raw()
        .iter()
        .map(|&p| (p > 0).then(|| -(f64::from(p) / 65535.0).ln()))
        .collect();
    let mut exposed: Vec<f64> = attenuation.iter().flatten().copied().collect();
    exposed.sort_by(f64::total_cmp);
    let at = |q: f64| {
        exposed
            .get(((exposed.len().saturating_sub(1)) as f64 * q) as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let (lo, hi) = (at(0.01), at(0.99));
    let span = (hi - lo).max(1e-9);
    let mut out = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let source = if mirrored { w - 1 - x } else { x };
            out[y * w + x] = attenuation[y * w + source]
                .map_or(0, |a| (255.0 * ((a - lo) / span).clamp(0.0, 1.0)) as u8);
        }
    }
    out
}

/// The radiograph in the clinical convention (bone bright, [`clinical_view`]) with the
/// detection drawn on it.
pub fn overlay(image: &Image16, detection: &Detection) -> RgbImage {
    overlay_found(
        image,
        &detection.field,
        Some(&detection.marker),
        &[
            (&detection.proximal, Holder::Proximal),
            (&detection.distal, Holder::Distal),
        ],
        &detection.pins,
    )
}

/// The radiograph with whatever a survey found drawn on it: the field, the coin if found, the
/// centrelines and pins if found (both fragments, or the one alone in the field).
pub fn overlay_survey(image: &Image16, survey: &Survey) -> RgbImage {
    let (shafts, pins) = match (&survey.fragments, &survey.lone_fragment) {
        (Ok(f), _) => (
            vec![(&f.proximal, Holder::Proximal), (&f.distal, Holder::Distal)],
            f.pins.as_slice(),
        ),
        (Err(_), Some(lone)) => (vec![(&lone.centreline, lone.holder)], lone.pins.as_slice()),
        (Err(_), None) => (Vec::new(), &[][..]),
    };
    overlay_found(
        image,
        &survey.field,
        survey.marker.as_ref().ok(),
        &shafts,
        pins,
    )
}

fn overlay_found(
    image: &Image16,
    field: &crate::image::attenuation::Circle,
    marker: Option<&crate::detect::marker::MarkerDetection>,
    shafts: &[(&Centreline, Holder)],
    pins: &[crate::detect::pins::PinImage],
) -> RgbImage {
    let gray = clinical_view(image, false);
    let width = image.width() as usize;
    let mut out = RgbImage::from_fn(image.width(), image.height(), |x, y| {
        let g = gray[y as usize * width + x as usize];
        Rgb([g, g, g])
    });
    let f = field;
    draw_hollow_circle_mut(
        &mut out,
        (f.centre_px[0] as i32, f.centre_px[1] as i32),
        f.radius_px as i32,
        Rgb([40, 160, 255]),
    );
    if let Some(marker) = marker {
        draw_marker(&mut out, marker);
    }
    let mut line = |c: &Centreline, colour: Rgb<u8>| {
        draw_line_segment_mut(
            &mut out,
            (c.far_px[0] as f32, c.far_px[1] as f32),
            (c.end_px[0] as f32, c.end_px[1] as f32),
            colour,
        );
        draw_cross_mut(&mut out, colour, c.end_px[0] as i32, c.end_px[1] as i32);
        draw_hollow_circle_mut(
            &mut out,
            (c.end_px[0] as i32, c.end_px[1] as i32),
            6,
            colour,
        );
    };
    let colour_of = |holder: Holder| match holder {
        Holder::Proximal => Rgb([60, 255, 60]),
        Holder::Distal => Rgb([255, 60, 255]),
    };
    for &(c, holder) in shafts {
        line(c, colour_of(holder));
    }
    for pin in pins {
        let colour = colour_of(pin.holder);
        draw_line_segment_mut(
            &mut out,
            (pin.base_px[0] as f32, pin.base_px[1] as f32),
            (pin.tip_px[0] as f32, pin.tip_px[1] as f32),
            colour,
        );
        draw_hollow_circle_mut(
            &mut out,
            (pin.tip_px[0] as i32, pin.tip_px[1] as i32),
            4,
            colour,
        );
    }
    out
}

/// The coin's fitted ellipse and its outline points.
fn draw_marker(out: &mut RgbImage, marker: &crate::detect::marker::MarkerDetection) {
    let e = &marker.ellipse;
    let (ca, sa) = (e.angle_rad.cos(), e.angle_rad.sin());
    let point = |t: f64| {
        let (x, y) = (0.5 * e.major_px * t.cos(), 0.5 * e.minor_px * t.sin());
        (
            (e.centre_px[0] + ca * x - sa * y) as f32,
            (e.centre_px[1] + sa * x + ca * y) as f32,
        )
    };
    let n = 180;
    for k in 0..n {
        let t0 = std::f64::consts::TAU * k as f64 / n as f64;
        let t1 = std::f64::consts::TAU * (k + 1) as f64 / n as f64;
        draw_line_segment_mut(out, point(t0), point(t1), Rgb([255, 200, 0]));
    }
    for p in &marker.outline_px {
        out.put_pixel(
            p[0].clamp(0.0, f64::from(out.width() - 1)) as u32,
            p[1].clamp(0.0, f64::from(out.height() - 1)) as u32,
            Rgb([255, 60, 60]),
        );
    }
}
