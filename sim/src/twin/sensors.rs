//! The sensors that see what a drive's own encoder cannot (`[sensors]`): a second, joint-side
//! encoder on each actuator and an optional 6-axis force/torque sensor between the moving ring
//! and the distal pins, each read with its noise and resolution; and the plan's quasi-static
//! prediction of the pins' load that the monitor holds the measured load against.

use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use robot_model::{ACTUATOR_COUNT, ActuatorId, ActuatorKind};
use serde::{Deserialize, Serialize};

use crate::anatomy::model::Anatomy;
use crate::anatomy::muscles::MuscleState;
use crate::twin::pins::PinCompliance;

/// How many standard deviations of a reading's noise a comparison allows before it trips: the
/// two-sided Gaussian tail beyond 6.5 sigma is 8e-11 per sample, so six encoders read every
/// 2 ms trip falsely about once in a thousand hours. Derived from that rate, not fitted.
pub const NOISE_SIGMAS: f64 = 6.5;

/// `[sensors]`: the robot's sensors besides each drive's own encoder and effort.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsSection {
    /// A second encoder on the joint side of each actuator, after the transmission (default
    /// true). The monitor trips when it and the drive's encoder disagree.
    pub joint_encoders: bool,
    /// A swing's joint encoder: noise, standard deviation per reading, deg (default 0.002).
    pub joint_encoder_noise_deg: f64,
    /// A swing's joint encoder: resolution, deg (default 0.003, 17 bits a turn).
    pub joint_encoder_resolution_deg: f64,
    /// An extend's joint encoder: noise, standard deviation per reading, mm (default 0.001).
    pub joint_encoder_noise_mm: f64,
    /// An extend's joint encoder: resolution, mm (default 0.001, a linear scale's micrometre).
    pub joint_encoder_resolution_mm: f64,
    /// A 6-axis force/torque sensor between the moving ring and the distal pins (default
    /// false: the pins' load is estimated from the drives' efforts through the statics).
    pub force_torque: bool,
    /// Its force noise, standard deviation per reading and axis, N (default 0.5).
    pub force_noise_n: f64,
    /// Its force resolution, N (default 0.1).
    pub force_resolution_n: f64,
    /// Hold the pins' measured load against the plan's quasi-static prediction at the
    /// scenario's muscle tone (default true): a loosening pin or a spasm departs from it.
    pub force_model_check: bool,
    /// The prediction's stated uncertainty, a fraction of the predicted load (default 0.3: the
    /// tone of an anaesthetised patient known to 30 %). The monitor trips beyond it.
    pub force_model_uncertainty_fraction: f64,
    /// Seed of the sensors' noise (default 1).
    pub seed: u64,
}

impl Default for SensorsSection {
    fn default() -> Self {
        Self {
            joint_encoders: true,
            joint_encoder_noise_deg: 0.002,
            joint_encoder_resolution_deg: 0.003,
            joint_encoder_noise_mm: 0.001,
            joint_encoder_resolution_mm: 0.001,
            force_torque: false,
            force_noise_n: 0.5,
            force_resolution_n: 0.1,
            force_model_check: true,
            force_model_uncertainty_fraction: 0.3,
            seed: 1,
        }
    }
}

/// One reading's noise and resolution, SI (rad, m or N).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Channel {
    /// Standard deviation per reading.
    pub noise: f64,
    /// Resolution (a reading is a whole number of it).
    pub resolution: f64,
}

impl Channel {
    /// A reading of `value` with `normal` standard-normal noise, quantised.
    fn read(&self, value: f64, normal: f64) -> f64 {
        let noisy = value + self.noise * normal;
        if self.resolution > 0.0 {
            (noisy / self.resolution).round() * self.resolution
        } else {
            noisy
        }
    }

    /// The largest difference between this reading and the exact value that noise and
    /// quantisation give at [`NOISE_SIGMAS`].
    pub fn bound(&self) -> f64 {
        NOISE_SIGMAS * self.noise + 0.5 * self.resolution
    }
}

/// The sensors of a run, SI (shared, immutable).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SensorModel {
    /// The joint-side encoders: a swing's and an extend's channel (`None`: none fitted).
    pub joint_encoders: Option<[Channel; 2]>,
    /// The force/torque sensor's force channel (`None`: none fitted).
    pub force_torque: Option<Channel>,
    /// The prediction's stated uncertainty, a fraction of the predicted load (`None`: the
    /// measured load is not held against a prediction).
    pub force_model_fraction: Option<f64>,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for SensorModel {
    /// No sensors beyond the drives' own.
    fn default() -> Self {
        Self {
            joint_encoders: None,
            force_torque: None,
            force_model_fraction: None,
            seed: 1,
        }
    }
}

