//! Detection in one view: takes a transmission image and its geometry, gives the
//! [`Detection`]: the coin's pose in the marker frame (ellipse, outline synthesis, edge
//! profiles), both fragments' centrelines and fracture ends (or one alone in the field), the
//! pins with the fragment that holds each, and a scatter estimate subtracted on the way.
//! Overlays draw what was found.

pub mod both_views;
pub mod centreline;
pub mod chain;
pub mod coin_profile;
pub mod ellipse;
pub mod gauss_newton;
pub mod lone_fragment;
pub mod marker;
pub mod overlay;
pub mod pins;
pub mod scatter;
pub mod segmentation;

pub use both_views::detect_both;
pub use centreline::{Centreline, EndReading};
pub use chain::{DetectOptions, Detection, Fragments, Survey, detect, detect_with, survey};
pub use ellipse::{Ellipse, fit_ellipse};
pub use lone_fragment::LoneFragment;
pub use marker::MarkerDetection;
pub use overlay::{clinical_view, overlay_survey};
pub use pins::{Holder, PinImage};
