//! Two views to 3D: takes both views' detections and geometry, gives the shaft axes in the
//! marker frame (the paper's parallel method or the perspective one), each fragment's frame with
//! its axial rotation from the pins, and the standard uncertainties propagated from every
//! view's fit residuals.

pub mod pins;
pub mod triangulate;
pub mod uncertainty;

pub use pins::{fragment_frame, pin_direction, pin_directions};
pub use triangulate::{Method, ShaftAxis, Triangulation, triangulate};
pub use uncertainty::{
    AxisUncertainty, InputKind, MovedInput, TriangulationUncertainty, moved_inputs,
    moved_inputs_of, propagate,
};
