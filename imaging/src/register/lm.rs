//! The Levenberg-Marquardt loop that every registration stage runs: damped Gauss-Newton on a
//! residual vector with its Jacobian, Marquardt's diagonal scaling, and the stated convergence
//! tests (a step below a length, a relative decrease of the cost below a share, or no damped
//! step that lowers it). Written here, not taken from `argmin`, because the stages keep their
//! own state with each residual evaluation (the bodies' DRRs, which the Jacobian reuses), and
//! the last Jacobian is the result as much as the parameters are (the covariance and the
//! linearised propagation are built on it).

use nalgebra::{DMatrix, DVector};

/// What a stage's residuals are evaluated as: the residuals and what was computed for them.
pub(super) struct Evaluated<S> {
    /// The residuals.
    pub r: Vec<f64>,
    /// What the Jacobian may reuse (the DRRs at these parameters).
    pub state: S,
}

/// How the loop runs and stops.
pub(super) struct Limits<'a> {
    /// Iterations allowed.
    pub max_iterations: usize,
    /// Per parameter, the displacement that a unit of it makes (m): rotations times their
    /// lever arm, translations as they are, whitened view parameters times their sigma.
    pub displacement_per_unit: &'a [f64],
    /// Convergence: every parameter's step, as a displacement, below this (m).
    pub step_m: f64,
    /// Convergence: an accepted step lowering the cost by less than this share of it.
    pub cost_share: f64,
}

/// Where the loop ended.
pub(super) struct Outcome<S> {
    /// The parameters.
    pub p: DVector<f64>,
    /// The residuals there and what was computed for them.
    pub at: Evaluated<S>,
    /// The Jacobian there.
    pub jacobian: DMatrix<f64>,
    /// Iterations taken.
    pub iterations: usize,
    /// Whether a convergence test was met (not the iteration limit).
    pub converged: bool,
}

/// The sum of squares.
pub(super) fn cost(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// Minimise the sum of squared residuals from `p0`; `jacobian` is evaluated at each accepted
/// point (with what the residuals computed there).
pub(super) fn minimise<S>(
    p0: DVector<f64>,
    residuals: impl Fn(&DVector<f64>) -> Evaluated<S>,
    jacobian: impl Fn(&DVector<f64>, &Evaluated<S>) -> DMatrix<f64>,
    limits: &Limits<'_>,
) -> Outcome<S> {
    let n = p0.len();
    let mut p = p0;
    let mut at = residuals(&p);
    let mut jac = jacobian(&p, &at);
    let mut lambda: f64 = 1e-3;
    let (mut iterations, mut converged) = (0, false);
    while iterations < limits.max_iterations {
        iterations += 1;
        let jt = jac.transpose();
        let normal = &jt * &jac;
        let gradient = &jt * DVector::from_column_slice(&at.r);
        let diagonal = normal.diagonal().map(|v| v.max(1e-300));
        let base = cost(&at.r);
        let mut accepted = None;
        for _ in 0..12 {
            let damped = &normal + DMatrix::from_diagonal(&(&diagonal * lambda));
            let Some(delta) = damped.cholesky().map(|c| c.solve(&(-&gradient))) else {
                lambda *= 10.0;
                continue;
            };
            let q = &p + &delta;
            let there = residuals(&q);
            if cost(&there.r) < base {
                accepted = Some((q, there, delta));
                lambda = (lambda / 3.0).max(1e-9);
                break;
            }
            lambda *= 4.0;
        }
        let Some((q, there, delta)) = accepted else {
            converged = true; // no step lowers the cost: a minimum
            break;
        };
        p = q;
        at = there;
        let largest = (0..n)
            .map(|k| delta[k].abs() * limits.displacement_per_unit[k])
            .fold(0.0, f64::max);
        jac = jacobian(&p, &at);
        if largest < limits.step_m || base - cost(&at.r) < limits.cost_share * base {
            converged = true;
            break;
        }
    }
    Outcome {
        p,
        at,
        jacobian: jac,
        iterations,
        converged,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock's valley as residuals `(1 - x, 10 (y - x^2))`: the loop reaches (1, 1) from
    /// the textbook start and says it converged.
    #[test]
    fn minimise_reaches_the_rosenbrock_minimum() {
        let residuals = |p: &DVector<f64>| Evaluated {
            r: vec![1.0 - p[0], 10.0 * (p[1] - p[0] * p[0])],
            state: (),
        };
        let jacobian = |p: &DVector<f64>, _: &Evaluated<()>| {
            DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, -20.0 * p[0], 10.0])
        };
        let out = minimise(
            DVector::from_vec(vec![-1.2, 1.0]),
            residuals,
            jacobian,
            &Limits {
                max_iterations: 200,
                displacement_per_unit: &[1.0, 1.0],
                step_m: 1e-12,
                cost_share: 0.0,
            },
        );
        assert!(out.converged);
        assert!((out.p[0] - 1.0).abs() < 1e-8 && (out.p[1] - 1.0).abs() < 1e-8);
    }
}
