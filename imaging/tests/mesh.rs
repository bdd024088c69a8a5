//! Surface-mesh bodies against the analytic ones: a finely faceted cylinder, cut obliquely,
//! renders the same line integrals as the exact cylinder; open meshes are refused; inward
//! winding is turned outward; the femur's shaft axis is found.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::fmt::Write as _;
use std::sync::Arc;

use imaging::scene::mesh_line_integrals;
use imaging::scene::{Body, Cylinder, HalfSpace, Scene};
use imaging::{ImagingError, MeshBody, Projection, TriangleMesh, ViewPose};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// An ASCII STL of a closed cylinder along z from 0 to `length`, `segments` facets around.
fn cylinder_stl(radius: f64, length: f64, segments: usize, inward: bool) -> String {
    let p = |k: usize, z: f64| {
        let a = std::f64::consts::TAU * (k % segments) as f64 / segments as f64;
        [radius * a.cos(), radius * a.sin(), z]
    };
    let mut tris = Vec::new();
    for k in 0..segments {
        let (a0, a1) = (p(k, 0.0), p(k + 1, 0.0));
        let (b0, b1) = (p(k, length), p(k + 1, length));
        tris.push([a0, a1, b1]);
        tris.push([a0, b1, b0]);
        tris.push([[0.0, 0.0, 0.0], a1, a0]);
        tris.push([[0.0, 0.0, length], b0, b1]);
    }
    let mut s = String::from("solid cylinder\n");
    for mut t in tris {
        if inward {
            t.swap(1, 2);
        }
        s.push_str("  facet normal 0 0 0\n    outer loop\n");
        for v in t {
            let _ = writeln!(s, "      vertex {:e} {:e} {:e}", v[0], v[1], v[2]);
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    s.push_str("endsolid cylinder\n");
    s
}

#[test]
fn a_faceted_cut_cylinder_renders_as_the_exact_one() {
    let (radius, length) = (0.0135, 0.2);
    let mesh = Arc::new(
        TriangleMesh::from_stl(cylinder_stl(radius, length, 256, false).as_bytes(), "test")
            .unwrap(),
    );
    // Along -Y through the isocentre region, tilted a little, cut by an oblique plane.
    let pose_in_marker = Isometry3::from_parts(
        Translation3::new(0.05, -0.12, 0.01),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -1.45),
    );
    let axis = pose_in_marker.rotation * Vector3::z();
    let cut = HalfSpace {
        point: pose_in_marker * Point3::new(0.0, 0.0, 0.12),
        normal: (axis + Vector3::new(0.4, 0.0, 0.3)).normalize(),
    };
    let mesh_body = MeshBody {
        name: "mesh".into(),
        mesh,
        marker_from_mesh: pose_in_marker,
        cuts: vec![cut],
        attenuation: imaging::Attenuator::flat(1.0),
    };
    let exact = Scene {
        bodies: vec![Body {
            name: "exact".into(),
            shape: Cylinder {
                base: pose_in_marker * Point3::origin(),
                axis,
                length,
                radius,
                inner_radius: 0.0,
                cuts: vec![cut],
            },
            attenuation: imaging::Attenuator::flat(1.0),
            inner_attenuation: imaging::Attenuator::NONE,
        }],
        meshes: Vec::new(),
    };
    for projection in [Projection::Perspective, Projection::Parallel] {
        let mut geometry = common::geometry(projection, 1);
        geometry.width_px = 256;
        geometry.height_px = 256;
        geometry.principal_point_px = [128.0, 128.0];
        geometry.pixel_pitch_mm = 1.2;
        let pose = ViewPose::from_angle(&geometry, &common::isocenter(), 0.5);
        let splat = mesh_line_integrals(
            std::slice::from_ref(&mesh_body),
            &[1.0],
            &geometry,
            &pose,
            2,
        );
        let (mut worst, mut covered) = (0.0f64, 0);
        for gy in 0..512 {
            for gx in 0..512 {
                let (o, d) = pose.ray(&geometry, (gx as f64 + 0.5) / 2.0, (gy as f64 + 0.5) / 2.0);
                let want = exact.line_integral(&o, &d);
                let got = splat[gy * 512 + gx];
                // Away from the silhouette, where facets and circle differ by a sliver.
                if want > 0.1 * 2.0 * radius {
                    covered += 1;
                    worst = worst.max((got - want).abs());
                }
            }
        }
        assert!(
            covered > 2000,
            "{projection:?}: {covered} rays through the body"
        );
        // A 256-gon's chords are within 1 - cos(pi / 256) of the circle's (about 0.01 mm here).
        assert!(
            worst < 2e-4,
            "{projection:?}: worst difference {:.3e} m",
            worst
        );
    }
}

#[test]
fn inward_winding_is_turned_outward_and_open_meshes_are_refused() {
    let outward =
        TriangleMesh::from_stl(cylinder_stl(0.01, 0.1, 32, false).as_bytes(), "o").unwrap();
    let inward = TriangleMesh::from_stl(cylinder_stl(0.01, 0.1, 32, true).as_bytes(), "i").unwrap();
    assert!(outward.volume_m3() > 0.0);
    assert!((inward.volume_m3() - outward.volume_m3()).abs() < 1e-12);
    // Drop one facet: the surface is open.
    let text = cylinder_stl(0.01, 0.1, 32, false);
    let facet = text.find("  facet").unwrap();
    let next = text[facet + 1..].find("  facet").unwrap() + facet + 1;
    let open = format!("{}{}", &text[..facet], &text[next..]);
    match TriangleMesh::from_stl(open.as_bytes(), "open.stl") {
        Err(ImagingError::BadMesh { origin, problem }) => {
            assert_eq!(origin, "open.stl");
            assert!(problem.contains("not closed"), "{problem}");
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        TriangleMesh::from_stl(b"not an stl", "junk"),
        Err(ImagingError::BadMesh { .. })
    ));
}

#[test]
fn the_shaft_axis_of_a_cylinder_is_its_axis() {
    let mesh =
        TriangleMesh::from_stl(cylinder_stl(0.0135, 0.4, 64, false).as_bytes(), "c").unwrap();
    let (point, direction) = mesh.shaft_axis(&Vector3::z(), 0.25, 0.75).unwrap();
    assert!(direction.angle(&Vector3::z()) < 1e-9, "{direction}");
    assert!(point.coords.xy().norm() < 1e-9, "{point}");
}
