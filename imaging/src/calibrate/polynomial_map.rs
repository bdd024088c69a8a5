//! Bivariate polynomial maps of the plane, fitted by linear least squares with their degree
//! chosen by the Bayesian information criterion, and the calibration grid's correction built on
//! one: where each lattice node is seen, and the similarity that puts the lattice on the ideal
//! detector plane. Global polynomials of the fourth or fifth degree are the usual model of an
//! image intensifier's distortion (Gronenschild, Med. Phys. 1997; Fahrig et al., Med. Phys.
//! 1997): unlike the renderer's pincushion-and-twist model, they take any smooth distortion,
//! including S-distortion from a field across the tube.

use nalgebra::{DMatrix, DVector, Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use crate::render::distortion::DetectorMap;

/// Highest degree tried (45 terms per coordinate): a bound on the work, far above what the
/// information criterion picks on a grid shot.
pub const MAX_DEGREE: u32 = 8;
/// Residuals per fitted coefficient below which a degree is not tried.
pub const RESIDUALS_PER_TERM: usize = 3;

/// `sum_{i + j <= degree} c_ij x^i y^j` for each output coordinate, in coordinates centred on
/// `centre` and divided by `scale`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Poly2 {
    /// Where the normalised coordinates are 0 (input units).
    pub centre: [f64; 2],
    /// What the input is divided by (input units).
    pub scale: f64,
    /// Total degree.
    pub degree: u32,
    /// Coefficients of the first output coordinate, terms ordered by total degree, then by the
    /// power of `y`.
    pub first: Vec<f64>,
    /// Coefficients of the second output coordinate, ordered the same way.
    pub second: Vec<f64>,
}

/// Terms of a bivariate polynomial of total degree `degree`.
pub fn terms(degree: u32) -> usize {
    ((degree + 1) * (degree + 2) / 2) as usize
}

impl Poly2 {
    fn normalised(&self, x: [f64; 2]) -> [f64; 2] {
        [
            (x[0] - self.centre[0]) / self.scale,
            (x[1] - self.centre[1]) / self.scale,
        ]
    }

    /// The map at `x` (the terms on the stack: the correction evaluates it once per pixel).
    pub fn eval(&self, x: [f64; 2]) -> [f64; 2] {
        let mut basis = [0.0f64; MAX_TERMS];
        let basis = monomials_into(self.normalised(x), self.degree, &mut basis);
        let dot = |c: &[f64]| basis.iter().zip(c).map(|(p, q)| p * q).sum();
        [dot(&self.first), dot(&self.second)]
    }

    /// The map's Jacobian at `x` (output per input unit), analytic.
    pub fn jacobian(&self, x: [f64; 2]) -> Matrix2<f64> {
        let [u, v] = self.normalised(x);
        let mut j = Matrix2::zeros();
        let mut k = 0;
        for d in 0..=self.degree {
            for py in 0..=d {
                let px = d - py;
                let dx = if px > 0 {
                    f64::from(px) * u.powi(px as i32 - 1) * v.powi(py as i32)
                } else {
                    0.0
                };
                let dy = if py > 0 {
                    f64::from(py) * u.powi(px as i32) * v.powi(py as i32 - 1)
                } else {
                    0.0
                };
                for (row, c) in [&self.first, &self.second].into_iter().enumerate() {
                    j[(row, 0)] += c[k] * dx / self.scale;
                    j[(row, 1)] += c[k] * dy / self.scale;
                }
                k += 1;
            }
        }
        j
    }

    /// Check the numbers; `Err` says what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        if self.degree > MAX_DEGREE {
            return Err(format!("degree {} is above {MAX_DEGREE}", self.degree));
        }
        let n = terms(self.degree);
        if self.first.len() != n || self.second.len() != n {
            return Err(format!(
                "a degree-{} polynomial has {n} coefficients per coordinate; the file gives {} and {}",
                self.degree,
                self.first.len(),
                self.second.len()
            ));
        }
        let numbers = self
            .first
            .iter()
            .chain(&self.second)
            .chain(&self.centre)
            .chain(std::iter::once(&self.scale));
        if !numbers.into_iter().all(|v| v.is_finite()) || self.scale <= 0.0 {
            return Err("every number must be finite and the scale positive".into());
        }
        Ok(())
    }
}

/// Terms of the highest degree.
const MAX_TERMS: usize = ((MAX_DEGREE + 1) * (MAX_DEGREE + 2) / 2) as usize;

