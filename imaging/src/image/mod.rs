//! Images as pixels, below every stage that reads or writes one: the 16-bit transmission image
//! of the contract and its field, the attenuation image `-ln(I / I0)` that detection and
//! calibration work on, and binary images (connected components, thinning).

pub mod attenuation;
pub mod components;
pub mod thinning;
pub mod transmission;

pub use attenuation::{Attenuation, Circle};
pub use thinning::{Binary, thin};
pub use transmission::{Image16, in_field};
