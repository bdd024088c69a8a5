//! The renderer: takes a [`Scene`](crate::scene::Scene), a view's geometry and pose and the
//! [`RenderOptions`] (spectrum, scatter, noise, blur, an intensifier's distortion), gives the
//! 16-bit transmission image a C-arm would.

pub mod channels;
pub mod distortion;
pub mod radiograph;
pub mod spectrum;

pub use distortion::{
    DetectorMap, Distortion, MapDifference, compare_maps, fold_in_field, largest_shift_px,
};
pub use radiograph::{RenderOptions, render};
pub use spectrum::Spectrum;
