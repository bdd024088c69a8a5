//! The anatomy stage: takes an [`AnatomySpec`] (femur geometry or mesh, fracture, muscle tone,
//! pins), gives the immutable [`Anatomy`] every later stage shares: the femur and its
//! anatomical frames, the two fragments with their meshes and mass properties, the muscles that
//! span the break, and the alignment error that scores a reduction.

pub mod alignment;
pub mod femur;
pub mod fracture;
pub mod mass;
pub mod model;
pub mod muscles;
pub mod penetration;

pub use alignment::{AlignmentError, twist_about};
pub use femur::{
    CORTICAL_DENSITY_KG_PER_M3, FemurModel, FemurShape, FemurSpec, FragmentModel, TemplateSpec,
};
pub use fracture::Fracture;
pub use mass::MassProperties;
pub use model::{Anatomy, AnatomySpec, FemurGeometry, Fragment, PinSpec};
pub use muscles::{Muscle, MuscleOverride, MuscleSet, MuscleSpec, MuscleState};
