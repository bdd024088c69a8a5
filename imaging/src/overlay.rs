//! An overlay image for people: the radiograph with the field mask, the coin's outline and
//! fitted ellipse, both centrelines with their fracture ends, and the pins (in their fragment's
//! colour, a circle at the free end) drawn on it.

use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_cross_mut, draw_hollow_circle_mut, draw_line_segment_mut};

use crate::detect::{Centreline, Detection};
use crate::render::Image16;

/// The radiograph (gamma-stretched to 8 bits) with the detection drawn on it.
pub fn overlay(image: &Image16, detection: &Detection) -> RgbImage {
    let mut out = RgbImage::from_fn(image.width(), image.height(), |x, y| {
        let v = (f64::from(image.get_pixel(x, y)[0]) / 65535.0).powf(0.3) * 255.0;
        let g = v.round().clamp(0.0, 255.0) as u8;
        Rgb([g, g, g])
    });
    let f = &detection.field;
    draw_hollow_circle_mut(
        &mut out,
        (f.centre_px[0] as i32, f.centre_px[1] as i32),
        f.radius_px as i32,
        Rgb([40, 160, 255]),
    );
    let e = &detection.marker.ellipse;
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
        draw_line_segment_mut(&mut out, point(t0), point(t1), Rgb([255, 200, 0]));
    }
    for p in &detection.marker.outline_px {
        out.put_pixel(
            p[0].clamp(0.0, f64::from(out.width() - 1)) as u32,
            p[1].clamp(0.0, f64::from(out.height() - 1)) as u32,
            Rgb([255, 60, 60]),
        );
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
    let (proximal, distal) = (Rgb([60, 255, 60]), Rgb([255, 60, 255]));
    line(&detection.proximal, proximal);
    line(&detection.distal, distal);
    for pin in &detection.pins {
        let colour = match pin.holder {
            crate::pins::Holder::Proximal => proximal,
            crate::pins::Holder::Distal => distal,
        };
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
