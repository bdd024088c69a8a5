//! Image-intensifier distortion: the pincushion and S-distortion model that maps the ideal
//! detector plane (where the sidecar's pinhole geometry holds) to the observed image, its exact
//! inverse, and the two warps built on them: the renderer's (ideal to observed) and the
//! correction's (observed to ideal), which runs before detection.

use serde::{Deserialize, Serialize};

use crate::geometry::view::ViewGeometry;

/// A map between the ideal detector plane and the image an intensifier gives, both in
/// continuous pixel coordinates: the renderer's model, or a calibration's correction.
pub trait DetectorMap: Sync {
    /// Where a point of the ideal plane is seen, px.
    fn seen_from_ideal(&self, p_ideal_px: [f64; 2]) -> [f64; 2];
    /// Where a seen point lies on the ideal plane, px.
    fn ideal_from_seen(&self, q_seen_px: [f64; 2]) -> [f64; 2];
}

/// An image intensifier's distortion, in continuous pixel coordinates (DESIGN §4). A point `p`
/// of the ideal detector plane is seen at
///
/// `q = c + Rot(twist_rad rho^2) (p - c) (1 + k1 rho^2 + k2 rho^4)`, `rho = |p - c| / radius_px`:
///
/// the radial terms are the pincushion (the input phosphor's curvature: magnification grows
/// towards the edge), the twist is the S-distortion (the earth's field turns the electrons by an
/// angle that grows with radius, so a straight line through the centre is seen as an S). The
/// magnification at the centre is 1, so the sidecar's pixel pitch holds there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Distortion {
    /// The distortion's centre `c`, continuous pixel coordinates `[u, v]`.
    pub centre_px: [f64; 2],
    /// The radius that normalises `rho`, px (the field's radius).
    pub radius_px: f64,
    /// `[k1, k2]`: extra magnification `k1 rho^2 + k2 rho^4` (dimensionless).
    pub radial: [f64; 2],
    /// The S-distortion's turn at `rho = 1`, rad (positive: counter-clockwise as seen in the
    /// image, u right and v down).
    pub twist_rad: f64,
}

impl Distortion {
    /// The model of a scenario's intensifier: `pincushion_percent` extra magnification and
    /// `s_distortion_deg` of turn at the field's edge, about the principal point moved by
    /// `centre_offset_mm` (at the detector). `None` when there is no distortion.
    pub fn of_intensifier(
        geometry: &ViewGeometry,
        pincushion_percent: f64,
        s_distortion_deg: f64,
        centre_offset_mm: [f64; 2],
    ) -> Option<Self> {
        if pincushion_percent == 0.0 && s_distortion_deg == 0.0 {
            return None;
        }
        let pitch = geometry.pixel_pitch_mm;
        let radius_px = geometry.field_radius_px();
        Some(Self {
            centre_px: [
                geometry.principal_point_px[0] + centre_offset_mm[0] / pitch,
                geometry.principal_point_px[1] + centre_offset_mm[1] / pitch,
            ],
            radius_px,
            radial: [0.01 * pincushion_percent, 0.0],
            twist_rad: s_distortion_deg.to_radians(),
        })
    }

    /// `1 + k1 rho^2 + k2 rho^4`.
    fn magnification(&self, rho: f64) -> f64 {
        let r2 = rho * rho;
        1.0 + self.radial[0] * r2 + self.radial[1] * r2 * r2
    }

    /// Where a point of the ideal detector plane is seen, px.
    pub fn distort(&self, p_ideal_px: [f64; 2]) -> [f64; 2] {
        let [cx, cy] = self.centre_px;
        let (dx, dy) = (p_ideal_px[0] - cx, p_ideal_px[1] - cy);
        let rho = dx.hypot(dy) / self.radius_px;
        let m = self.magnification(rho);
        let (s, c) = (self.twist_rad * rho * rho).sin_cos();
        // v runs down: a counter-clockwise turn as seen is a negative angle in (u, v).
        [cx + m * (c * dx + s * dy), cy + m * (-s * dx + c * dy)]
    }

    /// Where a seen point lies on the ideal detector plane, px: the exact inverse of
    /// [`Distortion::distort`] (the radius by Newton's method on the rising radial map, then
    /// the turn undone).
    pub fn undistort(&self, q_seen_px: [f64; 2]) -> [f64; 2] {
        let [cx, cy] = self.centre_px;
        let (ex, ey) = (q_seen_px[0] - cx, q_seen_px[1] - cy);
        let seen = ex.hypot(ey) / self.radius_px;
        if seen == 0.0 {
            return q_seen_px;
        }
        let [k1, k2] = self.radial;
        let mut rho = seen;
        for _ in 0..50 {
            let r2 = rho * rho;
            let f = rho * (1.0 + k1 * r2 + k2 * r2 * r2) - seen;
            let slope = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2;
            let step = f / slope;
            rho -= step;
            if step.abs() < 1e-14 {
                break;
            }
        }
        let back = rho / seen;
        let (s, c) = (self.twist_rad * rho * rho).sin_cos();
        [cx + back * (c * ex - s * ey), cy + back * (s * ex + c * ey)]
    }
}

