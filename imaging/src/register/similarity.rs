//! Gradient correlation, the similarity of xreg and of most intensity-based 2D/3D
//! registration: the mean of the normalised cross-correlations of the two images' horizontal
//! and vertical gradients. A smooth background (soft tissue, scatter) adds little gradient, and
//! what a DRR of the bone cannot hold (the coin, the pins) is masked out.
//!
//! As residuals: each gradient image, over the region's pixels, minus its mean and over its
//! norm; the difference of the DRR's and the image's normalised gradients has the squared norm
//! `2 (1 - ncc)` per axis, so least squares on it maximises the correlation.

use crate::image::attenuation::Circle;

/// What a DRR of the bone cannot reproduce, in full-resolution pixel coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Masked {
    /// A disc (the coin's ellipse, taken by its major axis): centre and radius, px.
    Disc {
        /// Centre `[u, v]`, px.
        centre_px: [f64; 2],
        /// Radius, px.
        radius_px: f64,
    },
    /// A band about a segment (a pin): its ends and half-width, px.
    Band {
        /// One end, px.
        from_px: [f64; 2],
        /// The other, px.
        to_px: [f64; 2],
        /// Half-width, px.
        half_width_px: f64,
    },
}

impl Masked {
    fn covers(&self, p: [f64; 2]) -> bool {
        match *self {
            Masked::Disc {
                centre_px,
                radius_px,
            } => (p[0] - centre_px[0]).hypot(p[1] - centre_px[1]) <= radius_px,
            Masked::Band {
                from_px,
                to_px,
                half_width_px,
            } => {
                let d = [to_px[0] - from_px[0], to_px[1] - from_px[1]];
                let n2 = (d[0] * d[0] + d[1] * d[1]).max(1e-12);
                let s = (((p[0] - from_px[0]) * d[0] + (p[1] - from_px[1]) * d[1]) / n2)
                    .clamp(0.0, 1.0);
                let q = [from_px[0] + s * d[0], from_px[1] + s * d[1]];
                (p[0] - q[0]).hypot(p[1] - q[1]) <= half_width_px
            }
        }
    }
}

/// The pixels of a pyramid level where both gradients are compared: inside the field (clear of
/// its rim) and not next to anything masked.
#[derive(Debug, Clone)]
pub struct Region {
    /// Columns of the level.
    pub width: usize,
    /// Row-major indices of the compared pixels.
    pub pixels: Vec<usize>,
}

impl Region {
    /// The region of a level of `factor` (its `width` x `height` pixels) in the `field`, with
    /// `masked` shapes (full resolution) kept out: a pixel is compared when it and its four
    /// neighbours (whose differences make its gradients) lie clear of the rim and of every mask.
    pub fn new(
        width: usize,
        height: usize,
        factor: u32,
        field: &Circle,
        masked: &[Masked],
    ) -> Self {
        let f = f64::from(factor.max(1));
        let clear = |i: usize, j: usize| {
            let p = [(i as f64 + 0.5) * f, (j as f64 + 0.5) * f];
            field.contains(p[0], p[1], 2.0 * f) && !masked.iter().any(|m| m.covers(p))
        };
        let mut usable = vec![false; width * height];
        for j in 0..height {
            for i in 0..width {
                usable[j * width + i] = clear(i, j);
            }
        }
        let mut pixels = Vec::new();
        for j in 1..height.saturating_sub(1) {
            for i in 1..width.saturating_sub(1) {
                let k = j * width + i;
                if usable[k]
                    && usable[k - 1]
                    && usable[k + 1]
                    && usable[k - width]
                    && usable[k + width]
                {
                    pixels.push(k);
                }
            }
        }
        Self { width, pixels }
    }

    /// The normalised central-difference gradients of `values` over the region: the `u`
    /// gradients then the `v` gradients, each zero-mean with unit norm (all zero where an image
    /// has no gradient at all).
    pub fn normalised_gradients(&self, values: &[f64]) -> Vec<f64> {
        let w = self.width;
        let mut out = Vec::with_capacity(2 * self.pixels.len());
        for step in [1, w] {
            let start = out.len();
            out.extend(
                self.pixels
                    .iter()
                    .map(|&k| 0.5 * (values[k + step] - values[k - step])),
            );
            let part = &mut out[start..];
            let mean = part.iter().sum::<f64>() / part.len().max(1) as f64;
            let norm = part.iter().map(|v| (v - mean).powi(2)).sum::<f64>().sqrt();
            let scale = if norm > 0.0 { 1.0 / norm } else { 0.0 };
            for v in part.iter_mut() {
                *v = (*v - mean) * scale;
            }
        }
        out
    }
}

