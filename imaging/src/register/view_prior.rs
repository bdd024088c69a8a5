//! A view's pose as its coin gives it, as a prior for the joint refinement: the coin fit's four
//! parameters (the C-arm angle, the coin's centre along the detector's u and v, its depth
//! along the central ray) with their covariance, in whitened coordinates (each unit one
//! standard uncertainty along a principal direction of the covariance).

use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

use crate::detect::marker::{MarkerDetection, pose_from};
use crate::geometry::view::{Projection, ViewGeometry, ViewPose};

/// One view's pose prior.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewPrior {
    /// The C-arm angle as the coin reads it (the sidecar's sign), rad.
    theta_rad: f64,
    /// The coin's centre in the view's camera coordinates, m.
    coin_in_camera_m: Vector3<f64>,
    /// The sidecar's angle sign: the fit's angle is `sign * theta`.
    sign: f64,
    projection: Projection,
    /// Per whitened direction, the move of (fit angle rad, centre u m, centre v m, depth m)
    /// that one unit of it makes: a principal direction times its standard uncertainty.
    basis: Vec<Vector4<f64>>,
}

/// Variances below this share of the largest are directions the coin fixes exactly (a
/// parameter that does not enter the pose): not parameters.
const SINGULAR_SHARE: f64 = 1e-18;

impl ViewPrior {
    /// The prior of a view from its coin's fit. In parallel projection the fit's fourth
    /// parameter is a scale of the coin, not a place of the view: it is left out.
    pub fn from_marker(marker: &MarkerDetection, geometry: &ViewGeometry) -> Self {
        let mut covariance = Matrix4::from_fn(|i, j| marker.pose_covariance[i][j]);
        if geometry.projection == Projection::Parallel {
            covariance = Matrix4::zeros();
            let block = Matrix3::from_fn(|i, j| marker.pose_covariance[i][j]);
            covariance.fixed_view_mut::<3, 3>(0, 0).copy_from(&block);
        }
        let eigen = covariance.symmetric_eigen();
        let largest = eigen.eigenvalues.iter().copied().fold(0.0, f64::max);
        let basis = (0..4)
            .filter(|&k| {
                let l = eigen.eigenvalues[k];
                l.is_finite() && l > SINGULAR_SHARE * largest && l > 0.0
            })
            .map(|k| eigen.eigenvectors.column(k) * eigen.eigenvalues[k].sqrt())
            .collect();
        Self {
            theta_rad: marker.theta_deg.to_radians(),
            coin_in_camera_m: Vector3::from(marker.coin_in_camera_m),
            sign: f64::from(geometry.angle_sign),
            projection: geometry.projection,
            basis,
        }
    }

    /// The whitened directions: the view's free parameters.
    pub fn len(&self) -> usize {
        self.basis.len()
    }

    /// Whether the coin fixes the view exactly (no free parameter).
    pub fn is_empty(&self) -> bool {
        self.basis.is_empty()
    }

    /// The move of the fit's parameters that whitened coordinates `a` make.
    fn delta(&self, a: &[f64]) -> Vector4<f64> {
        self.basis
            .iter()
            .zip(a)
            .fold(Vector4::zeros(), |sum, (e, &x)| sum + e * x)
    }

    /// The view's pose at whitened coordinates `a` (zero: the coin's reading).
    pub fn pose(&self, a: &[f64]) -> ViewPose {
        let d = self.delta(a);
        pose_from(
            self.theta_rad + self.sign * d[0],
            &(self.coin_in_camera_m + Vector3::new(d[1], d[2], d[3])),
            self.projection,
        )
    }

    /// The C-arm angle at whitened coordinates `a`, rad (the sidecar's sign).
    pub fn angle_rad(&self, a: &[f64]) -> f64 {
        self.theta_rad + self.sign * self.delta(a)[0]
    }

    /// Per whitened direction, the move of the C-arm angle one unit makes, rad.
    pub fn angle_per_unit(&self) -> Vec<f64> {
        self.basis.iter().map(|e| self.sign * e[0]).collect()
    }

    /// Per whitened direction, the displacement one unit makes at `lever_m` from the coin, m
    /// (the larger of the angle's at the lever and the centre's).
    pub fn displacement_per_unit(&self, lever_m: f64) -> Vec<f64> {
        self.basis
            .iter()
            .map(|e| (e[0].abs() * lever_m).max(Vector3::new(e[1], e[2], e[3]).norm()))
            .collect()
    }

    /// Another reading of the same view (a coin moved by its uncertainty) in this prior's
    /// whitened coordinates: the least-squares `a` with `delta(a)` nearest the difference.
    pub fn whitened_offset(&self, other: &ViewPrior) -> Vec<f64> {
        let d = Vector4::new(
            self.sign * (other.theta_rad - self.theta_rad),
            other.coin_in_camera_m.x - self.coin_in_camera_m.x,
            other.coin_in_camera_m.y - self.coin_in_camera_m.y,
            other.coin_in_camera_m.z - self.coin_in_camera_m.z,
        );
        // The basis is orthogonal (principal directions), each of length sigma.
        self.basis
            .iter()
            .map(|e| e.dot(&d) / e.norm_squared())
            .collect()
    }
}
