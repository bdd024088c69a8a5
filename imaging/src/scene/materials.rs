//! The renderer's materials and their attenuation against photon energy: each material's level
//! at the reference energy is DESIGN §5's (60 keV effective), its energy dependence is the
//! tabulated mass attenuation (`attenuation_data`, from xraylib); an [`Attenuator`] is what a
//! body adds per metre of path, a signed mix of materials (bone displacing muscle).

use serde::Serialize;

use crate::scene::attenuation_data as data;

/// Linear attenuation coefficients at an effective 60 keV (DESIGN §5), 1/m.
pub mod mu {
    /// Cortical bone.
    pub const CORTICAL_BONE: f64 = 60.0;
    /// Marrow and fat.
    pub const MARROW: f64 = 18.0;
    /// Muscle (soft tissue of the thigh).
    pub const MUSCLE: f64 = 21.0;
    /// Cupronickel coin.
    pub const CUPRONICKEL: f64 = 1400.0;
    /// Stainless steel pins.
    pub const STEEL: f64 = 950.0;
}

/// The reference energy of DESIGN §5's attenuation coefficients, keV: a monochromatic render is
/// at this energy.
pub const REFERENCE_KEV: u32 = 60;

/// A material of the scene (or the tube's filter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Material {
    /// Muscle, the thigh's soft tissue (ICRU-44 skeletal muscle).
    Muscle,
    /// Cortical bone (ICRU-44).
    CorticalBone,
    /// Marrow, as ICRU-44 adipose tissue.
    Marrow,
    /// The coin, cupronickel 75/25.
    Cupronickel,
    /// The half-pins, stainless steel 316L.
    Steel,
    /// Aluminium, the tube's filtration.
    Aluminium,
}

impl Material {
    /// How many materials there are.
    pub const COUNT: usize = 6;
    /// Every material, in the order of [`Attenuator::shares`].
    pub const ALL: [Material; Material::COUNT] = [
        Material::Muscle,
        Material::CorticalBone,
        Material::Marrow,
        Material::Cupronickel,
        Material::Steel,
        Material::Aluminium,
    ];

    /// Position in [`Material::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name, as the scene export writes it.
    pub fn name(self) -> &'static str {
        match self {
            Material::Muscle => "muscle",
            Material::CorticalBone => "cortical_bone",
            Material::Marrow => "marrow",
            Material::Cupronickel => "cupronickel",
            Material::Steel => "steel",
            Material::Aluminium => "aluminium",
        }
    }

    /// Mass attenuation table (cm^2/g at `FIRST_KEV..=LAST_KEV`) and density (g/cm^3).
    fn table(self) -> (&'static [f64], f64) {
        match self {
            Material::Muscle => (&data::MUSCLE, data::MUSCLE_DENSITY),
            Material::CorticalBone => (&data::CORTICAL_BONE, data::CORTICAL_BONE_DENSITY),
            Material::Marrow => (&data::MARROW, data::MARROW_DENSITY),
            Material::Cupronickel => (&data::CUPRONICKEL, data::CUPRONICKEL_DENSITY),
            Material::Steel => (&data::STEEL, data::STEEL_DENSITY),
            Material::Aluminium => (&data::ALUMINIUM, data::ALUMINIUM_DENSITY),
        }
    }

    /// The tabulated linear attenuation at `energy_kev` (clamped to the table), 1/m: the
    /// material at its nominal density.
    pub fn tabulated_mu_per_m(self, energy_kev: u32) -> f64 {
        let (table, density) = self.table();
        let k = energy_kev.clamp(data::FIRST_KEV, data::LAST_KEV) - data::FIRST_KEV;
        table[k as usize] * density * 100.0
    }

    /// Linear attenuation at the reference energy, 1/m: DESIGN §5's value (aluminium, which
    /// DESIGN does not list, at its tabulated value).
    pub fn reference_mu_per_m(self) -> f64 {
        match self {
            Material::Muscle => mu::MUSCLE,
            Material::CorticalBone => mu::CORTICAL_BONE,
            Material::Marrow => mu::MARROW,
            Material::Cupronickel => mu::CUPRONICKEL,
            Material::Steel => mu::STEEL,
            Material::Aluminium => self.tabulated_mu_per_m(REFERENCE_KEV),
        }
    }

    /// Linear attenuation at `energy_kev`, 1/m: the reference value scaled by the table's
    /// energy dependence, `mu_ref * table(E) / table(60 keV)`.
    pub fn mu_per_m(self, energy_kev: u32) -> f64 {
        if energy_kev == REFERENCE_KEV {
            // Exactly DESIGN's value (the ratio of equal tables may round).
            return self.reference_mu_per_m();
        }
        self.reference_mu_per_m()
            * (self.tabulated_mu_per_m(energy_kev) / self.tabulated_mu_per_m(REFERENCE_KEV))
    }
}

/// What a body adds to the line integral per metre of path: an energy-independent part (for
/// test bodies) and a signed share of each material (a bone in muscle is +1 bone, -1 muscle).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Attenuator {
    /// Energy-independent attenuation, 1/m.
    pub flat_per_m: f64,
    /// Volume share of each material, signed, in the order of [`Material::ALL`].
    pub shares: [f64; Material::COUNT],
}

impl Attenuator {
    /// Adds nothing.
    pub const NONE: Attenuator = Attenuator {
        flat_per_m: 0.0,
        shares: [0.0; Material::COUNT],
    };

