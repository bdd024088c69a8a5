//! Synthetic radiographs: Beer-Lambert line integrals through the scene for every pixel
//! (supersampled), the circular field of view, Poisson noise at a photon count, and detector blur;
//! 16-bit transmission images (pixel = round(65535 I / I0)).

use image::{ImageBuffer, Luma};
use rand::SeedableRng;
use rand_distr::{Distribution, Poisson};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::geometry::{ViewGeometry, ViewPose};
use crate::scene::Scene;

/// A 16-bit grayscale image.
pub type Image16 = ImageBuffer<Luma<u16>, Vec<u16>>;

/// Noise, blur and sampling of the renderer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderOptions {
    /// Photons per pixel of the unattenuated beam (0 = no noise).
    pub photons_per_pixel: f64,
    /// Detector blur, Gaussian sigma in pixels (0 = none).
    pub blur_sigma_px: f64,
    /// Rays per pixel along each axis.
    pub supersample: u32,
    /// Seed of the noise; the image depends on nothing else random.
    pub seed: u64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            photons_per_pixel: 1.0e5,
            blur_sigma_px: 0.7,
            supersample: 2,
            seed: 1,
        }
    }
}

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

/// Render one view. Rows run in parallel; each row's noise has its own seeded generator, so the
/// image is the same whatever the number of threads.
pub fn render(
    scene: &Scene,
    geometry: &ViewGeometry,
    pose: &ViewPose,
    options: &RenderOptions,
) -> Image16 {
    let (w, h) = (geometry.width_px as usize, geometry.height_px as usize);
    let n = options.supersample.max(1);
    let offsets: Vec<f64> = (0..n).map(|k| (k as f64 + 0.5) / n as f64).collect();
    let mesh = crate::mesh::mesh_line_integrals(&scene.meshes, geometry, pose, n);
    let mesh_at = |i: usize, j: usize, kx: usize, ky: usize| {
        if scene.meshes.is_empty() {
            0.0
        } else {
            mesh[(j * n as usize + ky) * w * n as usize + i * n as usize + kx]
        }
    };
    let mut transmission = vec![0.0f32; w * h];
    transmission
        .par_chunks_mut(w)
        .enumerate()
        .for_each(|(j, row)| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
                options.seed ^ (j as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            );
            for (i, out) in row.iter_mut().enumerate() {
                let (xc, yc) = (i as f64 + 0.5, j as f64 + 0.5);
                if !in_field(geometry, xc, yc) {
                    *out = 0.0;
                    continue;
                }
                let mut sum = 0.0;
                for (ky, oy) in offsets.iter().enumerate() {
                    for (kx, ox) in offsets.iter().enumerate() {
                        let (o, d) = pose.ray(geometry, i as f64 + ox, j as f64 + oy);
                        let integral = scene.line_integral(&o, &d) + mesh_at(i, j, kx, ky);
                        sum += (-integral).exp();
                    }
                }
                let expected = sum / (n * n) as f64;
                let value = if options.photons_per_pixel > 0.0 {
                    let lambda = expected * options.photons_per_pixel;
                    let counts = if lambda > 0.0 {
                        Poisson::new(lambda).map_or(lambda, |p| p.sample(&mut rng))
                    } else {
                        0.0
                    };
                    counts / options.photons_per_pixel
                } else {
                    expected
                };
                *out = value as f32;
            }
        });
    let mut float = ImageBuffer::<Luma<f32>, Vec<f32>>::from_raw(w as u32, h as u32, transmission)
        .unwrap_or_else(|| ImageBuffer::new(w as u32, h as u32));
    if options.blur_sigma_px > 0.0 {
        float = imageproc::filter::gaussian_blur_f32(&float, options.blur_sigma_px as f32);
    }
    Image16::from_fn(w as u32, h as u32, |i, j| {
        if !in_field(geometry, i as f64 + 0.5, j as f64 + 0.5) {
            return Luma([0]);
        }
        let v = float.get_pixel(i, j)[0].clamp(0.0, 1.0);
        Luma([(f64::from(v) * 65535.0).round() as u16])
    })
}
