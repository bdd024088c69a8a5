//! Mass properties of closed, outward-wound triangle meshes of uniform density: mass, centre of
//! mass and inertia tensor, exact for the polyhedron (signed tetrahedra from the origin; the
//! covariance of a tetrahedron with one vertex at the origin, as in Tonon 2004 and Blow &
//! Binstock's "How to find the inertia tensor"). Written here because the fragments' meshes are
//! ours and the sum is short; parry's `MassProperties::from_trimesh` needs a convex or a
//! decomposed shape.

use nalgebra::{Matrix3, Point3, Vector3};

use imaging::TriangleMesh;

/// Mass properties in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of mass, in the mesh's frame, m.
    pub p_com: Point3<f64>,
    /// Inertia tensor about the centre of mass, axes of the mesh's frame, kg·m².
    pub inertia_about_com_kg_m2: Matrix3<f64>,
}

/// First and second volume moments about the frame origin: volume m³, first moment m⁴,
/// covariance (∫ p pᵀ dV) m⁵.
fn moments(mesh: &TriangleMesh) -> (f64, Vector3<f64>, Matrix3<f64>) {
    // The canonical covariance of the tetrahedron (0, e1, e2, e3) of unit determinant.
    let canonical = Matrix3::new(2.0, 1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 2.0) / 120.0;
    let (mut volume, mut first, mut covariance) = (0.0, Vector3::zeros(), Matrix3::zeros());
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i].coords);
        let m = Matrix3::from_columns(&[a, b, c]);
        let det = m.determinant();
        volume += det / 6.0;
        first += (a + b + c) * (det / 24.0);
        covariance += m * canonical * m.transpose() * det;
    }
    (volume, first, covariance)
}

impl MassProperties {
    /// Of a closed mesh at `density_kg_per_m3`.
    pub fn of_mesh(mesh: &TriangleMesh, density_kg_per_m3: f64) -> Self {
        let (volume, first, covariance) = moments(mesh);
        let mass = density_kg_per_m3 * volume;
        let com = if volume.abs() > 0.0 {
            first / volume
        } else {
            Vector3::zeros()
        };
        // About the centre of mass: C_com = C - V c cᵀ; I = tr(C) 1 - C.
        let c = (covariance - com * com.transpose() * volume) * density_kg_per_m3;
        Self {
            mass_kg: mass,
            p_com: Point3::from(com),
            inertia_about_com_kg_m2: Matrix3::identity() * c.trace() - c,
        }
    }

    /// The inertia tensor about another point `p` (same axes), by the parallel-axis theorem.
    pub fn inertia_about(&self, p: &Point3<f64>) -> Matrix3<f64> {
        let d = self.p_com - p;
        self.inertia_about_com_kg_m2
            + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * self.mass_kg
    }

    /// The sum of two bodies (a negative mass subtracts one, as a canal of marrow in place of
    /// bone does).
    pub fn plus(&self, other: &Self) -> Self {
        let mass = self.mass_kg + other.mass_kg;
        let com = if mass.abs() > 0.0 {
            Point3::from(
                (self.p_com.coords * self.mass_kg + other.p_com.coords * other.mass_kg) / mass,
            )
        } else {
            self.p_com
        };
        Self {
            mass_kg: mass,
            p_com: com,
            inertia_about_com_kg_m2: self.inertia_about(&com) + other.inertia_about(&com),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A box of sides a, b, c centred at `offset`.
    fn cuboid(a: f64, b: f64, c: f64, offset: Vector3<f64>) -> TriangleMesh {
        TriangleMesh::cuboid([a, b, c]).transformed(&nalgebra::Isometry3::translation(
            offset.x, offset.y, offset.z,
        ))
    }

    #[test]
    fn box_matches_the_closed_form_off_the_origin() {
        let (a, b, c) = (0.03, 0.05, 0.11);
        let offset = Vector3::new(0.2, -0.07, 0.013);
        let m = cuboid(a, b, c, offset);
        assert!(m.is_closed());
        let p = MassProperties::of_mesh(&m, 1900.0);
        let mass = 1900.0 * a * b * c;
        assert!((p.mass_kg - mass).abs() < 1e-12 * mass);
        assert!((p.p_com.coords - offset).norm() < 1e-14);
        let expected = Matrix3::from_diagonal(&Vector3::new(
            mass * (b * b + c * c) / 12.0,
            mass * (a * a + c * c) / 12.0,
            mass * (a * a + b * b) / 12.0,
        ));
        assert!((p.inertia_about_com_kg_m2 - expected).norm() < 1e-10 * expected.norm());
    }

    #[test]
    fn plus_and_minus_cancel() {
        let m = cuboid(0.03, 0.05, 0.11, Vector3::new(0.01, 0.02, 0.03));
        let n = cuboid(0.01, 0.02, 0.04, Vector3::new(-0.01, 0.0, 0.05));
        let pm = MassProperties::of_mesh(&m, 1900.0);
        let pn = MassProperties::of_mesh(&n, 700.0);
        let back = pm.plus(&pn).plus(&MassProperties::of_mesh(&n, -700.0));
        assert!((back.mass_kg - pm.mass_kg).abs() < 1e-12);
        assert!((back.p_com - pm.p_com).norm() < 1e-12);
        assert!((back.inertia_about_com_kg_m2 - pm.inertia_about_com_kg_m2).norm() < 1e-12);
    }
}
