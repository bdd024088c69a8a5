//! The X-ray beam's spectrum: DESIGN §5's one effective energy, or a tube's bremsstrahlung
//! (Kramers' law, filtered by aluminium) seen by an energy-integrating detector, as weighted
//! 1 keV bins.
//!
//! Kramers' thick-target law gives the photons per keV `N(E) ~ (kVp - E) / E`; the filter
//! passes `exp(-mu_Al(E) t)`; an energy-integrating detector weights each photon by its energy.
//! So a bin's share of the open-beam signal is `E N(E) exp(-mu_Al(E) t)`, normalised to sum to
//! 1, and a ray's transmission is `sum_k w_k exp(-sum_c mu_c(E_k) L_c)`. Kramers omits the
//! anode's characteristic lines and its self-absorption; `tests/gvxr/test_spectrum.py` measures
//! what that costs against SpekPy's tube model.

use serde::{Deserialize, Serialize};

use crate::scene::attenuation_data::{FIRST_KEV, LAST_KEV};
use crate::scene::materials::{Material, REFERENCE_KEV};

/// The beam.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Spectrum {
    /// One energy, DESIGN §5's effective 60 keV: no beam hardening.
    #[default]
    Monochromatic,
    /// A tungsten tube's bremsstrahlung.
    Tube {
        /// Peak voltage, kV (the highest photon energy, keV).
        kvp: f64,
        /// Total filtration, mm of aluminium.
        filtration_mm_al: f64,
    },
}

/// One energy bin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bin {
    /// Bin centre, keV (bins are 1 keV wide, on the attenuation tables' nodes).
    pub energy_kev: u32,
    /// Share of the open beam's detector signal; the bins' shares sum to 1.
    pub weight: f64,
}

/// Bins carrying less than this share of the open-beam signal are dropped (their sum is under
/// 1e-4 of it for every allowed tube): a numerical tolerance on the spectrum, far below the
/// detector's quantisation (1.5e-5 per level is a relative 1e-4 only at the darkest pixels).
const NEGLIGIBLE_SHARE: f64 = 1e-6;

impl Spectrum {
    /// The lowest peak voltage allowed, kV.
    pub const MIN_KVP: f64 = 40.0;
    /// The highest, kV: the attenuation tables end at 150 keV.
    pub const MAX_KVP: f64 = LAST_KEV as f64;

    /// The bins, their weights summing to 1. A tube's spectrum starts at the tables' first
    /// energy (10 keV): below it even 0.5 mm of aluminium passes under 1e-3 of the photons.
    pub fn bins(&self) -> Vec<Bin> {
        match *self {
            Spectrum::Monochromatic => vec![Bin {
                energy_kev: REFERENCE_KEV,
                weight: 1.0,
            }],
            Spectrum::Tube {
                kvp,
                filtration_mm_al,
            } => {
                let kvp = kvp.clamp(Self::MIN_KVP, Self::MAX_KVP);
                let t_m = 1e-3 * filtration_mm_al.max(0.0);
                let raw: Vec<(u32, f64)> = (FIRST_KEV..=LAST_KEV)
                    .filter(|&e| f64::from(e) < kvp)
                    .map(|e| {
                        let energy = f64::from(e);
                        let photons = (kvp - energy) / energy;
                        let filter = (-Material::Aluminium.tabulated_mu_per_m(e) * t_m).exp();
                        (e, energy * photons * filter)
                    })
                    .collect();
                let total: f64 = raw.iter().map(|(_, s)| s).sum();
                let kept: Vec<(u32, f64)> = raw
                    .into_iter()
                    .filter(|(_, s)| *s > NEGLIGIBLE_SHARE * total)
                    .collect();
                let kept_total: f64 = kept.iter().map(|(_, s)| s).sum();
                kept.into_iter()
                    .map(|(energy_kev, s)| Bin {
                        energy_kev,
                        weight: s / kept_total,
                    })
                    .collect()
            }
        }
    }

    /// The signal-weighted mean energy of the open beam, keV.
    pub fn mean_energy_kev(&self) -> f64 {
        self.bins()
            .iter()
            .map(|b| f64::from(b.energy_kev) * b.weight)
            .sum()
    }

    /// The detector signal behind `length_m` of `material`, as a share of the open beam.
    pub fn transmission_through(&self, material: Material, length_m: f64) -> f64 {
        self.bins()
            .iter()
            .map(|b| b.weight * (-material.mu_per_m(b.energy_kev) * length_m).exp())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TUBE: Spectrum = Spectrum::Tube {
        kvp: 80.0,
        filtration_mm_al: 2.5,
    };

    #[test]
    fn the_bins_sum_to_one_and_stay_under_the_peak_voltage() {
        let bins = TUBE.bins();
        let total: f64 = bins.iter().map(|b| b.weight).sum();
        assert!((total - 1.0).abs() < 1e-12);
        assert!(bins.iter().all(|b| f64::from(b.energy_kev) < 80.0));
        assert!(bins.len() > 40, "{}", bins.len());
        assert_eq!(Spectrum::Monochromatic.bins().len(), 1);
    }

    #[test]
    fn more_filtration_and_more_kvp_harden_the_beam() {
        let mean = |kvp, filtration_mm_al| {
            Spectrum::Tube {
                kvp,
                filtration_mm_al,
            }
            .mean_energy_kev()
        };
        assert!(mean(80.0, 5.0) > mean(80.0, 2.5));
        assert!(mean(100.0, 2.5) > mean(80.0, 2.5));
        // Kramers' signal spectrum E (kVp - E) / E = kVp - E, unfiltered, has its mean at a
        // third of the way up from the bottom of its range: (2 E0 + kVp) / 3 for [E0, kVp].
        let unfiltered = mean(80.0, 0.0);
        let expected = (2.0 * f64::from(FIRST_KEV) + 80.0) / 3.0;
        assert!(
            (unfiltered - expected).abs() < 0.5,
            "{unfiltered} vs {expected}"
        );
    }

    #[test]
    fn beam_hardening_makes_the_log_attenuation_grow_slower_than_the_path() {
        // Monochromatic: -ln T is proportional to the path. Polychromatic: the soft photons go
        // first, so doubling the path less than doubles -ln T (by more in metal than in tissue).
        let la = |s: &Spectrum, m, l| -s.transmission_through(m, l).ln();
        let mono = Spectrum::Monochromatic;
        let ratio = la(&mono, Material::Cupronickel, 2e-3) / la(&mono, Material::Cupronickel, 1e-3);
        assert!((ratio - 2.0).abs() < 1e-12);
        let coin = la(&TUBE, Material::Cupronickel, 2e-3) / la(&TUBE, Material::Cupronickel, 1e-3);
        let tissue = la(&TUBE, Material::Muscle, 0.2) / la(&TUBE, Material::Muscle, 0.1);
        assert!(coin < 1.9, "{coin}");
        assert!(tissue < 2.0 && tissue > coin, "{tissue}");
    }
}
