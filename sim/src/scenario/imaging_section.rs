//! `[imaging]`: how the fragments' poses are found in the views (the method, the CT's voxel,
//! where registration takes the views' poses from).

use serde::{Deserialize, Serialize};

/// How the fragments' poses are found in the two views.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ImagingMethod {
    /// Each fragment's mesh from the patient's CT posed in six degrees of freedom so that its
    /// DRRs match both views, started from the edge method (default).
    #[default]
    Registration,
    /// The paper's approach: each fragment's shaft centreline and fracture end in both views,
    /// triangulated.
    Edges,
}

/// Where registration takes the views' poses from.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ViewPoses {
    /// Each coin's reading as it is (default).
    #[default]
    Coin,
    /// Each coin's reading refined with the fragments: the coin's fit as a prior with its
    /// covariance, the bone in both views saying how the views lie to each other. Measured on
    /// the default views, the bone does not move a view read 1 deg off: against a CT mesh
    /// the model error bounds what it says of a view (README, design notes).
    Refined,
}

/// `[imaging]`: how the fragments' poses are found in the views.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ImagingSection {
    /// `"registration"` (default) or `"edges"`.
    pub method: ImagingMethod,
    /// The CT's voxel, mm (default 0.75): the fragments' meshes that registration poses are
    /// the scenario's femur resampled on this grid and segmented again, never the rendered
    /// mesh itself.
    pub ct_voxel_mm: f64,
    /// Registration's views' poses: each `"coin"`'s reading as it is (default), or
    /// `"refined"` with the fragments.
    pub view_poses: ViewPoses,
}

impl Default for ImagingSection {
    fn default() -> Self {
        Self {
            method: ImagingMethod::default(),
            ct_voxel_mm: 0.75,
            view_poses: ViewPoses::default(),
        }
    }
}
