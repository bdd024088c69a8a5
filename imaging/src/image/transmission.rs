//! The transmission image of the contract: 16-bit grayscale, pixel = round(65535 I / I0), and
//! the test of whether a pixel lies inside the view's circular field.

use image::{ImageBuffer, Luma};

use crate::geometry::view::ViewGeometry;

/// A 16-bit grayscale image.
pub type Image16 = ImageBuffer<Luma<u16>, Vec<u16>>;

/// Whether continuous pixel coordinates lie inside the circular field of view.
pub fn in_field(geometry: &ViewGeometry, x: f64, y: f64) -> bool {
    match geometry.field_of_view_diameter_mm {
        None => true,
        Some(d) => {
            let r_px = 0.5 * d / geometry.pixel_pitch_mm;
            let dx = x - geometry.principal_point_px[0];
            let dy = y - geometry.principal_point_px[1];
            dx * dx + dy * dy <= r_px * r_px
        }
    }
}
