//! What the X-rays cross, in the marker frame: analytic bodies and closed triangle meshes with
//! their materials, cut at the fracture, assembled into the phantom of a fracture (two
//! fragments, soft tissue, the coin and the pins). Takes the anatomy's poses and meshes, gives
//! a [`Scene`] for the renderer and its meshes for another renderer (gVXR).

pub mod assembly;
pub mod attenuation_data;
pub mod bodies;
pub mod materials;
pub mod mesh;
pub mod mesh_ops;
pub mod phantom;
pub mod scene_mesh;

pub use assembly::Scene;
pub use bodies::{Body, Cylinder, HalfSpace};
pub use materials::{Attenuator, Material, mu};
pub use mesh::{MeshBody, TriangleMesh, mesh_line_integrals};
pub use mesh_ops::CutFailure;
pub use phantom::{FragmentShape, MeshFragment, Phantom};
pub use scene_mesh::{SceneMesh, scene_meshes, stl_bytes_mm};