    /// The same attenuation at every energy, 1/m.
    pub fn flat(mu_per_m: f64) -> Self {
        Self {
            flat_per_m: mu_per_m,
            ..Self::NONE
        }
    }

    /// A material in air (or vacuum).
    pub fn material(material: Material) -> Self {
        let mut out = Self::NONE;
        out.shares[material.index()] = 1.0;
        out
    }

    /// A material in place of `displaced`.
    pub fn displacing(material: Material, displaced: Material) -> Self {
        Self::material(material) - Self::material(displaced)
    }

    /// At the reference energy, 1/m (the monochromatic render's coefficient).
    pub fn mu_per_m(&self) -> f64 {
        self.mu_at(REFERENCE_KEV)
    }

    /// At `energy_kev`, 1/m.
    pub fn mu_at(&self, energy_kev: u32) -> f64 {
        Material::ALL
            .iter()
            .zip(&self.shares)
            .filter(|(_, s)| **s != 0.0)
            .fold(self.flat_per_m, |acc, (m, s)| {
                acc + s * m.mu_per_m(energy_kev)
            })
    }

    /// The materials with a share, and the shares.
    pub fn parts(&self) -> Vec<(Material, f64)> {
        Material::ALL
            .iter()
            .zip(&self.shares)
            .filter(|(_, s)| **s != 0.0)
            .map(|(m, s)| (*m, *s))
            .collect()
    }
}

impl std::ops::Sub for Attenuator {
    type Output = Attenuator;

    fn sub(self, other: Attenuator) -> Attenuator {
        let mut shares = self.shares;
        for (s, o) in shares.iter_mut().zip(&other.shares) {
            *s -= o;
        }
        Attenuator {
            flat_per_m: self.flat_per_m - other.flat_per_m,
            shares,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_design_coefficients_are_the_tabulated_materials_within_five_percent_at_60_kev() {
        // DESIGN §5's values against the xraylib tables at nominal density. Measured: muscle
        // -2.3 %, bone -0.7 %, marrow -4.0 % (18 against adipose tissue's 18.75 1/m), coin
        // -0.2 %. Steel's 950 1/m is iron's (7.87 g/cm^3), 6.2 % under 316L's at 8.0, so it is
        // checked within 7 %.
        for m in Material::ALL {
            let limit = if m == Material::Steel { 0.07 } else { 0.05 };
            let ratio = m.reference_mu_per_m() / m.tabulated_mu_per_m(REFERENCE_KEV);
            assert!((ratio - 1.0).abs() < limit, "{m:?}: {ratio}");
        }
    }

    #[test]
    fn the_tables_are_nists_within_half_a_percent() {
        // NIST's tables of X-ray mass attenuation coefficients (Hubbell and Seltzer, NIST
        // Standard Reference Database 126, mu/rho in cm^2/g), entered by hand: an independent
        // source for the xraylib tables, for the bone and the filter. Cortical bone is ICRU-44's
        // composition in both.
        let nist: [(Material, [f64; 6]); 2] = [
            (
                Material::CorticalBone,
                [4.001, 1.331, 0.6655, 0.3148, 0.2229, 0.1855],
            ),
            (
                Material::Aluminium,
                [3.441, 1.128, 0.5685, 0.2778, 0.2018, 0.1704],
            ),
        ];
        let energies = [20, 30, 40, 60, 80, 100];
        for (m, values) in nist {
            let (_, density) = m.table();
            for (e, want) in energies.iter().zip(values) {
                let got = m.tabulated_mu_per_m(*e) / (100.0 * density);
                assert!(
                    (got / want - 1.0).abs() < 0.005,
                    "{m:?} at {e} keV: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn attenuation_falls_with_energy_and_metal_falls_fastest() {
        // Photoelectric absorption (~E^-3) dominates the metals and the bone's calcium; Compton
        // scattering (nearly flat) dominates soft tissue: from 40 to 100 keV the coin's
        // attenuation falls by over 8 times, muscle's by under 1.7.
        let fall = |m: Material| m.mu_per_m(40) / m.mu_per_m(100);
        assert!(
            fall(Material::Cupronickel) > 8.0,
            "{}",
            fall(Material::Cupronickel)
        );
        assert!(fall(Material::Muscle) < 1.7, "{}", fall(Material::Muscle));
        assert!(fall(Material::CorticalBone) > fall(Material::Muscle));
        for m in Material::ALL {
            for e in 20..150 {
                assert!(
                    m.mu_per_m(e + 1) <= m.mu_per_m(e) * 1.0001,
                    "{m:?} at {e} keV"
                );
            }
        }
    }

    #[test]
    fn a_displacing_body_at_the_reference_energy_is_the_difference_of_the_design_values() {
        let bone = Attenuator::displacing(Material::CorticalBone, Material::Muscle);
        assert_eq!(bone.mu_per_m(), mu::CORTICAL_BONE - mu::MUSCLE);
        let canal = Attenuator::displacing(Material::Marrow, Material::Muscle) - bone;
        assert_eq!(canal.parts().len(), 2);
        assert!((canal.mu_per_m() - (mu::MARROW - mu::CORTICAL_BONE)).abs() < 1e-12);
        assert_eq!(Attenuator::flat(7.0).mu_at(30), 7.0);
    }
}
