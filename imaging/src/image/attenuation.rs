//! Attenuation images: `-ln(I / I0)` from a 16-bit transmission image inside the circular field,
//! with bilinear sampling and block downsampling.

use serde::Serialize;

use crate::image::transmission::Image16;

/// Largest attenuation a pixel can report (`-ln(1 / 65535)`): a zero pixel inside the field is
/// photon starvation behind metal, data rather than background.
pub const MAX_ATTENUATION: f64 = 11.09;

/// The circular field of view, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Circle {
    /// Centre `[u, v]`, continuous pixel coordinates.
    pub centre_px: [f64; 2],
    /// Radius, px.
    pub radius_px: f64,
}

impl Circle {
    /// Whether continuous coordinates are inside, with a margin (px) kept clear of the rim.
    pub fn contains(&self, x: f64, y: f64, margin: f64) -> bool {
        let (dx, dy) = (x - self.centre_px[0], y - self.centre_px[1]);
        dx * dx + dy * dy <= (self.radius_px - margin).max(0.0).powi(2)
    }
}

/// An attenuation image.
#[derive(Debug, Clone)]
pub struct Attenuation {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `-ln(I / I0)`, row-major; 0 outside the field.
    pub values: Vec<f32>,
    /// `I / I0` at the same pixels (`exp(-values)`: 1 outside the field), kept so that
    /// transmission is sampled without a logarithm and an exponential per pixel.
    pub transmission: Vec<f32>,
    /// The field.
    pub field: Circle,
}

impl Attenuation {
    /// From a transmission image and its field.
    pub fn new(image: &Image16, field: Circle) -> Self {
        let (w, h) = (image.width() as usize, image.height() as usize);
        // One logarithm per 16-bit level, not per pixel.
        let table: Vec<f32> = (0..=u16::MAX)
            .map(|v| {
                let i = f64::from(v).max(1.0) / 65535.0;
                (-i.ln()).min(MAX_ATTENUATION) as f32
            })
            .collect();
        let transmission_table: Vec<f32> = table
            .iter()
            .map(|a| (-f64::from(*a)).exp() as f32)
            .collect();
        let mut values = vec![0.0f32; w * h];
        let mut transmission = vec![1.0f32; w * h];
        for (k, p) in image.pixels().enumerate() {
            let (x, y) = ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
            if field.contains(x, y, 0.0) {
                let level = usize::from(p[0]);
                values[k] = table[level];
                transmission[k] = transmission_table[level];
            }
        }
        Self {
            width: w,
            height: h,
            values,
            transmission,
            field,
        }
    }

    /// Value at pixel `(i, j)`, 0 outside the image.
    pub fn at(&self, i: isize, j: isize) -> f64 {
        if i < 0 || j < 0 || i as usize >= self.width || j as usize >= self.height {
            return 0.0;
        }
        f64::from(self.values[j as usize * self.width + i as usize])
    }

    /// Bilinear value at continuous coordinates (pixel centres at `i + 0.5`).
    pub fn sample(&self, x: f64, y: f64) -> f64 {
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (i, j) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - i, fy - j);
        let (i, j) = (i as isize, j as isize);
        let top = self.at(i, j) * (1.0 - tx) + self.at(i + 1, j) * tx;
        let bottom = self.at(i, j + 1) * (1.0 - tx) + self.at(i + 1, j + 1) * tx;
        top * (1.0 - ty) + bottom * ty
    }

    /// Bilinear transmission `I / I0` at continuous coordinates: interpolated in intensity, as
    /// pixels and blur mix intensities (not attenuations) at an edge.
    pub fn sample_transmission(&self, x: f64, y: f64) -> f64 {
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (i, j) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - i, fy - j);
        let (i, j) = (i as isize, j as isize);
        let t = |a: isize, b: isize| {
            if a < 0 || b < 0 || a as usize >= self.width || b as usize >= self.height {
                return 1.0;
            }
            f64::from(self.transmission[b as usize * self.width + a as usize])
        };
        let top = t(i, j) * (1.0 - tx) + t(i + 1, j) * tx;
        let bottom = t(i, j + 1) * (1.0 - tx) + t(i + 1, j + 1) * tx;
        top * (1.0 - ty) + bottom * ty
    }

    /// Block means over `factor` x `factor` pixels.
    pub fn downsample(&self, factor: usize) -> (usize, usize, Vec<f32>) {
        let (w, h) = (self.width / factor, self.height / factor);
        let mut out = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut sum = 0.0f32;
                for dy in 0..factor {
                    let row = (y * factor + dy) * self.width;
                    for dx in 0..factor {
                        sum += self.values[row + x * factor + dx];
                    }
                }
                out[y * w + x] = sum / (factor * factor) as f32;
            }
        }
        (w, h, out)
    }
}

/// The circular field of a view: the sidecar's, or found in the image when it gives none.
pub fn field_of(
    image: &Image16,
    geometry: &crate::geometry::view::ViewGeometry,
) -> Result<Circle, crate::error::ImagingError> {
    match geometry.field_of_view_diameter_mm {
        Some(_) => Ok(Circle {
            centre_px: geometry.principal_point_px,
            radius_px: geometry.field_radius_px(),
        }),
        None => find_field(image).ok_or(crate::error::ImagingError::NoField),
    }
}

/// The field from the image itself: a least-squares circle through the outermost non-zero
/// pixels of each row (zero pixels inside are starvation, so only the extremes count).
pub fn find_field(image: &Image16) -> Option<Circle> {
    let (w, h) = (image.width(), image.height());
    let mut points = Vec::new();
    for y in 0..h {
        let row: Vec<u32> = (0..w).filter(|&x| image.get_pixel(x, y)[0] > 0).collect();
        if let (Some(&first), Some(&last)) = (row.first(), row.last())
            && first > 0
            && last + 1 < w
        {
            points.push([f64::from(first), f64::from(y) + 0.5]);
            points.push([f64::from(last) + 1.0, f64::from(y) + 0.5]);
        }
    }
    if points.len() < 10 {
        return None;
    }
    // Kasa fit: x^2 + y^2 + D x + E y + F = 0.
    let mut ata = nalgebra::Matrix3::zeros();
    let mut atb = nalgebra::Vector3::zeros();
    for p in &points {
        let row = nalgebra::Vector3::new(p[0], p[1], 1.0);
        ata += row * row.transpose();
        atb += row * -(p[0] * p[0] + p[1] * p[1]);
    }
    let s = ata.lu().solve(&atb)?;
    let (cx, cy) = (-0.5 * s[0], -0.5 * s[1]);
    let r2 = cx * cx + cy * cy - s[2];
    (r2 > 0.0).then(|| Circle {
        centre_px: [cx, cy],
        radius_px: r2.sqrt(),
    })
}