/// The monomials `u^i v^j`, `i + j <= degree`, in the coefficients' order, written into `out`
/// (at least `terms(degree)` long; `degree` at most [`MAX_DEGREE`]): the filled part.
fn monomials_into([u, v]: [f64; 2], degree: u32, out: &mut [f64]) -> &[f64] {
    let degree = degree.min(MAX_DEGREE) as usize;
    let (mut pu, mut pv) = (
        [1.0f64; MAX_DEGREE as usize + 1],
        [1.0f64; MAX_DEGREE as usize + 1],
    );
    for d in 1..=degree {
        pu[d] = pu[d - 1] * u;
        pv[d] = pv[d - 1] * v;
    }
    let mut k = 0;
    for d in 0..=degree {
        for py in 0..=d {
            out[k] = pu[d - py] * pv[py];
            k += 1;
        }
    }
    &out[..k]
}

/// The least-squares polynomial of `degree` taking each `from` to its `to`, and its residual
/// sum of squares; `None` when the points do not determine it (too few, or on a curve of the
/// degree) or the degree is above [`MAX_DEGREE`].
pub fn fit(
    pairs: &[([f64; 2], [f64; 2])],
    degree: u32,
    centre: [f64; 2],
    scale: f64,
) -> Option<(Poly2, f64)> {
    let n = terms(degree);
    if degree > MAX_DEGREE || pairs.len() < n {
        return None;
    }
    let mut a = DMatrix::zeros(pairs.len(), n);
    let mut row = [0.0f64; MAX_TERMS];
    for (k, (x, _)) in pairs.iter().enumerate() {
        let u = [(x[0] - centre[0]) / scale, (x[1] - centre[1]) / scale];
        for (col, m) in monomials_into(u, degree, &mut row).iter().enumerate() {
            a[(k, col)] = *m;
        }
    }
    let svd = a.svd(true, true);
    let largest = svd.singular_values.max();
    // Columns of monomials on [-1, 1]: a rank lost to rounding leaves singular values at the
    // machine's precision times the largest.
    let rank_tolerance = largest * 1e-12 * (pairs.len().max(n) as f64);
    if svd.rank(rank_tolerance) < n {
        return None;
    }
    let solve = |k: usize| {
        let b = DVector::from_iterator(pairs.len(), pairs.iter().map(|p| p.1[k]));
        svd.solve(&b, rank_tolerance).ok()
    };
    let (first, second) = (solve(0)?, solve(1)?);
    let poly = Poly2 {
        centre,
        scale,
        degree,
        first: first.iter().copied().collect(),
        second: second.iter().copied().collect(),
    };
    let rss = pairs
        .iter()
        .map(|(x, y)| {
            let f = poly.eval(*x);
            (f[0] - y[0]).powi(2) + (f[1] - y[1]).powi(2)
        })
        .sum();
    Some((poly, rss))
}

/// The polynomial of the degree the Bayesian information criterion prefers, among those the
/// points can determine with [`RESIDUALS_PER_TERM`] residuals per coefficient, up to
/// `max_degree`; with its residual sum of squares.
pub fn fit_chosen(
    pairs: &[([f64; 2], [f64; 2])],
    max_degree: u32,
    centre: [f64; 2],
    scale: f64,
) -> Option<(Poly2, f64)> {
    let residuals = 2 * pairs.len();
    let mut best: Option<(Poly2, f64, f64)> = None;
    for degree in 1..=max_degree.min(MAX_DEGREE) {
        let k = 2 * terms(degree);
        if residuals < RESIDUALS_PER_TERM * k {
            break;
        }
        let Some((poly, rss)) = fit(pairs, degree, centre, scale) else {
            continue;
        };
        let n = residuals as f64;
        let bic = n * (rss.max(1e-300) / n).ln() + k as f64 * n.ln();
        if best.as_ref().is_none_or(|(_, _, b)| bic < *b) {
            best = Some((poly, rss, bic));
        }
    }
    best.map(|(p, rss, _)| (p, rss))
}

/// The calibration grid's correction: where each lattice node (in lattice units) is seen, and
/// the similarity `ideal = A node + offset`, `A = [[a, -c], [c, a]]` px per lattice unit, that
/// puts the lattice on the ideal plane. `A` is the plate's: its pitch and its turn against the
/// detector, as stated (an intensifier turns its whole image with the field along the tube,
/// which only the plate on its face can tell); the offset keeps the principal point in place
/// (the plate's own shift is unknown).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatticeMap {
    /// Lattice units to seen pixels.
    pub seen_from_lattice: Poly2,
    /// `[a, c]` of the similarity, px per lattice unit.
    pub similarity: [f64; 2],
    /// Where lattice node (0, 0) lies on the ideal plane, px.
    pub offset_px: [f64; 2],
}