impl SensorModel {
    /// From the scenario's section.
    pub fn of(s: &SensorsSection) -> Self {
        Self {
            joint_encoders: s.joint_encoders.then(|| {
                [
                    Channel {
                        noise: s.joint_encoder_noise_deg.to_radians(),
                        resolution: s.joint_encoder_resolution_deg.to_radians(),
                    },
                    Channel {
                        noise: s.joint_encoder_noise_mm * 1e-3,
                        resolution: s.joint_encoder_resolution_mm * 1e-3,
                    },
                ]
            }),
            force_torque: s.force_torque.then_some(Channel {
                noise: s.force_noise_n,
                resolution: s.force_resolution_n,
            }),
            force_model_fraction: s
                .force_model_check
                .then_some(s.force_model_uncertainty_fraction),
            seed: s.seed,
        }
    }

    /// How far each drive's two encoders may disagree before the disagreement is a fault,
    /// rad or m ([`Channel::bound`] of its joint-side channel); `None` without joint-side
    /// encoders.
    pub fn disagreement_bounds(&self) -> Option<[f64; ACTUATOR_COUNT]> {
        self.joint_encoders?;
        Some(std::array::from_fn(|k| {
            self.joint_channel(ActuatorId::ALL[k])
                .map_or(f64::INFINITY, |c| c.bound())
        }))
    }

    /// The joint encoder's channel of an actuator, if fitted.
    pub fn joint_channel(&self, id: ActuatorId) -> Option<Channel> {
        self.joint_encoders.map(|[swing, extend]| match id.kind {
            ActuatorKind::Swing => swing,
            ActuatorKind::Extend => extend,
        })
    }
}

/// The sensors' noise source of one run (state: a seeded generator, so runs are bitwise
/// repeatable).
#[derive(Debug, Clone)]
pub struct SensorNoise {
    rng: ChaCha8Rng,
}

impl SensorNoise {
    /// The noise of a run of `model`.
    pub fn new(model: &SensorModel) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(model.seed),
        }
    }

    fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    /// The joint-side encoders' readings of the true joint values `positions` (rad, m), if
    /// fitted.
    pub fn joint_encoders(
        &mut self,
        model: &SensorModel,
        positions: &[f64; ACTUATOR_COUNT],
    ) -> Option<[f64; ACTUATOR_COUNT]> {
        model.joint_encoders?;
        let mut out = [0.0; ACTUATOR_COUNT];
        for (k, o) in out.iter_mut().enumerate() {
            let channel = model.joint_channel(ActuatorId::ALL[k])?;
            *o = channel.read(positions[k], self.normal());
        }
        Some(out)
    }

    /// The force/torque sensor's reading of the force the pins carry (base frame, N), if
    /// fitted.
    pub fn force(&mut self, model: &SensorModel, force_n: &Vector3<f64>) -> Option<Vector3<f64>> {
        let channel = model.force_torque?;
        Some(Vector3::from_fn(|i, _| {
            channel.read(force_n[i], self.normal())
        }))
    }
}

/// The plan's quasi-static prediction of the load the distal pins carry: the muscles at the
/// scenario's tone with the distal fragment where the plan believes it is on the ring, sagged on
/// the pins where they give (shared, immutable; the monitor never sees the truth).
#[derive(Debug, Clone)]
pub struct LoadPrediction {
    /// The muscles as the plan models them.
    pub anatomy: Arc<Anatomy>,
    /// The proximal fragment's pose as the plan believes it, base frame.
    pub base_from_proximal: Isometry3<f64>,
    /// How the plan believes the distal fragment sits on the moving ring, unloaded.
    pub ring_from_distal: Isometry3<f64>,
    /// The pins as one elastic support (`None`: rigid).
    pub pins: Option<PinCompliance>,
}

/// Where the fragment has sagged on compliant pins, the prediction's state between steps: the
/// pins' anchor frame's displacement, m, and rotation vector, rad (in that frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PinSag {
    translation: Vector3<f64>,
    rotation: Vector3<f64>,
    /// Whether it has been solved once (from then on a few iterations follow the ring).
    solved: bool,
}

/// Fixed-point iterations of the sag per prediction, from the last one's (the pins are about
/// four times stiffer than the muscles, so each halves the error at least; the ring moves
/// little between steps).
const SAG_ITERATIONS: usize = 4;

/// The first prediction's iterations at most, from no sag: until a step moves the anchor less
/// than a micrometre and turns it less than a microradian.
const FIRST_SAG_ITERATIONS: usize = 500;

