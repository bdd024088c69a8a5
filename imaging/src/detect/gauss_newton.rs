//! Small dense nonlinear least squares: Gauss-Newton with step halving and forward-difference
//! Jacobians, and the parameters' standard uncertainties from the residuals. The coin fits have
//! four to six parameters and a few thousand residuals; a general solver crate would bring more
//! than it gives here.

use nalgebra::{DMatrix, DVector};

/// Step halvings tried per iteration before giving up.
const MAX_HALVINGS: usize = 12;

/// The sum of squares.
pub fn cost(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// Forward-difference Jacobian of `residuals` at `params` (where they are `current`), with one
/// step per parameter, last parameter first (a model that caches work on its leading
/// parameters reuses it for the trailing ones right after the base evaluation). A parameter
/// whose step leaves the model's domain gets a zero column.
pub fn jacobian(
    params: &[f64],
    current: &[f64],
    steps: &[f64],
    residuals: &impl Fn(&[f64]) -> Option<Vec<f64>>,
) -> DMatrix<f64> {
    let mut jac = DMatrix::zeros(current.len(), params.len());
    for (k, step) in steps.iter().enumerate().take(params.len()).rev() {
        let mut p = params.to_vec();
        p[k] += step;
        let Some(r) = residuals(&p) else {
            continue;
        };
        for (row, (rk, r0)) in r.iter().zip(current).enumerate() {
            jac[(row, k)] = (rk - r0) / step;
        }
    }
    jac
}

/// Minimise the sum of squared `residuals` from `params` in at most `max_iterations`
/// Gauss-Newton steps: the solution and its residuals, or `None` when the start is outside the
/// model's domain.
pub fn minimise(
    mut params: Vec<f64>,
    max_iterations: usize,
    steps: &[f64],
    residuals: &impl Fn(&[f64]) -> Option<Vec<f64>>,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let mut current = residuals(&params)?;
    for _ in 0..max_iterations {
        let jac = jacobian(&params, &current, steps, residuals);
        let rhs = DVector::from_column_slice(&current);
        let jt = jac.transpose();
        let Some(delta) = (&jt * &jac).lu().solve(&(-(&jt * rhs))) else {
            break;
        };
        let base_cost = cost(&current);
        let mut scale = 1.0;
        let mut improved = false;
        for _ in 0..MAX_HALVINGS {
            let trial: Vec<f64> = params
                .iter()
                .zip(delta.iter())
                .map(|(p, d)| p + scale * d)
                .collect();
            if let Some(r) = residuals(&trial)
                && cost(&r) < base_cost
            {
                params = trial;
                current = r;
                improved = true;
                break;
            }
            scale *= 0.5;
        }
        if !improved || delta.norm() * scale < 1e-10 {
            break;
        }
    }
    Some((params, current))
}

/// The parameters' covariance at a solution: `s^2 (J^T J)^-1`, `s^2` the residuals' variance
/// over the degrees of freedom; `None` when `J^T J` is singular.
pub fn covariance(
    params: &[f64],
    current: &[f64],
    steps: &[f64],
    residuals: &impl Fn(&[f64]) -> Option<Vec<f64>>,
) -> Option<DMatrix<f64>> {
    let jac = jacobian(params, current, steps, residuals);
    covariance_of(&jac, current)
}

/// `s^2 (J^T J)^-1` from a Jacobian and the residuals it was taken at.
fn covariance_of(jac: &DMatrix<f64>, current: &[f64]) -> Option<DMatrix<f64>> {
    let dof = current.len().saturating_sub(jac.ncols()).max(1) as f64;
    let variance = cost(current) / dof;
    (jac.transpose() * jac)
        .try_inverse()
        .map(|inv| inv * variance)
}

/// At a solution with its last parameter held fixed (`params` holds all of them, the last at
/// its held value): the score (Lagrange multiplier) statistic for freeing it, `g^T (J^T J)^-1
/// g / s^2` with `g = J^T r` and `s^2` the held fit's residual variance, which is chi-square
/// with one degree of freedom when the held value is right; and the held fit's covariance (of
/// the other parameters), from the same Jacobian.
pub fn score_for_last(
    params: &[f64],
    current: &[f64],
    steps: &[f64],
    residuals: &impl Fn(&[f64]) -> Option<Vec<f64>>,
) -> (f64, Option<DMatrix<f64>>) {
    let jac = jacobian(params, current, steps, residuals);
    let held = jac.columns(0, jac.ncols().saturating_sub(1)).into_owned();
    let held_covariance = covariance_of(&held, current);
    let dof = current.len().saturating_sub(held.ncols()).max(1) as f64;
    let variance = cost(current) / dof;
    let g = jac.transpose() * DVector::from_column_slice(current);
    let score = (jac.transpose() * &jac).try_inverse().map_or(0.0, |inv| {
        (g.transpose() * inv * &g)[(0, 0)] / variance.max(1e-300)
    });
    (score, held_covariance)
}

/// Standard uncertainty of parameter `index` at a solution (infinite when `J^T J` is
/// singular).
pub fn sigma(
    params: &[f64],
    current: &[f64],
    steps: &[f64],
    residuals: &impl Fn(&[f64]) -> Option<Vec<f64>>,
    index: usize,
) -> f64 {
    covariance(params, current, steps, residuals)
        .map_or(f64::INFINITY, |c| c[(index, index)].max(0.0).sqrt())
}