/// What the fitted map does at the principal point against the plate's frame: the conformal
/// part of its Jacobian there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AtCentre {
    /// Magnification less one, parts per million.
    pub scale_ppm: f64,
    /// Turn, deg (counter-clockwise as seen).
    pub turn_deg: f64,
}

impl LatticeMap {
    /// The map with the plate's similarity (`pitch_px` between nodes, its lattice turned by
    /// `turn_rad` in `(u, v)` from `u`) and `centre_px` a fixed point; and what the map does at
    /// `centre_px` against that frame. The lattice's indices come from the image, so they may be
    /// the plate's turned by quarter turns: the quarter turn nearest the fit's is taken. `None`
    /// when the polynomial does not reach `centre_px` from `lattice_guess` (Newton's method) or
    /// is singular there.
    pub fn anchored(
        seen_from_lattice: Poly2,
        centre_px: [f64; 2],
        lattice_guess: [f64; 2],
        pitch_px: f64,
        turn_rad: f64,
    ) -> Option<(Self, AtCentre)> {
        let mut l = Vector2::from(lattice_guess);
        let target = Vector2::from(centre_px);
        for _ in 0..50 {
            let f = Vector2::from(seen_from_lattice.eval([l.x, l.y]));
            let step = seen_from_lattice.jacobian([l.x, l.y]).try_inverse()? * (f - target);
            l -= step;
            if step.norm() < 1e-13 {
                break;
            }
        }
        let j = seen_from_lattice.jacobian([l.x, l.y]);
        let (ja, jc) = (0.5 * (j[(0, 0)] + j[(1, 1)]), 0.5 * (j[(1, 0)] - j[(0, 1)]));
        if !(ja.is_finite() && jc.is_finite()) || ja.hypot(jc) == 0.0 {
            return None;
        }
        let quarter = std::f64::consts::FRAC_PI_2;
        let fitted = jc.atan2(ja);
        let turn = turn_rad + ((fitted - turn_rad) / quarter).round() * quarter;
        let (a, c) = (pitch_px * turn.cos(), pitch_px * turn.sin());
        let offset = target - Matrix2::new(a, -c, c, a) * l;
        let at_centre = AtCentre {
            scale_ppm: (ja.hypot(jc) / pitch_px - 1.0) * 1e6,
            // v runs down: counter-clockwise as seen is negative in (u, v).
            turn_deg: -(fitted - turn).to_degrees(),
        };
        Some((
            Self {
                seen_from_lattice,
                similarity: [a, c],
                offset_px: [offset.x, offset.y],
            },
            at_centre,
        ))
    }

    fn lattice_of(&self, p_ideal_px: [f64; 2]) -> [f64; 2] {
        let [a, c] = self.similarity;
        let (dx, dy) = (
            p_ideal_px[0] - self.offset_px[0],
            p_ideal_px[1] - self.offset_px[1],
        );
        let s = a * a + c * c;
        [(a * dx + c * dy) / s, (-c * dx + a * dy) / s]
    }

    /// Check the numbers; `Err` says what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        self.seen_from_lattice.validate()?;
        let [a, c] = self.similarity;
        let finite = a.is_finite() && c.is_finite() && self.offset_px.iter().all(|v| v.is_finite());
        if !finite || a.hypot(c) == 0.0 {
            return Err("the similarity must be finite and not zero".into());
        }
        Ok(())
    }
}

impl DetectorMap for LatticeMap {
    fn seen_from_ideal(&self, p_ideal_px: [f64; 2]) -> [f64; 2] {
        self.seen_from_lattice.eval(self.lattice_of(p_ideal_px))
    }