impl LoadPrediction {
    /// The muscles' pull on the distal fragment with the ring at `base_from_ring`, at rest
    /// (base frame, N); on compliant pins, where the pins' springs balance the muscles and the
    /// fragment's weight, from the last `sag`.
    pub fn pull_n(
        &self,
        base_from_ring: &Isometry3<f64>,
        muscles: &mut MuscleState,
        sag: &mut PinSag,
    ) -> Vector3<f64> {
        let rotation = self.base_from_proximal.rotation;
        let proximal_from_base = self.base_from_proximal.inverse();
        let Some(pins) = self.pins else {
            let proximal_from_distal = proximal_from_base * base_from_ring * self.ring_from_distal;
            self.anatomy
                .muscles
                .evaluate(&proximal_from_distal, None, muscles);
            return rotation * muscles.force_on_distal_n;
        };
        let at_pins = Isometry3::translation(0.0, 0.0, pins.anchor_from_fracture_m);
        let base_from_anchor = base_from_ring * self.ring_from_distal * at_pins;
        let distal = &self.anatomy.distal;
        let weight = self.anatomy.gravity_in_base * distal.mass_kg;
        let mut pull = Vector3::zeros();
        let iterations = if sag.solved {
            SAG_ITERATIONS
        } else {
            FIRST_SAG_ITERATIONS
        };
        for _ in 0..iterations {
            let displaced = base_from_anchor
                * Isometry3::from_parts(
                    Translation3::from(sag.translation),
                    UnitQuaternion::from_scaled_axis(sag.rotation),
                );
            let base_from_distal = displaced * at_pins.inverse();
            self.anatomy
                .muscles
                .evaluate(&(proximal_from_base * base_from_distal), None, muscles);
            pull = rotation * muscles.force_on_distal_n;
            let p_anchor = displaced.translation.vector;
            let p_com = (base_from_distal * distal.p_com_in_fragment).coords;
            let moment = rotation * muscles.moment_on_distal_nm
                + (base_from_distal.translation.vector - p_anchor).cross(&pull)
                + (p_com - p_anchor).cross(&weight);
            // The springs take the load in the anchor's frame: k d = F, k_rot theta = M.
            let in_anchor = base_from_anchor.rotation.inverse();
            let translation = in_anchor * (pull + weight) / pins.stiffness_n_per_m;
            let turn = in_anchor * moment / pins.rotational_stiffness_nm_per_rad;
            let (moved, turned) = (
                0.5 * (translation - sag.translation),
                0.5 * (turn - sag.rotation),
            );
            sag.translation += moved;
            sag.rotation += turned;
            if !sag.solved && moved.norm() < 1e-6 && turned.norm() < 1e-6 {
                break;
            }
        }
        sag.solved = true;
        pull
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reading_is_a_whole_number_of_its_resolution_and_within_its_bound() {
        let c = Channel {
            noise: 0.002,
            resolution: 0.003,
        };
        let mut noise = SensorNoise::new(&SensorModel::default());
        for k in 0..10_000 {
            let value = 0.0137 * f64::from(k);
            let r = c.read(value, noise.normal());
            assert!(((r / c.resolution) - (r / c.resolution).round()).abs() < 1e-9);
            assert!((r - value).abs() <= c.bound(), "{r} vs {value}");
        }
    }

    #[test]
    fn the_noise_has_its_stated_standard_deviation() {
        let c = Channel {
            noise: 0.5,
            resolution: 0.0,
        };
        let mut noise = SensorNoise::new(&SensorModel::default());
        let n = 20_000;
        let sum_sq: f64 = (0..n).map(|_| c.read(0.0, noise.normal()).powi(2)).sum();
        let sd = (sum_sq / f64::from(n)).sqrt();
        // The sample standard deviation of 20 000 normals is within 2 % of the truth at
        // about 3 sigma (its relative standard error is 1 / sqrt(2 n) = 0.5 %).
        assert!((sd - 0.5).abs() < 0.01, "{sd}");
    }

    #[test]
    fn the_same_seed_reads_the_same_noise() {
        let model = SensorModel {
            joint_encoders: SensorModel::of(&SensorsSection::default()).joint_encoders,
            ..SensorModel::default()
        };
        let q = [0.1, 0.02, -0.3, 0.05, 0.2, 0.07];
        let a = SensorNoise::new(&model).joint_encoders(&model, &q);
        let b = SensorNoise::new(&model).joint_encoders(&model, &q);
        assert_eq!(a, b);
        assert!(a.is_some());
    }
}
