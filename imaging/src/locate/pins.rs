//! The half-pins in 3D: each fragment's pins paired between the two views by their place along
//! its triangulated axis, the direction they point across the shaft, and the fragment frame that
//! direction fixes (its rotation about its own axis).
//!
//! A pin through a shaft lies in a plane perpendicular to the shaft, which is (nearly) an
//! epipolar plane of two views turned about the C-arm axis: the two back-projected planes of
//! its image line are the same plane, so its direction cannot be had the way a shaft's is. Its
//! tip, a point, triangulates fine from two rays; the direction is from the shaft axis to it.

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::detect::chain::Detection;
use crate::detect::pins::{Holder, PinImage};
use crate::geometry::view::ViewGeometry;
use crate::locate::triangulate::{ShaftAxis, Triangulation};

/// The closest point between two rays, halfway between them; `None` for parallel rays.
fn meet(
    o1: &Point3<f64>,
    d1: &Vector3<f64>,
    o2: &Point3<f64>,
    d2: &Vector3<f64>,
) -> Option<Point3<f64>> {
    let w = o1 - o2;
    let (a, b, c) = (d1.dot(d1), d1.dot(d2), d2.dot(d2));
    let (d, e) = (d1.dot(&w), d2.dot(&w));
    let denom = a * c - b * b;
    if denom.abs() < 1e-12 * a * c {
        return None;
    }
    let s = (b * e - c * d) / denom;
    let t = (a * e - b * d) / denom;
    Some(Point3::from(
        ((o1 + d1 * s).coords + (o2 + d2 * t).coords) * 0.5,
    ))
}

/// Where along `axis` (m from its point, marker frame) the ray through image point `px` of a
/// view passes closest to it; `None` for a ray along the axis.
fn along_axis(view: (&ViewGeometry, &Detection), axis: &ShaftAxis, px: [f64; 2]) -> Option<f64> {
    let (g, det) = view;
    let (o, d) = det.marker.pose.ray(g, px[0], px[1]);
    let (p, a) = (axis.point_in_marker, axis.direction);
    let w = o - p;
    let (dd, da, aa) = (d.dot(&d), d.dot(&a), a.dot(&a));
    let denom = dd * aa - da * da;
    if denom.abs() < 1e-12 * dd * aa {
        return None;
    }
    Some((dd * a.dot(&w) - da * d.dot(&w)) / denom)
}

/// The pins of one fragment seen in both views, paired: each pin's base is placed along the
/// shaft's 3D axis, and two pins pair when each is the other's nearest and they lie within
/// their two widths of each other (m along the axis). A pin seen in one view alone (seen
/// end-on in the other, its image too round to give a segment) is left out, not paired with a
/// neighbour.
fn paired<'a>(
    views: [(&ViewGeometry, &'a Detection); 2],
    axis: &ShaftAxis,
    holder: Holder,
) -> Vec<[&'a PinImage; 2]> {
    let placed: Vec<Vec<(f64, f64, &PinImage)>> = views
        .iter()
        .map(|&(g, det)| {
            let m_per_px = 1e-3 * g.pixel_pitch_mm / g.magnification();
            det.pins
                .iter()
                .filter(|p| p.holder == holder)
                .filter_map(|p| {
                    let t = along_axis((g, det), axis, p.base_px)?;
                    Some((t, 2.0 * p.half_width_px * m_per_px, p))
                })
                .collect()
        })
        .collect();
    let nearest = |t: f64, among: &[(f64, f64, &PinImage)]| {
        among
            .iter()
            .enumerate()
            .min_by(|a, b| (a.1.0 - t).abs().total_cmp(&(b.1.0 - t).abs()))
            .map(|(k, _)| k)
    };
    let mut out = Vec::new();
    for (i, a) in placed[0].iter().enumerate() {
        let Some(j) = nearest(a.0, &placed[1]) else {
            continue;
        };
        let b = &placed[1][j];
        if nearest(b.0, &placed[0]) == Some(i) && (a.0 - b.0).abs() < a.1 + b.1 {
            out.push([a.2, b.2]);
        }
    }
    out
}

/// For one fragment: the mean unit direction (marker frame), perpendicular to its axis, from
/// the axis to its pins' tips, triangulated from two views; pins are paired between the views
/// by their place along the shaft ([`paired`]). `None` when no pin is seen in both views.
pub fn pin_direction(
    views: [(&ViewGeometry, &Detection); 2],
    axis: &ShaftAxis,
    holder: Holder,
) -> Option<Vector3<f64>> {
    let pairs = paired(views, axis, holder);
    if pairs.is_empty() {
        return None;
    }
    let a = axis.direction;
    let mut sum = Vector3::zeros();
    for [p1, p2] in pairs {
        let pair = [(views[0], p1), (views[1], p2)];
        // The image's far end is the silhouette of the pin's end cap, a disk across the pin:
        // it reaches past the pin's axis by the pin's radius times the sine of the angle between
        // the pin and the image plane. Triangulate once, take that angle, pull each image tip
        // back by it, and triangulate again.
        let mut tips = [p1.tip_px, p2.tip_px];
        let mut across = None;
        for _ in 0..2 {
            let rays: Vec<_> = pair
                .iter()
                .zip(&tips)
                .map(|(((g, det), _), tip)| det.marker.pose.ray(g, tip[0], tip[1]))
                .collect();
            let tip = meet(&rays[0].0, &rays[0].1, &rays[1].0, &rays[1].1)?;
            let from_axis = tip - axis.point_in_marker;
            let u = (from_axis - a * a.dot(&from_axis)).try_normalize(1e-9)?;
            across = Some(u);
            for (k, (((_, _), pin), ray)) in pair.iter().zip(&rays).enumerate() {
                let sine = u.dot(&ray.1).abs();
                let (base, seen) = (pin.base_px, pin.tip_px);
                let length = (seen[0] - base[0]).hypot(seen[1] - base[1]).max(1e-9);
                let back = pin.half_width_px * sine / length;
                tips[k] = [
                    seen[0] - (seen[0] - base[0]) * back,
                    seen[1] - (seen[1] - base[1]) * back,
                ];
            }
        }
        sum += across?;
    }
    let a = axis.direction;
    (sum - a * a.dot(&sum)).try_normalize(1e-9)
}

/// The pins' directions of both fragments (proximal, distal; unit, marker frame), where both
/// views show them.
pub fn pin_directions(
    views: [(&ViewGeometry, &Detection); 2],
    triangulation: &Triangulation,
) -> [Option<Vector3<f64>>; 2] {
    [
        pin_direction(views, &triangulation.proximal, Holder::Proximal),
        pin_direction(views, &triangulation.distal, Holder::Distal),
    ]
}

/// A fragment's frame in the marker frame from its axis and its pins' direction across it, the
/// pins pointing at `pin_angle_rad` about z from the frame's x: z along the axis (distally),
/// origin at the fracture end.
pub fn fragment_frame(axis: &ShaftAxis, pin: &Vector3<f64>, pin_angle_rad: f64) -> Isometry3<f64> {
    let z = axis.direction;
    let x = pin * pin_angle_rad.cos() - z.cross(pin) * pin_angle_rad.sin();
    let y = z.cross(&x);
    Isometry3::from_parts(
        Translation3::from(axis.point_in_marker.coords),
        UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, y, z])),
    )
}
