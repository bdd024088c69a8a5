//! A fragment's anatomical frame on its own mesh, in the CT's patient coordinates: z along the
//! local shaft axis (pointing distally), the origin where that axis meets the fracture surface,
//! x towards the patient's anterior made orthogonal to it. The twin's anatomy defines its frames the same way on the intact
//! bone (`sim::anatomy::femur`).

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::detect::pins::Holder;
use crate::scene::mesh::TriangleMesh;

/// The width of the mesh across `axis` among its vertices whose height along it lies in
/// `[lo, hi]`, m (the largest extent along either principal direction across).
fn width_between(mesh: &TriangleMesh, axis: &Vector3<f64>, lo: f64, hi: f64) -> f64 {
    let across = axis
        .cross(&Vector3::x())
        .try_normalize(1e-6)
        .unwrap_or_else(|| axis.cross(&Vector3::y()).normalize());
    let other = axis.cross(&across);
    let (mut a, mut b) = (
        (f64::INFINITY, f64::NEG_INFINITY),
        (f64::INFINITY, f64::NEG_INFINITY),
    );
    for p in &mesh.vertices {
        let h = p.coords.dot(axis);
        if (lo..=hi).contains(&h) {
            let (u, v) = (p.coords.dot(&across), p.coords.dot(&other));
            a = (a.0.min(u), a.1.max(u));
            b = (b.0.min(v), b.1.max(v));
        }
    }
    (a.1 - a.0).max(b.1 - b.0).max(0.0)
}

/// Where the ray `o + t d` (t > 0) first leaves the closed mesh, `None` if it meets no triangle.
fn exit_along(mesh: &TriangleMesh, o: &Point3<f64>, d: &Vector3<f64>) -> Option<Point3<f64>> {
    let mut best: Option<f64> = None;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i]);
        let (e1, e2) = (b - a, c - a);
        let p = d.cross(&e2);
        let det = e1.dot(&p);
        if det.abs() < 1e-18 {
            continue;
        }
        let s = o - a;
        let u = s.dot(&p) / det;
        let q = s.cross(&e1);
        let v = d.dot(&q) / det;
        if u < 0.0 || v < 0.0 || u + v > 1.0 {
            continue;
        }
        let hit = e2.dot(&q) / det;
        if hit > 0.0 && best.is_none_or(|b| hit > b) {
            best = Some(hit);
        }
    }
    best.map(|t| o + d * t)
}

/// Most fits of a fragment's shaft axis, each across the last one's axis.
const MAX_REFITS: usize = 8;
/// A refit that turns the axis by less than this has converged, rad (a micro-radian: far below
/// what a voxel's steps over the fit length can show).
const REFIT_CONVERGED_RAD: f64 = 1e-6;

/// The anatomical frame of a femoral fragment's closed mesh (m), `mesh_from_fragment`: its
/// long axis is first the vertices' principal direction, then the shaft axis refitted across
/// itself until it holds; its fracture end is the narrower end (a
/// fragment's far end is the hip's or the knee's, wider than the shaft); the shaft axis is
/// fitted through the outlines' centroids over `fit_m` from the fracture end, leaving out
/// `face_m` at the end itself (the fracture surface's reach along the axis, where it is known;
/// `None`: a shaft's width, the reach of a cut up to atan(2), 63 deg, oblique); the origin is
/// where that axis leaves the mesh through the fracture surface; x is `anterior` (the patient's
/// anterior in the mesh's frame) made orthogonal to z.
/// `None` for a mesh without a long axis or shorter than the fit.
pub fn fragment_frame(
    mesh: &TriangleMesh,
    holder: Holder,
    (fit_m, face_m): (f64, Option<f64>),
    anterior: &Vector3<f64>,
) -> Option<Isometry3<f64>> {
    let n = mesh.vertices.len() as f64;
    let mean = mesh.vertices.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let scatter = mesh.vertices.iter().fold(Matrix3::zeros(), |m, p| {
        m + (p.coords - mean) * (p.coords - mean).transpose()
    });
    let eigen = scatter.symmetric_eigen();
    let mut long: Vector3<f64> = eigen.eigenvectors.column(eigen.eigenvalues.imax()).into();
    let (lo, hi) = mesh.extent_along(&long);
    let span = hi - lo;
    if span < 2.0 * fit_m {
        return None;
    }
    // The narrower end is the fracture's: make `long` point towards it.
    let end = 0.1 * span;
    if width_between(mesh, &long, lo, lo + end) < width_between(mesh, &long, hi - end, hi) {
        long = -long;
    }
    // The principal direction leans towards the hip's or the knee's mass: slice again across
    // the axis each fit gives, until the fit is the axis it was sliced across (the shaft's
    // own axis over the fit length, as the anatomy defines it on the intact femur).
    let mut fitted = None;
    for _ in 0..MAX_REFITS {
        let (lo, hi) = mesh.extent_along(&long);
        let face =
            face_m.unwrap_or_else(|| width_between(mesh, &long, hi - fit_m, hi - 0.5 * fit_m));
        let (from, to) = ((hi - fit_m - lo) / (hi - lo), (hi - face - lo) / (hi - lo));
        if !(0.0..1.0).contains(&from) || to <= from {
            return None;
        }
        let (point, axis) = mesh.shaft_axis(&long, from, to)?;
        let axis = if axis.dot(&long) < 0.0 { -axis } else { axis };
        let turned = axis.angle(&long);
        long = axis;
        fitted = Some((point, axis));
        if turned < REFIT_CONVERGED_RAD {
            break;
        }
    }
    let (point, axis) = fitted?;
    // z points distally: towards the fracture on the proximal fragment, away on the distal.
    let z = match holder {
        Holder::Proximal => axis,
        Holder::Distal => -axis,
    };
    let origin = exit_along(mesh, &point, &axis)?;
    let x = (anterior - z * z.dot(anterior)).try_normalize(1e-6)?;
    Some(Isometry3::from_parts(
        Translation3::from(origin.coords),
        UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, z.cross(&x), z])),
    ))
}