impl Region {
    /// The share of `r`'s values (one per compared pixel, in `pixels`' order) that count as
    /// independent: for a residual field correlated as a separable first-order autoregression,
    /// with lag-one correlations `rho_u` and `rho_v` between neighbouring compared pixels,
    /// `(1 - rho_u) / (1 + rho_u) * (1 - rho_v) / (1 + rho_v)` (each correlation taken in
    /// 0..1). A registration's residuals are mostly model error that runs along the bone's
    /// edges, so this is far below 1: the first-order covariance that takes the pixels as
    /// independent is that many times too confident.
    pub fn independent_share(&self, r: &[f64]) -> f64 {
        let at: std::collections::HashMap<usize, usize> = self
            .pixels
            .iter()
            .enumerate()
            .map(|(i, &k)| (k, i))
            .collect();
        let mut share = 1.0;
        for lag in [1, self.width] {
            let (mut together, mut alone) = (0.0, 0.0);
            for (i, &k) in self.pixels.iter().enumerate() {
                if let Some(&j) = at.get(&(k + lag)) {
                    together += r[i] * r[j];
                    alone += r[i] * r[i];
                }
            }
            let rho = if alone > 0.0 {
                (together / alone).clamp(0.0, 1.0 - 1e-9)
            } else {
                0.0
            };
            share *= (1.0 - rho) / (1.0 + rho);
        }
        share
    }
}

/// Gradient correlation from two sets of normalised gradients (`Region::normalised_gradients`):
/// the mean of the two axes' correlations, -1 to 1.
pub fn gradient_correlation(a: &[f64], b: &[f64]) -> f64 {
    0.5 * a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn field() -> Circle {
        Circle {
            centre_px: [64.0, 64.0],
            radius_px: 60.0,
        }
    }

    #[test]
    fn gradient_correlation_ignores_offset_and_scale_and_sees_a_shift() {
        // A ramp-edged blob: the same blob scaled and lifted correlates to 1; shifted by three
        // pixels it correlates less.
        let (w, h) = (64, 64);
        let blob = |cx: f64| -> Vec<f64> {
            (0..w * h)
                .map(|k| {
                    let (x, y) = ((k % w) as f64, (k / w) as f64);
                    let r = (x - cx).hypot(y - 32.0);
                    (1.0 - (r - 10.0) / 3.0).clamp(0.0, 1.0)
                })
                .collect()
        };
        let region = Region::new(w, h, 2, &field(), &[]);
        let a = region.normalised_gradients(&blob(32.0));
        let lifted: Vec<f64> = blob(32.0).iter().map(|v| 3.0 * v + 7.0).collect();
        let b = region.normalised_gradients(&lifted);
        assert!((gradient_correlation(&a, &b) - 1.0).abs() < 1e-12);
        let c = region.normalised_gradients(&blob(35.0));
        assert!(gradient_correlation(&a, &c) < 0.9);
        // The residual's squared norm is 4 (1 - gc).
        let r2: f64 = a.iter().zip(&c).map(|(x, y)| (x - y).powi(2)).sum();
        assert!((r2 - 4.0 * (1.0 - gradient_correlation(&a, &c))).abs() < 1e-9);
    }

    #[test]
    fn a_masked_band_and_its_neighbours_are_left_out() {
        let band = Masked::Band {
            from_px: [20.0, 64.0],
            to_px: [100.0, 64.0],
            half_width_px: 3.0,
        };
        let region = Region::new(64, 64, 2, &field(), &[band]);
        // Level pixel (30, 32) has its centre at (61, 65): inside the band.
        assert!(!region.pixels.contains(&(32 * 64 + 30)));
        // (30, 29) has its centre at (61, 59), clear of the band, but its neighbour below at
        // (61, 61) is on the band's edge.
        assert!(!region.pixels.contains(&(29 * 64 + 30)));
        assert!(region.pixels.contains(&(20 * 64 + 30)));
    }
}
