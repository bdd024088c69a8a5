//! `[femur]`: the template femur's shape and size, and whether the views size it.

use serde::{Deserialize, Serialize};

use crate::anatomy::model::FemurGeometry;

/// The femur's shape.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum FemurShapeChoice {
    /// A closed surface mesh: `femur.mesh`, or the built-in gait2392 right femur (default).
    #[default]
    Mesh,
    /// The parametric straight hollow cylinder (`shaft_diameter_mm`, `canal_diameter_mm`), for
    /// tests and studies of the idealized shaft.
    Cylinder,
}

/// `[femur]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FemurSection {
    /// `"mesh"` (default) or `"cylinder"`.
    pub shape: FemurShapeChoice,
    /// Where the femur's size comes from: `"scenario"` (default): `length_mm` and the
    /// diameters as given; `"views"`: the femur as given is the template, scaled by the ratio
    /// of the shaft's width in the views to its width in renders of the template at the
    /// estimated poses (the registration is then repeated with the scaled femur). The twin's
    /// masses, inertias and muscle paths follow the scaled femur.
    pub size_from: FemurSize,
    /// Proximal end (top of the femoral head) to the far end of the condyles, mm (default 450,
    /// 300 to 600); a mesh is scaled to it.
    pub length_mm: f64,
    /// The cylinder's outer diameter, mm (default 27, 10 to 60).
    pub shaft_diameter_mm: f64,
    /// Medullary canal diameter, mm (default 11; smaller than the shaft at the fracture).
    pub canal_diameter_mm: f64,
    /// Thigh (soft tissue) diameter, mm (default 150).
    pub thigh_diameter_mm: f64,
    /// A closed surface mesh of the whole femur (STL, metres, OpenSim `femur_r` frame: x
    /// anterior, y up the shaft, z lateral), relative to the scenario file (default: the
    /// built-in gait2392 right femur).
    pub mesh: Option<String>,
    /// Length of diaphysis each side of the fracture over which each fragment's local shaft
    /// axis is fitted, mm (default 60, 20 to 150): the anatomical frames, and the images' fits.
    pub axis_fit_length_mm: f64,
}

impl Default for FemurSection {
    fn default() -> Self {
        let f = FemurGeometry::default();
        Self {
            shape: FemurShapeChoice::default(),
            size_from: FemurSize::default(),
            length_mm: f.length_m * 1e3,
            shaft_diameter_mm: 2e3 * f.outer_radius_m,
            canal_diameter_mm: 2e3 * f.canal_radius_m,
            thigh_diameter_mm: 150.0,
            mesh: None,
            axis_fit_length_mm: f.axis_fit_length_m * 1e3,
        }
    }
}

/// Where the femur's size comes from.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum FemurSize {
    /// The scenario's `length_mm` and diameters (default).
    #[default]
    Scenario,
    /// The scenario's femur scaled to the shaft's width in the two views.
    Views,
}
