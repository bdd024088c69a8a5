//! The registration's DRR and CT resampling against first principles: a cylinder's chords are
//! `2 sqrt(r^2 - d^2)` along rays at distance `d` from its axis, and a CT resampling of it must
//! keep its surface where it was to a fraction of a voxel.
#![allow(clippy::unwrap_used)]

mod common;

use std::sync::Arc;

use imaging::register::RigidBody;
use imaging::register::ct::resample;
use imaging::register::drr::{coarse_geometry, drr};
use imaging::{Projection, TriangleMesh, ViewPose};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// Radius, length and CT voxel of the test cylinder, m.
const R: f64 = 12e-3;
const LENGTH: f64 = 60e-3;
const VOXEL: f64 = 0.75e-3;

/// The largest distance of a CT vertex from the true side, away from the caps, m.
fn side_error(ct: &TriangleMesh) -> f64 {
    ct.vertices
        .iter()
        .filter(|p| p.z > 2.0 * VOXEL && p.z < LENGTH - 2.0 * VOXEL)
        .map(|p| (p.x.hypot(p.y) - R).abs())
        .fold(0.0, f64::max)
}

#[test]
fn a_ct_resampling_keeps_the_surface_within_its_voxels() {
    // Naive surface nets puts each vertex inside the cell whose edges the half-occupancy
    // surface crosses, so no vertex is further from the true surface than a cell's half
    // diagonal. Measured on this cylinder: 0.24 voxel at most (the occupancy, box-filtered, is
    // not linear along a cell's edge where the surface is inclined to the grid).
    let truth = TriangleMesh::cylinder(R, 0.0, LENGTH, 720, 2);
    let ct = resample(&truth, VOXEL, "cylinder").unwrap();
    let e = side_error(&ct);
    eprintln!("largest side error {:.4} voxel", e / VOXEL);
    assert!(e < 0.5 * 3f64.sqrt() * VOXEL, "{:.4} voxel", e / VOXEL);
}

#[test]
fn the_drr_of_a_ct_cylinder_gives_its_exact_chords() {
    // A cylinder along the marker's Y axis seen in parallel projection along Z: each coarse
    // pixel's DRR is the mean chord over its 2 x 2 rays. Against the exact chords at the same
    // rays, over the pixels whose rays pass within half a radius of the axis (away from the
    // caps): a surface within `e` of the truth moves a chord by at most `2 e / cos(30 deg)`.
    let truth = TriangleMesh::cylinder(R, 0.0, LENGTH, 720, 2);
    let ct = resample(&truth, VOXEL, "cylinder").unwrap();
    let bound = 2.0 * side_error(&ct) / (30f64.to_radians().cos());
    let body = RigidBody {
        parts: vec![(Arc::new(ct), 1.0)],
    };
    // Cylinder axis (its z) along marker Y, centred on the isocentre.
    let marker_from_body = Isometry3::from_parts(
        Translation3::new(0.0, -0.5 * LENGTH, 0.0),
        UnitQuaternion::rotation_between(&Vector3::z(), &Vector3::y()).unwrap(),
    );
    let fine = common::geometry(Projection::Parallel, 1);
    let geometry = coarse_geometry(&fine, 2);
    let pose = ViewPose::from_angle(&geometry, &Point3::origin(), 0.0);
    let values = drr(&body, &marker_from_body, &geometry, &pose);
    let w = geometry.width_px as usize;
    let chord = |x: f64| 2.0 * (R * R - x * x).max(0.0).sqrt();
    let (mut worst, mut compared) = (0.0f64, 0);
    for (k, value) in values.iter().enumerate() {
        let (i, j) = (k % w, k / w);
        // The 2 x 2 rays of the pixel: u at (i + 0.25) and (i + 0.75) coarse pixels.
        let us: Vec<f64> = [0.25, 0.75]
            .iter()
            .map(|f| (i as f64 + f - geometry.principal_point_px[0]) * geometry.pitch_m())
            .collect();
        let v = (j as f64 + 0.5 - geometry.principal_point_px[1]) * geometry.pitch_m();
        if us.iter().any(|u| u.abs() > 0.5 * R) || v.abs() > 0.5 * LENGTH - 3.0 * VOXEL {
            continue;
        }
        let exact = us.iter().map(|u| chord(*u)).sum::<f64>() / 2.0;
        worst = worst.max((value - exact).abs());
        compared += 1;
    }
    eprintln!(
        "{compared} pixels: worst chord error {:.4} mm against a bound of {:.4} mm",
        worst * 1e3,
        bound * 1e3
    );
    assert!(compared > 1000);
    assert!(
        worst <= bound,
        "{:.4} mm > {:.4} mm",
        worst * 1e3,
        bound * 1e3
    );
}
