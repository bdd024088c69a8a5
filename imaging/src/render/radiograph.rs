//! Synthetic radiographs: Beer-Lambert line integrals through the scene for every pixel
//! (supersampled), at one energy or over a tube's spectrum (beam hardening), the circular field
//! of view, an optional scatter background (a share of the
//! primary through a broad kernel), Poisson noise at a photon count, and detector blur;
//! 16-bit transmission images (pixel = round(65535 I / I0)).

use image::{ImageBuffer, Luma};
use rand::SeedableRng;
use rand_distr::{Distribution, Poisson};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::geometry::view::{ViewGeometry, ViewPose};
use crate::image::transmission::{Image16, in_field};
use crate::render::channels::Channels;
use crate::render::distortion::{Distortion, warp_to_seen};
use crate::render::spectrum::Spectrum;
use crate::scene::assembly::Scene;

/// Noise, blur and sampling of the renderer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderOptions {
    /// Photons per pixel of the unattenuated beam (0 = no noise).
    pub photons_per_pixel: f64,
    /// Detector blur, Gaussian sigma in pixels (0 = none).
    pub blur_sigma_px: f64,
    /// Scatter-to-primary ratio: the scatter background is this share of the primary
    /// transmission blurred by a Gaussian of `scatter_sigma_mm` (0 = none).
    pub scatter_to_primary: f64,
    /// Scatter kernel, Gaussian sigma at the detector, mm.
    pub scatter_sigma_mm: f64,
    /// Rays per pixel along each axis.
    pub supersample: u32,
    /// Seed of the noise; the image depends on nothing else random.
    pub seed: u64,
    /// The beam's spectrum.
    pub spectrum: Spectrum,
    /// The image intensifier's distortion (`None`: a flat-panel detector, no distortion).
    pub distortion: Option<Distortion>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            photons_per_pixel: 1.0e5,
            blur_sigma_px: 0.7,
            scatter_to_primary: 0.0,
            // The scenario default, carm.scatter_sigma_mm.
            scatter_sigma_mm: 40.0,
            supersample: 2,
            seed: 1,
            spectrum: Spectrum::Monochromatic,
            distortion: None,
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
    let primary =
        |sampling: &ViewGeometry, n: u32| scene_primary(scene, sampling, pose, options, n);
    finish(
        sample_primary(geometry, options, &primary),
        geometry,
        options,
    )
}

/// The primary transmission on `geometry`'s pixels, from `primary` (which gives it on a
/// sampling grid averaged over `n` x `n` rays per pixel). With an intensifier's distortion, the
/// ideal plane is sampled `supersample` times finer with no field and warped onto the observed
/// pixels; otherwise each pixel averages `supersample`^2 rays.
pub(crate) fn sample_primary(
    geometry: &ViewGeometry,
    options: &RenderOptions,
    primary: &dyn Fn(&ViewGeometry, u32) -> Vec<f64>,
) -> Vec<f64> {
    let n = options.supersample.max(1);
    match &options.distortion {
        None => primary(geometry, n),
        Some(distortion) => {
            let fine = ViewGeometry {
                width_px: geometry.width_px * n,
                height_px: geometry.height_px * n,
                pixel_pitch_mm: geometry.pixel_pitch_mm / f64::from(n),
                principal_point_px: geometry.principal_point_px.map(|v| v * f64::from(n)),
                field_of_view_diameter_mm: None,
                ..geometry.clone()
            };
            warp_to_seen(&primary(&fine, 1), n as usize, geometry, distortion)
        }
    }
}

/// The primary transmission of `scene` on `geometry`'s pixels, each the mean of `n` x `n`
/// rays; 0 outside the circular field.
fn scene_primary(
    scene: &Scene,
    geometry: &ViewGeometry,
    pose: &ViewPose,
    options: &RenderOptions,
    n: u32,
) -> Vec<f64> {
    let (w, h) = (geometry.width_px as usize, geometry.height_px as usize);
    let offsets: Vec<f64> = (0..n).map(|k| (k as f64 + 0.5) / n as f64).collect();
    let channels = Channels::new(scene, &options.spectrum.bins());
    let meshes: Vec<(usize, Vec<f64>)> = channels
        .mesh_channels()
        .into_iter()
        .map(|(c, weights)| {
            let lengths =
                crate::scene::mesh::mesh_line_integrals(&scene.meshes, &weights, geometry, pose, n);
            (c, lengths)
        })
        .collect();
    let row_len = w * n as usize;
    let mut transmission = vec![0.0f64; w * h];
    transmission
        .par_chunks_mut(w)
        .enumerate()
        .for_each(|(j, row)| {
            let mut lengths = vec![0.0f64; channels.count];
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
                        lengths.iter_mut().for_each(|l| *l = 0.0);
                        scene.for_each_chord(&o, &d, |b, shell, hollow| {
                            let [(co, wo), (ci, wi)] = channels.body[b];
                            if co == ci {
                                lengths[co] += wo * shell + wi * hollow;
                            } else {
                                lengths[co] += wo * shell;
                                lengths[ci] += wi * hollow;
                            }
                        });
                        let sample = (j * n as usize + ky) * row_len + i * n as usize + kx;
                        for (c, buffer) in &meshes {
                            lengths[*c] += buffer[sample];
                        }
                        sum += channels.transmission(&lengths);
                    }
                }
                *out = sum / (n * n) as f64;
            }
        });
    transmission
}

