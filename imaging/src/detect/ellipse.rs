//! Direct least-squares ellipse fit (Fitzgibbon, Pilu and Fisher 1999, in the numerically stable
//! form of Halir and Flusser 1998), written here because no maintained Rust crate provides one.

use nalgebra::{Matrix3, SMatrix};
use serde::Serialize;

/// An ellipse in image coordinates (pixels).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ellipse {
    /// Centre `[u, v]`, px.
    pub centre_px: [f64; 2],
    /// Full major axis length, px.
    pub major_px: f64,
    /// Full minor axis length, px.
    pub minor_px: f64,
    /// Angle of the major axis from +u towards +v, rad, in (-pi/2, pi/2].
    pub angle_rad: f64,
}

/// Conic `a x^2 + b x y + c y^2 + d x + e y + f = 0` fitted to points, constrained to be an
/// ellipse (`4 a c - b^2 = 1`). `None` for fewer than 6 points or a degenerate set.
pub fn fit_conic(points: &[[f64; 2]]) -> Option<[f64; 6]> {
    if points.len() < 6 {
        return None;
    }
    // Centre and scale the data for conditioning.
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let my = points.iter().map(|p| p[1]).sum::<f64>() / n;
    let s = (points
        .iter()
        .map(|p| (p[0] - mx).powi(2) + (p[1] - my).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    if s.is_nan() || s <= 0.0 {
        return None;
    }
    let mut s1 = Matrix3::zeros();
    let mut s2 = Matrix3::zeros();
    let mut s3 = Matrix3::zeros();
    for p in points {
        let (x, y) = ((p[0] - mx) / s, (p[1] - my) / s);
        let d1 = nalgebra::Vector3::new(x * x, x * y, y * y);
        let d2 = nalgebra::Vector3::new(x, y, 1.0);
        s1 += d1 * d1.transpose();
        s2 += d1 * d2.transpose();
        s3 += d2 * d2.transpose();
    }
    let s3_inv = s3.try_inverse()?;
    let t = -s3_inv * s2.transpose();
    let m = s1 + s2 * t;
    // Premultiply by the inverse of the constraint matrix C1 = [[0,0,2],[0,-1,0],[2,0,0]].
    let m = Matrix3::new(
        m[(2, 0)] / 2.0,
        m[(2, 1)] / 2.0,
        m[(2, 2)] / 2.0,
        -m[(1, 0)],
        -m[(1, 1)],
        -m[(1, 2)],
        m[(0, 0)] / 2.0,
        m[(0, 1)] / 2.0,
        m[(0, 2)] / 2.0,
    );
    // The ellipse is the eigenvector with 4 a c - b^2 > 0.
    let eig = m.complex_eigenvalues();
    let mut best: Option<nalgebra::Vector3<f64>> = None;
    for k in 0..3 {
        if eig[k].im.abs() > 1e-9 * eig[k].re.abs().max(1.0) {
            continue;
        }
        let lambda = eig[k].re;
        let shifted = m - Matrix3::identity() * lambda;
        // Null vector of (m - lambda I): the cross product of two independent rows.
        let rows = [
            shifted.row(0).transpose(),
            shifted.row(1).transpose(),
            shifted.row(2).transpose(),
        ];
        let mut v = rows[0].cross(&rows[1]);
        for (a, b) in [(0, 2), (1, 2)] {
            let c = rows[a].cross(&rows[b]);
            if c.norm() > v.norm() {
                v = c;
            }
        }
        if v.norm() == 0.0 {
            continue;
        }
        if 4.0 * v[0] * v[2] - v[1] * v[1] > 0.0 {
            best = Some(v.normalize());
        }
    }
    let a1 = best?;
    let a2 = t * a1;
    // Undo the normalisation: x = (X - mx) / s.
    let (a, b, c) = (a1[0], a1[1], a1[2]);
    let (d, e, f) = (a2[0], a2[1], a2[2]);
    let coef: SMatrix<f64, 6, 1> = SMatrix::from_column_slice(&[
        a / (s * s),
        b / (s * s),
        c / (s * s),
        (-2.0 * a * mx - b * my) / (s * s) + d / s,
        (-2.0 * c * my - b * mx) / (s * s) + e / s,
        (a * mx * mx + b * mx * my + c * my * my) / (s * s) - (d * mx + e * my) / s + f,
    ]);
    Some([coef[0], coef[1], coef[2], coef[3], coef[4], coef[5]])
}

/// Geometric parameters of an ellipse conic.
pub fn conic_to_ellipse(k: &[f64; 6]) -> Option<Ellipse> {
    let [a, b, c, d, e, f] = *k;
    let det = 4.0 * a * c - b * b;
    if det <= 0.0 {
        return None;
    }
    let x0 = (b * e - 2.0 * c * d) / det;
    let y0 = (b * d - 2.0 * a * e) / det;
    // Value of the conic at the centre.
    let f0 = a * x0 * x0 + b * x0 * y0 + c * y0 * y0 + d * x0 + e * y0 + f;
    // Eigen-decomposition of [[a, b/2], [b/2, c]].
    let mean = 0.5 * (a + c);
    let diff = 0.5 * (a - c);
    let root = diff.hypot(0.5 * b);
    let (l1, l2) = (mean - root, mean + root); // l1 <= l2
    if l1 * f0 >= 0.0 || l2 * f0 >= 0.0 {
        return None;
    }
    let semi_major = (-f0 / l1).sqrt();
    let semi_minor = (-f0 / l2).sqrt();
    // Major axis: eigenvector of the smaller eigenvalue.
    let angle = if b.abs() < 1e-300 && a <= c {
        0.0
    } else if b.abs() < 1e-300 {
        std::f64::consts::FRAC_PI_2
    } else {
        (l1 - a).atan2(0.5 * b)
    };
    let mut angle = angle;
    if angle > std::f64::consts::FRAC_PI_2 {
        angle -= std::f64::consts::PI;
    } else if angle <= -std::f64::consts::FRAC_PI_2 {
        angle += std::f64::consts::PI;
    }
    Some(Ellipse {
        centre_px: [x0, y0],
        major_px: 2.0 * semi_major,
        minor_px: 2.0 * semi_minor,
        angle_rad: angle,
    })
}

/// Fit an ellipse to edge points.
pub fn fit_ellipse(points: &[[f64; 2]]) -> Option<Ellipse> {
    fit_conic(points).and_then(|k| conic_to_ellipse(&k))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn sample(e: &Ellipse, n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / n as f64;
                let (ca, sa) = (e.angle_rad.cos(), e.angle_rad.sin());
                let (x, y) = (0.5 * e.major_px * t.cos(), 0.5 * e.minor_px * t.sin());
                [
                    e.centre_px[0] + ca * x - sa * y,
                    e.centre_px[1] + sa * x + ca * y,
                ]
            })
            .collect()
    }

    #[test]
    fn recovers_exact_ellipses() {
        for truth in [
            Ellipse {
                centre_px: [512.3, 400.7],
                major_px: 120.0,
                minor_px: 70.0,
                angle_rad: 0.3,
            },
            Ellipse {
                centre_px: [100.0, 900.0],
                major_px: 80.0,
                minor_px: 79.0,
                angle_rad: -1.2,
            },
            Ellipse {
                centre_px: [0.0, 0.0],
                major_px: 30.0,
                minor_px: 10.0,
                angle_rad: std::f64::consts::FRAC_PI_2,
            },
        ] {
            let fit = fit_ellipse(&sample(&truth, 64)).unwrap();
            assert!((fit.centre_px[0] - truth.centre_px[0]).abs() < 1e-6);
            assert!((fit.centre_px[1] - truth.centre_px[1]).abs() < 1e-6);
            assert!(
                (fit.major_px - truth.major_px).abs() < 1e-6
                    && (fit.minor_px - truth.minor_px).abs() < 1e-6
            );
            let d = (fit.angle_rad - truth.angle_rad).rem_euclid(std::f64::consts::PI);
            assert!(d.min(std::f64::consts::PI - d) < 1e-6, "{fit:?}");
        }
    }

    #[test]
    fn too_few_or_collinear_points_fail() {
        assert!(fit_ellipse(&[[0.0, 0.0]; 5]).is_none());
        let line: Vec<[f64; 2]> = (0..20).map(|k| [k as f64, 2.0 * k as f64]).collect();
        assert!(fit_ellipse(&line).is_none());
    }
}
