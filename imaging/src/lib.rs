//! C-arm imaging for the Robossis twin, in stages that each import only the ones below them:
//!
//! - [`geometry`]: the C-arm's view geometry (pinhole or parallel, the marker frame) and the
//!   image sidecar;
//! - [`image`]: the 16-bit transmission image, its attenuation image and field, binary images;
//! - [`io`]: views as files, PNG and DICOM, written atomically;
//! - [`scene`]: what the X-rays cross: analytic bodies, closed meshes (the femur from its STL,
//!   cut at the fracture), materials, the phantom of fragments, soft tissue, coin and pins;
//! - [`render`]: synthetic radiographs: line integrals over a tube's spectrum, scatter, noise,
//!   blur and an image intensifier's distortion;
//! - [`calibrate`]: the intensifier's calibration-grid shot, the polynomial map fitted to it,
//!   and the correction of a view;
//! - [`detect`]: one view: the coin's pose (ellipse, outline synthesis, edge profiles), the
//!   fragments' centrelines and fracture ends, the pins, a scatter estimate, overlays;
//! - [`locate`]: two views: the shaft axes triangulated in the marker frame, the pins in 3D that
//!   fix each fragment's axial rotation, and the propagated uncertainty;
//! - [`register`]: each fragment's mesh, resampled as a CT would give it, posed in six degrees
//!   of freedom against both views (DRRs, gradient correlation, a joint Levenberg-Marquardt).
//!
//! No physics here. SI inside except where a name carries its unit (`_mm`, `_px`, `_deg`).

pub mod calibrate;
pub mod detect;
pub mod error;
pub mod geometry;
pub mod image;
pub mod io;
pub mod locate;
pub mod register;
pub mod render;
pub mod scene;

pub use detect::{
    Centreline, DetectOptions, Detection, EndReading, Holder, LoneFragment, MarkerDetection,
    PinImage, detect, detect_with,
};
pub use error::ImagingError;
pub use geometry::{MarkerSize, Projection, ProximalSide, ViewGeometry, ViewPose};
pub use image::Image16;
pub use locate::{Method, ShaftAxis, Triangulation, fragment_frame, pin_directions, triangulate};
pub use render::{Distortion, RenderOptions, Spectrum, render};
pub use scene::{
    Attenuator, CutFailure, FragmentShape, Material, MeshBody, MeshFragment, Phantom, TriangleMesh,
};