/// The detector's part, after the primary: the scatter background (added on the observed
/// pixels: a kernel tens of millimetres wide is not changed by the intensifier's few-percent
/// distortion), Poisson noise, blur, and 16-bit quantisation inside the field.
pub(crate) fn finish(
    mut transmission: Vec<f64>,
    geometry: &ViewGeometry,
    options: &RenderOptions,
) -> Image16 {
    let (w, h) = (geometry.width_px as usize, geometry.height_px as usize);
    if options.scatter_to_primary > 0.0 {
        let sigma_px = options.scatter_sigma_mm / geometry.pixel_pitch_mm;
        let scatter = scatter_background(&transmission, w, h, options.scatter_to_primary, sigma_px);
        for (t, s) in transmission.iter_mut().zip(&scatter) {
            if *t > 0.0 {
                *t += f64::from(*s);
            }
        }
    }
    if options.photons_per_pixel > 0.0 {
        transmission
            .par_chunks_mut(w)
            .enumerate()
            .for_each(|(j, row)| {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
                    options.seed ^ (j as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                );
                for out in row.iter_mut() {
                    if *out == 0.0 {
                        continue;
                    }
                    let lambda = *out * options.photons_per_pixel;
                    let counts = Poisson::new(lambda).map_or(lambda, |p| p.sample(&mut rng));
                    *out = counts / options.photons_per_pixel;
                }
            });
    }
    let transmission: Vec<f32> = transmission.iter().map(|&t| t as f32).collect();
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

/// The scatter background: `spr` times the primary transmission (0 outside the
/// field) blurred by a Gaussian of `sigma_px`. The kernel is tens of pixels wide, so the
/// blur runs on 8 x 8 block means and is interpolated back (bilinear): its error is far below
/// the noise.
pub(crate) fn scatter_background(
    primary: &[f64],
    w: usize,
    h: usize,
    spr: f64,
    sigma_px: f64,
) -> Vec<f32> {
    const BLOCK: usize = 8;
    let (bw, bh) = (w.div_ceil(BLOCK), h.div_ceil(BLOCK));
    let mut coarse = ImageBuffer::<Luma<f32>, Vec<f32>>::new(bw as u32, bh as u32);
    for (x, y, p) in coarse.enumerate_pixels_mut() {
        let (x0, y0) = (x as usize * BLOCK, y as usize * BLOCK);
        let (x1, y1) = ((x0 + BLOCK).min(w), (y0 + BLOCK).min(h));
        let mut sum = 0.0f32;
        for j in y0..y1 {
            sum += primary[j * w + x0..j * w + x1]
                .iter()
                .map(|&v| v as f32)
                .sum::<f32>();
        }
        p[0] = sum / ((x1 - x0) * (y1 - y0)) as f32;
    }
    let sigma = (sigma_px / BLOCK as f64).max(0.5) as f32;
    let blurred = imageproc::filter::gaussian_blur_f32(&coarse, sigma);
    let spr = spr as f32;
    let at = |x: isize, y: isize| {
        let x = x.clamp(0, bw as isize - 1) as u32;
        let y = y.clamp(0, bh as isize - 1) as u32;
        blurred.get_pixel(x, y)[0]
    };
    let mut out = vec![0.0f32; w * h];
    for (k, o) in out.iter_mut().enumerate() {
        // Block centres sit at (b + 0.5) BLOCK - 0.5 in pixel indices.
        let fx = ((k % w) as f32 + 0.5) / BLOCK as f32 - 0.5;
        let fy = ((k / w) as f32 + 0.5) / BLOCK as f32 - 0.5;
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - x0, fy - y0);
        let (x0, y0) = (x0 as isize, y0 as isize);
        let top = at(x0, y0) * (1.0 - tx) + at(x0 + 1, y0) * tx;
        let bottom = at(x0, y0 + 1) * (1.0 - tx) + at(x0 + 1, y0 + 1) * tx;
        *o = spr * (top * (1.0 - ty) + bottom * ty);
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::geometry::view::{Projection, ViewPose};
    use crate::scene::bodies::{Body, Cylinder};
    use crate::scene::materials::Attenuator;
    use nalgebra::{Point3, Vector3};

    #[test]
    fn scatter_behind_a_uniform_slab_is_the_stated_share_of_the_primary() {
        // A slab far wider than the detector's view: the primary is exp(-1) everywhere, so the
        // detected transmission is exp(-1) (1 + SPR) away from any edge.
        let geometry = ViewGeometry {
            pixel_pitch_mm: 1.0,
            width_px: 128,
            height_px: 128,
            principal_point_px: [64.0, 64.0],
            ..ViewGeometry::example(Projection::Parallel)
        };
        let slab = Body {
            name: "slab".into(),
            shape: Cylinder {
                base: Point3::new(0.0, 0.0, -0.05),
                axis: Vector3::z(),
                length: 0.1,
                radius: 1.0,
                inner_radius: 0.0,
                cuts: Vec::new(),
            },
            attenuation: Attenuator::flat(10.0),
            inner_attenuation: Attenuator::NONE,
        };
        let scene = Scene {
            bodies: vec![slab],
            meshes: Vec::new(),
        };
        let pose = ViewPose::from_angle(&geometry, &Point3::origin(), 0.0);
        let options = RenderOptions {
            photons_per_pixel: 0.0,
            blur_sigma_px: 0.0,
            scatter_to_primary: 0.4,
            scatter_sigma_mm: 20.0,
            ..RenderOptions::default()
        };
        let image = render(&scene, &geometry, &pose, &options);
        let centre = f64::from(image.get_pixel(64, 64)[0]) / 65535.0;
        let expected = (-1.0f64).exp() * 1.4;
        assert!((centre - expected).abs() < 2e-5, "{centre} vs {expected}");
        let plain = render(
            &scene,
            &geometry,
            &pose,
            &RenderOptions {
                scatter_to_primary: 0.0,
                ..options
            },
        );
        let primary = f64::from(plain.get_pixel(64, 64)[0]) / 65535.0;
        assert!((primary - (-1.0f64).exp()).abs() < 2e-5);
    }
}
