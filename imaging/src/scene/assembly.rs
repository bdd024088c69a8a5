//! A scene: every body the X-rays cross, analytic and meshed, and the line integral through it.

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use crate::scene::bodies::Body;

/// The bodies of one scene.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Scene {
    /// All analytic bodies; their line integrals add.
    pub bodies: Vec<Body>,
    /// Surface-mesh bodies (rendered by splatting, see [`crate::scene::mesh`]); they add too.
    #[serde(skip)]
    pub meshes: Vec<crate::scene::mesh::MeshBody>,
}

impl Scene {
    /// The line integral of attenuation at the reference energy along a ray (unit direction),
    /// dimensionless.
    pub fn line_integral(&self, o: &Point3<f64>, d: &Vector3<f64>) -> f64 {
        let mut total = 0.0;
        self.for_each_chord(o, d, |k, shell, hollow| {
            let body = &self.bodies[k];
            total +=
                body.attenuation.mu_per_m() * shell + body.inner_attenuation.mu_per_m() * hollow;
        });
        total
    }

    /// Calls `f(body, shell, hollow)` for every body the ray (unit direction) crosses, with the
    /// lengths inside its shell (or solid) and inside its hollow, m.
    pub fn for_each_chord(
        &self,
        o: &Point3<f64>,
        d: &Vector3<f64>,
        mut f: impl FnMut(usize, f64, f64),
    ) {
        for (k, body) in self.bodies.iter().enumerate() {
            let shape = &body.shape;
            if !shape.may_hit(o, d) {
                continue;
            }
            let outer = shape.chord(o, d, shape.radius);
            if outer == 0.0 {
                continue;
            }
            let inner = shape.chord(o, d, shape.inner_radius);
            f(k, outer - inner, inner);
        }
    }
}
