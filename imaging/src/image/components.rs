//! Connected components of a binary image (8-connected, by imageproc's labelling), largest
//! first, with their centroids and second moments.

use image::{GrayImage, Luma};
use imageproc::region_labelling::{Connectivity, connected_components};

/// One connected component.
#[derive(Clone)]
pub(crate) struct Component {
    /// Its pixels, (x, y).
    pub(crate) pixels: Vec<(usize, usize)>,
}

impl Component {
    /// The mean of its pixels, px of the image it was found in.
    pub(crate) fn centroid(&self) -> [f64; 2] {
        let n = self.pixels.len() as f64;
        let sx: f64 = self.pixels.iter().map(|p| p.0 as f64).sum();
        let sy: f64 = self.pixels.iter().map(|p| p.1 as f64).sum();
        [sx / n, sy / n]
    }

    /// Second-moment eigenvalues (largest first).
    pub(crate) fn spread(&self) -> (f64, f64) {
        let c = self.centroid();
        let n = self.pixels.len() as f64;
        let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
        for p in &self.pixels {
            let (dx, dy) = (p.0 as f64 - c[0], p.1 as f64 - c[1]);
            xx += dx * dx;
            xy += dx * dy;
            yy += dy * dy;
        }
        let (xx, xy, yy) = (xx / n, xy / n, yy / n);
        let mean = 0.5 * (xx + yy);
        let root = (0.25 * (xx - yy).powi(2) + xy * xy).sqrt();
        (mean + root, (mean - root).max(0.0))
    }
}

/// The 8-connected components of the nonzero pixels with at least `min_pixels` pixels, largest
/// first.
pub(crate) fn components(binary: &GrayImage, min_pixels: usize) -> Vec<Component> {
    let labels = connected_components(binary, Connectivity::Eight, Luma([0u8]));
    let mut by_label: std::collections::BTreeMap<u32, Vec<(usize, usize)>> = Default::default();
    for (x, y, p) in labels.enumerate_pixels() {
        if p[0] > 0 {
            by_label
                .entry(p[0])
                .or_default()
                .push((x as usize, y as usize));
        }
    }
    let mut out: Vec<Component> = by_label
        .into_values()
        .filter(|v| v.len() >= min_pixels)
        .map(|pixels| Component { pixels })
        .collect();
    out.sort_by_key(|c| std::cmp::Reverse(c.pixels.len()));
    out
}
