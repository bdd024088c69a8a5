//! The intensifier's calibration: takes the grid shot (steel beads on a square lattice on the
//! input face), gives the polynomial map of where each node is seen, and corrects a view with
//! it before detection.

pub mod correct;
pub mod grid;
pub mod polynomial_map;

pub use correct::{Corrected, Correction, correct};
pub use grid::{GridCalibration, GridPlate, GridShot, calibrate, render_grid};
pub use polynomial_map::LatticeMap;
