//! A phantom and C-arm set-up shared by the imaging tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, missing_docs)]

use imaging::{FragmentShape, MarkerSize, Phantom, Projection, ViewGeometry};
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};

pub fn geometry(projection: Projection, angle_sign: i8) -> ViewGeometry {
    ViewGeometry {
        field_of_view_diameter_mm: Some(300.0),
        angle_sign,
        ..ViewGeometry::example(projection)
    }
}

/// The isocentre (at the fracture) in the marker frame: the coin sits 55 mm beside the femur
/// axis and 50 mm proximal of the fracture, on the thigh's smooth shadow, clear of both
/// fragments for any displacement up to 30 mm of overlap and 25 mm across.
pub fn isocenter() -> Point3<f64> {
    Point3::new(0.055, -0.05, 0.0)
}

/// The proximal fragment frame in the marker frame: z (distal) along -Y, x (anterior) along Z.
pub fn marker_from_proximal() -> Isometry3<f64> {
    let z = -Vector3::y();
    let x = Vector3::z();
    let y = z.cross(&x);
    Isometry3::from_parts(
        Translation3::from(isocenter().coords),
        UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, y, z])),
    )
}

/// `proximal_from_distal` = Trans(tx, ty, -overlap) Rx Ry Rz.
pub fn displacement(overlap: f64, t: [f64; 2], ang: [f64; 2], rot: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], -overlap),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), ang[0])
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), ang[1])
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rot),
    )
}

pub fn phantom(proximal_from_distal: &Isometry3<f64>) -> Phantom {
    let mp = marker_from_proximal();
    let md = mp * proximal_from_distal;
    let zp = mp.rotation * Vector3::z();
    let zd = md.rotation * Vector3::z();
    Phantom {
        fragments: [
            FragmentShape {
                end_in_marker: Point3::from(mp.translation.vector),
                into_fragment: -zp,
                length_m: 0.256,
                cut_normal: zp,
            },
            FragmentShape {
                end_in_marker: Point3::from(md.translation.vector),
                into_fragment: zd,
                length_m: 0.194,
                cut_normal: -zd,
            },
        ],
        outer_radius_m: 0.0135,
        canal_radius_m: 0.0055,
        thigh_axis: (isocenter(), -Vector3::y()),
        thigh_radius_m: 0.075,
        thigh_length_m: 0.5,
        marker: MarkerSize {
            diameter_mm: 24.26,
            thickness_mm: 1.75,
            tilt_deg: 0.0,
        },
        pins: Vec::new(),
        mesh: None,
    }
}

/// A perspective view of `scene` at `theta_deg` about the C-arm axis (the sign gives the
/// sidecar's angle sign), rendered with noise seed `seed`: its geometry and image.
pub fn perspective_view(
    scene: &imaging::scene::Scene,
    theta_deg: f64,
    seed: u64,
) -> (ViewGeometry, imaging::Image16) {
    let g = geometry(
        Projection::Perspective,
        if theta_deg < 0.0 { -1 } else { 1 },
    );
    let pose = imaging::ViewPose::from_angle(&g, &isocenter(), theta_deg.to_radians());
    let options = imaging::RenderOptions {
        seed,
        ..imaging::RenderOptions::default()
    };
    let image = imaging::render(scene, &g, &pose, &options);
    (g, image)
}