impl DetectorMap for Distortion {
    fn seen_from_ideal(&self, p_ideal_px: [f64; 2]) -> [f64; 2] {
        self.distort(p_ideal_px)
    }

    fn ideal_from_seen(&self, q_seen_px: [f64; 2]) -> [f64; 2] {
        self.undistort(q_seen_px)
    }
}

/// Seen points of `geometry`'s field on a polar grid (41 radii, 144 directions), px.
fn field_samples(geometry: &ViewGeometry) -> impl Iterator<Item = [f64; 2]> {
    let r = geometry.field_radius_px();
    let [pu, pv] = geometry.principal_point_px;
    (0..=40).flat_map(move |i| {
        (0..144).map(move |k| {
            let rho = r * f64::from(i) / 40.0;
            let a = std::f64::consts::TAU * f64::from(k) / 144.0;
            [pu + rho * a.cos(), pv + rho * a.sin()]
        })
    })
}

/// The largest shift, px, that `map` gives a seen point of `geometry`'s field on its way to
/// the ideal plane.
pub fn largest_shift_px(map: &dyn DetectorMap, geometry: &ViewGeometry) -> f64 {
    field_samples(geometry)
        .map(|q| {
            let p = map.ideal_from_seen(q);
            (p[0] - q[0]).hypot(p[1] - q[1])
        })
        .fold(0.0, f64::max)
}

/// How one map's ideal plane differs from another's over a field: the similarity (scale and
/// turn about the field) that best takes the first onto the second, and what is left, the
/// difference in shape, which is what bends a view's geometry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MapDifference {
    /// The largest distance left after the similarity, px.
    pub shape_px: f64,
    /// The similarity's scale less one, parts per million.
    pub scale_ppm: f64,
    /// The similarity's turn, deg.
    pub turn_deg: f64,
}

/// Compare two maps over `geometry`'s field: `fitted`'s ideal points of the seen field against
/// `truth`'s (least squares over a polar grid of seen points).
pub fn compare_maps(
    fitted: &dyn DetectorMap,
    truth: &dyn DetectorMap,
    geometry: &ViewGeometry,
) -> MapDifference {
    let pairs: Vec<([f64; 2], [f64; 2])> = field_samples(geometry)
        .map(|q| (fitted.ideal_from_seen(q), truth.ideal_from_seen(q)))
        .collect();
    let n = pairs.len() as f64;
    let mean = |k: usize, c: usize| {
        pairs
            .iter()
            .map(|p| if k == 0 { p.0[c] } else { p.1[c] })
            .sum::<f64>()
            / n
    };
    let (m, t) = ([mean(0, 0), mean(0, 1)], [mean(1, 0), mean(1, 1)]);
    // The complex ratio of the centred point sets: a + ib = sum(conj(z) w) / sum(|z|^2).
    let (mut re, mut im, mut norm) = (0.0, 0.0, 0.0);
    for (p, q) in &pairs {
        let (x, y) = (p[0] - m[0], p[1] - m[1]);
        let (u, v) = (q[0] - t[0], q[1] - t[1]);
        re += x * u + y * v;
        im += x * v - y * u;
        norm += x * x + y * y;
    }
    let (a, b) = (re / norm.max(1e-300), im / norm.max(1e-300));
    let shape_px = pairs
        .iter()
        .map(|(p, q)| {
            let (x, y) = (p[0] - m[0], p[1] - m[1]);
            let moved = [t[0] + a * x - b * y, t[1] + b * x + a * y];
            (moved[0] - q[0]).hypot(moved[1] - q[1])
        })
        .fold(0.0, f64::max);
    MapDifference {
        shape_px,
        scale_ppm: (a.hypot(b) - 1.0) * 1e6,
        // v runs down: a turn counter-clockwise as seen is negative in (u, v).
        turn_deg: -b.atan2(a).to_degrees(),
    }
}

/// A point of `geometry`'s field where `map` folds the plane over (its Jacobian, by central
/// differences over a pixel, turns or vanishes), or `None` when it is one-to-one there.
pub fn fold_in_field(map: &dyn DetectorMap, geometry: &ViewGeometry) -> Option<[f64; 2]> {
    let det = |q: [f64; 2]| {
        let p = map.ideal_from_seen(q);
        let at = |dx: f64, dy: f64| map.seen_from_ideal([p[0] + dx, p[1] + dy]);
        let (xp, xm, yp, ym) = (at(0.5, 0.0), at(-0.5, 0.0), at(0.0, 0.5), at(0.0, -0.5));
        (xp[0] - xm[0]) * (yp[1] - ym[1]) - (xp[1] - xm[1]) * (yp[0] - ym[0])
    };
    field_samples(geometry).find(|q| det(*q).partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater))
}

