//! Forward kinematics: the six actuated joint values -> moving-ring pose, by Newton iteration.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::error::KinematicsError;
use crate::ik::IkSolution;
use crate::model::{ACTUATOR_COUNT, RobotModel};

/// Settings of the Newton iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FkOptions {
    /// Stop when every actuated residual is at most this, rad or m.
    pub tolerance: f64,
    /// Give up after this many iterations.
    pub max_iterations: usize,
    /// Refuse a solution whose inverse condition number is below this.
    pub min_inverse_condition: f64,
}

impl Default for FkOptions {
    fn default() -> Self {
        Self {
            tolerance: 1e-12,
            max_iterations: 50,
            min_inverse_condition: 1e-6,
        }
    }
}

/// The pose `base_from_ring` moved by a twist (translation m, rotation vector rad; base frame,
/// rotation about the ring's origin).
pub fn apply_twist(
    base_from_ring: &Isometry3<f64>,
    linear: Vector3<f64>,
    angular: Vector3<f64>,
) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(base_from_ring.translation.vector + linear),
        UnitQuaternion::from_scaled_axis(angular) * base_from_ring.rotation,
    )
}

impl RobotModel {
    /// Forward kinematics from `guess` (the home pose when `None`) with default options.
    pub fn forward_kinematics(
        &self,
        actuated: &[f64; ACTUATOR_COUNT],
        guess: Option<&Isometry3<f64>>,
    ) -> Result<IkSolution, KinematicsError> {
        self.forward_kinematics_with(actuated, guess, &FkOptions::default())
    }

    /// Forward kinematics: Newton iteration on the moving-ring pose, with the closed-form
    /// inverse kinematics as the residual and its Jacobian as the derivative, and backtracking
    /// when a full step does not reduce the residual.
    pub fn forward_kinematics_with(
        &self,
        actuated: &[f64; ACTUATOR_COUNT],
        guess: Option<&Isometry3<f64>>,
        options: &FkOptions,
    ) -> Result<IkSolution, KinematicsError> {
        if actuated.iter().any(|v| !v.is_finite()) {
            return Err(KinematicsError::NonFinite {
                what: "actuated joint values",
            });
        }
        let residual_of = |ik: &IkSolution| {
            let q = ik.joints.actuated();
            let mut r = nalgebra::Vector6::zeros();
            for id in crate::ActuatorId::ALL {
                let k = id.index();
                r[k] = actuated[k] - q[k];
                if id.kind == crate::ActuatorKind::Swing {
                    // Swing residuals wrap to (-pi, pi].
                    r[k] = (r[k] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                }
            }
            r
        };
        let mut ik = self.inverse_kinematics(guess.unwrap_or(&self.base_from_ring_home))?;
        let mut residual = residual_of(&ik);
        let mut size = residual.amax();
        let mut iterations = 0;
        while size > options.tolerance {
            if iterations == options.max_iterations {
                return Err(KinematicsError::NoConvergence {
                    iterations,
                    residual: size,
                });
            }
            iterations += 1;
            let step = self.jacobian(&ik).lu().solve(&residual).ok_or_else(|| {
                KinematicsError::SingularSystem {
                    what: "the forward-kinematics Newton step",
                    inverse_condition: self.inverse_condition(&ik),
                }
            })?;
            // Backtracking: halve the step until the residual shrinks.
            let mut scale = 1.0;
            let mut accepted = None;
            for _ in 0..40 {
                let pose = apply_twist(
                    &ik.base_from_ring,
                    step.fixed_rows::<3>(0) * scale,
                    step.fixed_rows::<3>(3) * scale,
                );
                if let Ok(trial) = self.inverse_kinematics(&pose) {
                    let trial_residual = residual_of(&trial);
                    if trial_residual.amax() < size {
                        accepted = Some((trial, trial_residual));
                        break;
                    }
                }
                scale *= 0.5;
            }
            let Some((trial, trial_residual)) = accepted else {
                return Err(KinematicsError::NoConvergence {
                    iterations,
                    residual: size,
                });
            };
            ik = trial;
            residual = trial_residual;
            size = residual.amax();
        }
        let inverse_condition = self.inverse_condition(&ik);
        if inverse_condition < options.min_inverse_condition {
            return Err(KinematicsError::Singular {
                inverse_condition,
                threshold: options.min_inverse_condition,
            });
        }
        Ok(ik)
    }
}
