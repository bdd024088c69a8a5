//! Exports of the twin's model for other tools: MuJoCo MJCF with its controller sidecar, for the
//! independent cross-check in `tests/mujoco/`.

pub mod mjcf;

pub use mjcf::{MUJOCO_SUBSTEPS, MjcfSidecar, to_mjcf};
