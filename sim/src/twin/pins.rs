//! The distal pins as the twin models them when they give: one elastic support of the fragment
//! on the moving ring, from the individual pins' stiffnesses and places.

use serde::{Deserialize, Serialize};

/// The distal pins as one elastic support of the fragment: where it acts and how stiff it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PinCompliance {
    /// Combined lateral (and axial) stiffness, N/m.
    pub stiffness_n_per_m: f64,
    /// Combined rotational stiffness about axes through the anchor, N·m/rad.
    pub rotational_stiffness_nm_per_rad: f64,
    /// The anchor (the pins' stiffness centre) on the distal axis, from the fracture end, m.
    pub anchor_from_fracture_m: f64,
}

impl PinCompliance {
    /// From individual pins: stiffnesses add, the anchor is their stiffness-weighted centre, and
    /// the rotational stiffness is `sum k_i (z_i - z_anchor)^2` (each pin resists the rotation
    /// by bending at its lever arm), floored at the pins' own bending over a 10 mm arm.
    pub fn of_pins(pins: &[crate::anatomy::model::PinSpec]) -> Option<Self> {
        let total: f64 = pins.iter().map(|p| p.stiffness_n_per_m).sum();
        if pins.is_empty() || total <= 0.0 {
            return None;
        }
        let anchor = pins
            .iter()
            .map(|p| p.stiffness_n_per_m * p.distance_from_fracture_m)
            .sum::<f64>()
            / total;
        let rotational: f64 = pins
            .iter()
            .map(|p| p.stiffness_n_per_m * (p.distance_from_fracture_m - anchor).powi(2))
            .sum();
        Some(Self {
            stiffness_n_per_m: total,
            rotational_stiffness_nm_per_rad: rotational.max(total * 1e-4),
            anchor_from_fracture_m: anchor,
        })
    }
}