    /// Newton's method on the forward map from the seen point itself (the distortion is a few
    /// percent, so the start is close).
    fn ideal_from_seen(&self, q_seen_px: [f64; 2]) -> [f64; 2] {
        let [a, c] = self.similarity;
        let s = Matrix2::new(a, -c, c, a);
        let Some(s_inv) = s.try_inverse() else {
            return q_seen_px;
        };
        let target = Vector2::from(q_seen_px);
        let mut p = target;
        for _ in 0..50 {
            let l = self.lattice_of([p.x, p.y]);
            let f = Vector2::from(self.seen_from_lattice.eval(l));
            let j = self.seen_from_lattice.jacobian(l) * s_inv;
            let Some(j_inv) = j.try_inverse() else {
                break;
            };
            let step = j_inv * (f - target);
            p -= step;
            if step.norm() < 1e-12 {
                break;
            }
        }
        [p.x, p.y]
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn cubic(x: [f64; 2]) -> [f64; 2] {
        [
            1.0 + 2.0 * x[0] - 0.5 * x[1] + 0.3 * x[0] * x[1] * x[1],
            -2.0 + x[1] + 0.1 * x[0].powi(3),
        ]
    }

    fn samples(f: impl Fn([f64; 2]) -> [f64; 2]) -> Vec<([f64; 2], [f64; 2])> {
        (0..15)
            .flat_map(|i| (0..15).map(move |j| [f64::from(i) - 7.0, f64::from(j) - 7.0]))
            .map(|x| (x, f(x)))
            .collect()
    }

    #[test]
    fn a_cubic_is_fitted_exactly_and_its_degree_chosen() {
        let pairs = samples(cubic);
        let (poly, rss) = fit(&pairs, 3, [0.0, 0.0], 7.0).unwrap();
        assert!(rss < 1e-18, "{rss}");
        let x = [2.5, -1.25];
        let (f, g) = (poly.eval(x), cubic(x));
        assert!((f[0] - g[0]).abs() < 1e-10 && (f[1] - g[1]).abs() < 1e-10);
        // With a little noise the criterion picks the cubic over the quadratic and the higher
        // degrees.
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 1e-3).unwrap();
        let noisy: Vec<_> = pairs
            .iter()
            .map(|(x, y)| {
                let e = [noise.sample(&mut rng), noise.sample(&mut rng)];
                (*x, [y[0] + e[0], y[1] + e[1]])
            })
            .collect();
        let (chosen, _) = fit_chosen(&noisy, MAX_DEGREE, [0.0, 0.0], 7.0).unwrap();
        assert_eq!(chosen.degree, 3);
    }

    #[test]
    fn the_jacobian_is_the_maps_derivative() {
        let (poly, _) = fit(&samples(cubic), 3, [0.5, -0.5], 7.0).unwrap();
        let x = [1.3, 2.1];
        let j = poly.jacobian(x);
        let h = 1e-6;
        for k in 0..2 {
            let mut xp = x;
            xp[k] += h;
            let (fp, f) = (poly.eval(xp), poly.eval(x));
            for row in 0..2 {
                let fd = (fp[row] - f[row]) / h;
                assert!((fd - j[(row, k)]).abs() < 1e-5, "{fd} vs {}", j[(row, k)]);
            }
        }
    }

    #[test]
    fn points_on_a_line_do_not_determine_a_plane_map() {
        let pairs: Vec<_> = (0..20)
            .map(|i| ([f64::from(i), 0.0], [f64::from(i), 1.0]))
            .collect();
        assert!(fit(&pairs, 1, [0.0, 0.0], 10.0).is_none());
    }

    #[test]
    fn the_anchored_map_takes_the_plates_frame_and_inverts() {
        // A lattice 33 px apart, turned 3 deg, seen through a mild cubic distortion.
        let (s, c) = 3f64.to_radians().sin_cos();
        let seen = |l: [f64; 2]| {
            let (x, y) = (33.0 * (c * l[0] - s * l[1]), 33.0 * (s * l[0] + c * l[1]));
            let r2 = (x * x + y * y) / 500.0f64.powi(2);
            [512.0 + x * (1.0 + 0.05 * r2), 500.0 + y * (1.0 + 0.05 * r2)]
        };
        let (poly, _) = fit(&samples(seen), 3, [0.0, 0.0], 7.0).unwrap();
        // The plate's lattice read a quarter turn round from the image's indices.
        let plate_turn = 3f64.to_radians() - std::f64::consts::FRAC_PI_2;
        let (map, at_centre) =
            LatticeMap::anchored(poly, [512.0, 500.0], [0.0, 0.0], 33.0, plate_turn).unwrap();
        assert!(at_centre.scale_ppm.abs() < 1e-3 && at_centre.turn_deg.abs() < 1e-9);
        let q = [700.0, 420.0];
        let p = map.ideal_from_seen(q);
        let back = map.seen_from_ideal(p);
        assert!((back[0] - q[0]).hypot(back[1] - q[1]) < 1e-9);
        let centre = map.ideal_from_seen([512.0, 500.0]);
        assert!((centre[0] - 512.0).hypot(centre[1] - 500.0) < 1e-9);
        let near = map.ideal_from_seen([513.0, 500.0]);
        assert!((near[0] - 513.0).abs() < 1e-4 && (near[1] - 500.0).abs() < 1e-4);
    }
}
