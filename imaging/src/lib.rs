//! C-arm imaging for the Robossis twin: view geometry and image sidecars, synthetic radiographs
//! of a femur phantom, detection of the coin marker and the shaft centrelines, and two-view
//! triangulation of the shaft axes in the marker frame. No physics here.

pub mod attenuation;
pub mod attenuation_data;
pub mod calibration_grid;
pub mod centreline;
pub mod channels;
pub mod coin_profile;
pub mod detect;
pub mod dicom;
pub mod distortion;
pub mod ellipse;
pub mod error;
pub mod gauss_newton;
pub mod geometry;
pub mod io;
pub mod lone_fragment;
pub mod marker;
pub mod materials;
pub mod mesh;
pub mod mesh_ops;
pub mod overlay;
pub mod phantom;
pub mod pins;
pub mod polynomial_map;
pub mod render;
pub mod scatter;
pub mod scene;
pub mod scene_mesh;
pub mod spectrum;
pub mod thinning;
pub mod triangulate;
pub mod uncertainty;

pub use centreline::Centreline;
pub use detect::{DetectOptions, Detection, detect, detect_with};
pub use distortion::Distortion;
pub use error::ImagingError;
pub use geometry::{MarkerSize, Projection, ProximalSide, ViewGeometry, ViewPose};
pub use lone_fragment::LoneFragment;
pub use marker::MarkerDetection;
pub use materials::{Attenuator, Material};
pub use mesh::{MeshBody, TriangleMesh};
pub use mesh_ops::CutFailure;
pub use phantom::{FragmentShape, MeshFragment, Phantom};
pub use pins::{Holder, PinImage, fragment_frame, pin_directions};
pub use render::{Image16, RenderOptions, render};
pub use spectrum::Spectrum;
pub use triangulate::{Method, ShaftAxis, Triangulation, triangulate};
