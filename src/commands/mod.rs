//! The commands of `robossis`, each built on the pipeline's stages and the sinks: `run` and
//! `check`, `xray render|detect|locate|calibrate`, `export mjcf|trajectory|xray-scene`, `sweep`
//! (force-budget and accuracy studies, sharded and merged), `fault-sweep` and `robot info`. Each
//! returns `robossis::Result`; `src/cli.rs` turns arguments into calls.

pub mod export;
pub mod fault_sweep;
pub mod robot_info;
pub mod run;
pub mod sweep;
pub mod xray;
pub mod xray_meshes;
