//! How a render groups a scene's bodies by attenuator: each channel sums the path length
//! (times a weight) of the bodies that share an attenuator, and a ray's line integral at each
//! energy of the spectrum is a fixed mix of its channels. A monochromatic beam needs one
//! channel (every body weighted by its coefficient); a polychromatic one needs a channel per
//! distinct attenuator, as each has its own energy dependence.

use crate::render::spectrum::Bin;
use crate::scene::assembly::Scene;
use crate::scene::materials::Attenuator;

/// The scene's channels for one spectrum.
#[derive(Debug, Clone)]
pub struct Channels {
    /// Per analytic body, the channel and weight (1/m) of its shell and of its hollow.
    pub body: Vec<[(usize, f64); 2]>,
    /// Per mesh body, its channel and weight, 1/m.
    pub mesh: Vec<(usize, f64)>,
    /// How many channels.
    pub count: usize,
    /// Per energy bin: its weight and each channel's coefficient (line integral per channel
    /// unit), so that a ray's transmission is `sum_k w_k exp(-sum_c m_kc l_c)`.
    pub bins: Vec<(f64, Vec<f64>)>,
}

impl Channels {
    /// The channels of `scene` under `bins`.
    pub fn new(scene: &Scene, bins: &[Bin]) -> Self {
        if let [only] = bins {
            // One energy: one channel, every body weighted by its coefficient there.
            let e = only.energy_kev;
            return Self {
                body: scene
                    .bodies
                    .iter()
                    .map(|b| {
                        [
                            (0, b.attenuation.mu_at(e)),
                            (0, b.inner_attenuation.mu_at(e)),
                        ]
                    })
                    .collect(),
                mesh: scene
                    .meshes
                    .iter()
                    .map(|m| (0, m.attenuation.mu_at(e)))
                    .collect(),
                count: 1,
                bins: vec![(only.weight, vec![1.0])],
            };
        }
        let mut distinct: Vec<Attenuator> = Vec::new();
        let mut channel_of = |a: &Attenuator| match distinct.iter().position(|d| d == a) {
            Some(k) => k,
            None => {
                distinct.push(*a);
                distinct.len() - 1
            }
        };
        let body = scene
            .bodies
            .iter()
            .map(|b| {
                [
                    (channel_of(&b.attenuation), 1.0),
                    (channel_of(&b.inner_attenuation), 1.0),
                ]
            })
            .collect();
        let mesh = scene
            .meshes
            .iter()
            .map(|m| (channel_of(&m.attenuation), 1.0))
            .collect();
        let bins = bins
            .iter()
            .map(|b| {
                let coefficients = distinct.iter().map(|a| a.mu_at(b.energy_kev)).collect();
                (b.weight, coefficients)
            })
            .collect();
        Self {
            body,
            mesh,
            count: distinct.len(),
            bins,
        }
    }

    /// The channels that hold mesh bodies, each with the per-mesh weights that splat it (zero
    /// for the meshes of other channels).
    pub fn mesh_channels(&self) -> Vec<(usize, Vec<f64>)> {
        let mut out: Vec<(usize, Vec<f64>)> = Vec::new();
        for &(c, _) in &self.mesh {
            if out.iter().all(|(k, _)| *k != c) {
                let weights = self
                    .mesh
                    .iter()
                    .map(|&(k, w)| if k == c { w } else { 0.0 })
                    .collect();
                out.push((c, weights));
            }
        }
        out
    }

    /// Transmission `I / I0` of a ray with channel sums `lengths`.
    pub fn transmission(&self, lengths: &[f64]) -> f64 {
        self.bins
            .iter()
            .map(|(w, m)| {
                let integral: f64 = m.iter().zip(lengths).map(|(a, l)| a * l).sum();
                w * (-integral).exp()
            })
            .sum()
    }
}
