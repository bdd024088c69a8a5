//! The view geometry stage's types: where the C-arm's source and detector stand in the marker
//! frame, the exact pixel <-> ray mapping, and the sidecar a view file carries. Imports nothing
//! of the crate but its error type.

pub mod sidecar;
pub mod view;

pub use sidecar::{Sidecar, sidecar_path};
pub use view::{MarkerSize, Projection, ProximalSide, ViewGeometry, ViewPose};