/// Bilinear sample of a `w` x `h` grid of values at continuous coordinates `(x, y)` whose
/// sample centres sit at `k + 0.5`; `None` outside the grid's centres.
pub(crate) fn bilinear(values: &[f64], w: usize, h: usize, x: f64, y: f64) -> Option<f64> {
    let (fx, fy) = (x - 0.5, y - 0.5);
    if !(fx >= 0.0 && fy >= 0.0 && fx <= (w - 1) as f64 && fy <= (h - 1) as f64) {
        return None;
    }
    let (x0, y0) = (
        (fx.floor() as usize).min(w - 2),
        (fy.floor() as usize).min(h - 2),
    );
    let (tx, ty) = (fx - x0 as f64, fy - y0 as f64);
    let at = |i: usize, j: usize| values[j * w + i];
    let top = at(x0, y0) * (1.0 - tx) + at(x0 + 1, y0) * tx;
    let bottom = at(x0, y0 + 1) * (1.0 - tx) + at(x0 + 1, y0 + 1) * tx;
    Some(top * (1.0 - ty) + bottom * ty)
}

/// The renderer's warp: the observed image's pixels (`geometry`'s grid) from the ideal
/// detector plane sampled `n` times finer along each axis (`fine`, row-major, `n w` x `n h`).
/// Each observed pixel averages its `n` x `n` sub-samples, each taken from the ideal plane where
/// the distortion sends it; pixels outside the circular field are 0.
pub fn warp_to_seen(
    fine: &[f64],
    n: usize,
    geometry: &ViewGeometry,
    distortion: &Distortion,
) -> Vec<f64> {
    use rayon::prelude::*;
    let (w, h) = (geometry.width_px as usize, geometry.height_px as usize);
    let (fw, fh) = (n * w, n * h);
    let mut out = vec![0.0f64; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(j, row)| {
        for (i, o) in row.iter_mut().enumerate() {
            if !crate::image::transmission::in_field(geometry, i as f64 + 0.5, j as f64 + 0.5) {
                continue;
            }
            let mut sum = 0.0;
            for ky in 0..n {
                for kx in 0..n {
                    let q = [
                        i as f64 + (kx as f64 + 0.5) / n as f64,
                        j as f64 + (ky as f64 + 0.5) / n as f64,
                    ];
                    let p = distortion.undistort(q);
                    // Fine samples sit at (k + 0.5) / n in observed pixels.
                    sum += bilinear(fine, fw, fh, p[0] * n as f64, p[1] * n as f64).unwrap_or(0.0);
                }
            }
            *o = sum / (n * n) as f64;
        }
    });
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn model(k1: f64, k2: f64, twist_deg: f64) -> Distortion {
        Distortion {
            centre_px: [520.0, 505.0],
            radius_px: 500.0,
            radial: [k1, k2],
            twist_rad: twist_deg.to_radians(),
        }
    }

    proptest! {
        #[test]
        fn undistort_inverts_distort_over_the_field(
            k1 in 0.0f64..0.3, k2 in -0.05f64..0.05, twist in -8.0f64..8.0,
            r in 0.0f64..1.4, a in 0.0f64..std::f64::consts::TAU,
        ) {
            // One-to-one over these ranges: 1 + 3 k1 rho^2 + 5 k2 rho^4 stays positive to 1.4.
            let d = model(k1, k2, twist);
            let p = [d.centre_px[0] + 500.0 * r * a.cos(), d.centre_px[1] + 500.0 * r * a.sin()];
            let back = d.undistort(d.distort(p));
            prop_assert!((back[0] - p[0]).hypot(back[1] - p[1]) < 1e-9);
        }
    }

    #[test]
    fn pincushion_magnifies_the_edge_by_the_stated_share_and_twist_turns_it() {
        let d = model(0.06, 0.0, 2.0);
        let p = [d.centre_px[0] + 500.0, d.centre_px[1]];
        let q = d.distort(p);
        let (ex, ey) = (q[0] - d.centre_px[0], q[1] - d.centre_px[1]);
        assert!((ex.hypot(ey) - 530.0).abs() < 1e-9, "{}", ex.hypot(ey));
        // Counter-clockwise as seen (v down): the point on +u moves to -v.
        assert!(((-ey).atan2(ex).to_degrees() - 2.0).abs() < 1e-9);
        // The centre is fixed and the magnification there is 1.
        let c = d.distort(d.centre_px);
        assert_eq!(c, d.centre_px);
        let near = d.distort([d.centre_px[0] + 1.0, d.centre_px[1]]);
        assert!((near[0] - d.centre_px[0] - 1.0).abs() < 1e-5);
    }
}
