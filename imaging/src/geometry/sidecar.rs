//! A view's sidecar (`<image>.json`) as a file holds it: the geometry and, for synthetic renders,
//! the truth that detection never reads.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::geometry::view::ViewGeometry;

/// A sidecar as a file holds it: the geometry and, for synthetic renders, the truth (which
/// detection never reads).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Sidecar {
    /// The view's geometry.
    #[serde(flatten)]
    pub geometry: ViewGeometry,
    /// Ground truth of a synthetic render.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<serde_json::Value>,
}

/// The sidecar path of an image: the same stem with `.json`.
pub fn sidecar_path(image: &Path) -> PathBuf {
    image.with_extension("json")
}
