//! A scatter estimate subtracted from a view before the fragments are segmented: the scatter is
//! taken as a share of the image blurred by a broad kernel (the scatter kernel superposition
//! model, and the renderer's), with the share measured under the coin by its edge-profile fit.
//!
//! Scatter adds a smooth intensity `S` that lowers every attenuation, the bone's and the pins'
//! alike, below the segmentation's thresholds (fixed in attenuation units). The coin's profile
//! fit gives both its primary contrast and the contrast read off its plateau; their gap is the
//! scatter under the coin as a share `s` of the primary just outside it. With the scatter
//! `S(x) = k (G * I)(x)`, `G` the kernel and `I` the image, `k` follows from `S` at the coin,
//! and `I - S` is the primary. The kernel's width is not in the image: it is the detection's
//! assumption (`DetectOptions::scatter_kernel_sigma_mm`), which a C-arm's calibration gives.

use crate::detect::marker::MarkerDetection;
use crate::geometry::view::ViewGeometry;
use crate::image::attenuation::Attenuation;
use crate::image::transmission::Image16;
use crate::render::radiograph::scatter_background;

/// The scatter under the coin as a share of the primary just outside it, from the contrast
/// read off the plateau `c_r` and the primary contrast `c_p` of the profile fit: the plateau
/// reads `(s + exp(-c_p)) / (s + 1)` of the background, so `s = (exp(-c_r) - exp(-c_p)) / (1 -
/// exp(-c_r))`.
pub fn share_under_coin(marker: &MarkerDetection) -> f64 {
    let read = (-marker.contrast_read).exp();
    let primary = (-marker.contrast_primary).exp();
    if read >= 1.0 {
        return 0.0;
    }
    (read - primary) / (1.0 - read)
}

/// Whether a scatter share is worth subtracting: when it lowers attenuations by more than a
/// tenth of the bone's segmentation threshold (`ln(1 + s)`), as below that it cannot move a
/// segmentation decision. Scatter-free views measure a share of 0.000 to 0.002 (single energy)
/// and -0.03 to -0.02 (80 kVp, the hardening model's bias); SPR 0.1 to 0.2 give 0.15 to 0.35.
pub fn worth_subtracting(share: f64, bone_threshold: f64) -> bool {
    share.ln_1p() > 0.1 * bone_threshold
}

/// The view with the scatter estimate subtracted (transmission, at least one level inside the
/// field), or `None` when the coin's surroundings give no background to scale it by.
pub fn subtract(
    image: &Image16,
    att: &Attenuation,
    geometry: &ViewGeometry,
    marker: &MarkerDetection,
    share: f64,
    kernel_sigma_mm: f64,
) -> Option<Image16> {
    let (w, h) = (att.width, att.height);
    let transmission: Vec<f64> = att.transmission.iter().map(|&t| f64::from(t)).collect();
    let inside: Vec<bool> = (0..w * h)
        .map(|k| {
            att.field
                .contains((k % w) as f64 + 0.5, (k / w) as f64 + 0.5, 0.0)
        })
        .collect();
    let masked: Vec<f64> = transmission
        .iter()
        .zip(&inside)
        .map(|(t, i)| if *i { *t } else { 0.0 })
        .collect();
    let sigma_px = kernel_sigma_mm / geometry.pixel_pitch_mm;
    let blurred = scatter_background(&masked, w, h, 1.0, sigma_px);
    // The background just outside the coin: the median transmission on a ring at 1.25 times
    // its semi-major axis (clear of its edge ramp at any angle).
    let e = &marker.ellipse;
    let radius = 0.625 * e.major_px;
    let mut ring: Vec<f64> = (0..72)
        .map(|k| std::f64::consts::TAU * f64::from(k) / 72.0)
        .map(|phi| {
            (
                e.centre_px[0] + radius * phi.cos(),
                e.centre_px[1] + radius * phi.sin(),
            )
        })
        .filter(|(x, y)| att.field.contains(*x, *y, 1.0))
        .map(|(x, y)| att.sample_transmission(x, y))
        .collect();
    if ring.len() < 8 {
        return None;
    }
    ring.sort_by(f64::total_cmp);
    let outside = ring[ring.len() / 2];
    let (cx, cy) = (e.centre_px[0] as usize, e.centre_px[1] as usize);
    let at_coin = f64::from(*blurred.get(cy.min(h - 1) * w + cx.min(w - 1))?);
    if at_coin <= 0.0 {
        return None;
    }
    // S at the coin is s / (1 + s) of the background there (the background is primary plus
    // scatter).
    let k = share / (1.0 + share) * outside / at_coin;
    let floor = 1.0 / 65535.0;
    Some(Image16::from_fn(w as u32, h as u32, |i, j| {
        let n = j as usize * w + i as usize;
        if !inside[n] {
            return image::Luma([image.get_pixel(i, j)[0]]);
        }
        let t = (transmission[n] - k * f64::from(blurred[n])).max(floor);
        image::Luma([(t * 65535.0).round().clamp(1.0, 65535.0) as u16])
    }))
}
