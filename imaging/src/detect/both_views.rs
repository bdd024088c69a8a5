//! Detection in both views of a pair: each view on its own, then a view whose fragments overlap
//! in projection so that a fracture end shows no fall of the bone's attenuation is detected
//! again with the rows where the other view puts the ends.
//!
//! The C-arm turns about the marker's Y axis, which runs along the femur: a point's row changes
//! little between the views (exactly none in parallel projection), so the other view's end,
//! taken at the isocentre's depth, gives this view's row of it to within the depth's share of
//! the magnification. Such an end is only a start: registration reads the end from the bone.

use nalgebra::Point3;

use crate::detect::chain::{DetectOptions, Detection, Survey, survey};
use crate::error::ImagingError;
use crate::geometry::view::{ViewGeometry, ViewPose};
use crate::image::transmission::Image16;

/// Both views' detections (each with the first reason it failed), the second pass where one
/// view's fracture end was not found and the other view found both.
pub fn detect_both(
    views: [(&Image16, &ViewGeometry); 2],
    options: &DetectOptions,
) -> [Result<Detection, ImagingError>; 2] {
    detect_both_expecting(views, options, None)
}

/// As [`detect_both`], and where neither view shows a fracture end (a reduced fracture is one
/// shape in both), each view's ends at the rows where it projects `expected` (the proximal then
/// the distal fracture end, marker frame, m: where the robot has put them), through its coin's
/// pose.
pub fn detect_both_expecting(
    views: [(&Image16, &ViewGeometry); 2],
    options: &DetectOptions,
    expected: Option<[Point3<f64>; 2]>,
) -> [Result<Detection, ImagingError>; 2] {
    let (first, second) = rayon::join(
        || survey(views[0].0, views[0].1, options),
        || survey(views[1].0, views[1].1, options),
    );
    let mut surveys = [first, second];
    // The other view's ends where it found both, else where the robot has put them.
    for pass in [Hint::OtherView, Hint::Expected] {
        for k in 0..2 {
            let Ok(this) = &surveys[k] else { continue };
            let (Ok(marker), Err(error)) = (&this.marker, &this.fragments) else {
                continue;
            };
            if !matches!(
                error,
                ImagingError::NoFractureEnd { .. } | ImagingError::Fragments { found: 1 }
            ) {
                continue;
            }
            let rows = match pass {
                Hint::OtherView => {
                    let other = 1 - k;
                    let Ok(seen) = &surveys[other] else { continue };
                    let (Ok(seen_marker), Ok(seen_fragments)) = (&seen.marker, &seen.fragments)
                    else {
                        continue;
                    };
                    let ends = [seen_fragments.proximal.end_px, seen_fragments.distal.end_px];
                    end_rows(
                        (views[other].1, &seen_marker.pose, ends),
                        (views[k].1, &marker.pose),
                    )
                }
                Hint::Expected => expected.and_then(|ends| {
                    let row = |p: &Point3<f64>| marker.pose.project(views[k].1, p).map(|[_, y]| y);
                    Some([row(&ends[0])?, row(&ends[1])?])
                }),
            };
            let Some(rows) = rows else { continue };
            let hinted = DetectOptions {
                end_rows_px: Some(rows),
                ..*options
            };
            // The first reason stands when the second pass fails too.
            if let Ok(again) = survey(views[k].0, views[k].1, &hinted)
                && again.marker.is_ok()
                && again.fragments.is_ok()
            {
                surveys[k] = Ok(again);
            }
        }
    }
    surveys.map(|s| s.and_then(Survey::into_detection))
}

/// Where a view without a fracture end takes its ends' rows from.
#[derive(Clone, Copy)]
enum Hint {
    /// The other view's ends, at the isocentre's depth.
    OtherView,
    /// Where the robot has put them.
    Expected,
}

/// The rows (px) in the view `to` of the fracture ends `ends_px` (px) that the view `from` found:
/// each end's ray taken at the depth of the isocentre (where both central rays pass nearest
/// each other), projected.
pub fn end_rows(
    (from_geometry, from_pose, ends_px): (&ViewGeometry, &ViewPose, [[f64; 2]; 2]),
    (to_geometry, to): (&ViewGeometry, &ViewPose),
) -> Option<[f64; 2]> {
    let isocentre = isocentre((from_pose, from_geometry), (to, to_geometry))?;
    let row = |end_px: [f64; 2]| {
        let (o, d) = from_pose.ray(from_geometry, end_px[0], end_px[1]);
        let along = d.dot(&from_pose.w);
        if along.abs() < 1e-9 {
            return None;
        }
        let p = o + d * ((isocentre - o).dot(&from_pose.w) / along);
        Some(to.project(to_geometry, &p)?[1])
    };
    Some([row(ends_px[0])?, row(ends_px[1])?])
}
/// The point nearest both views' central rays (marker frame, m): the C-arm's isocentre, or
/// `None` when the rays are parallel.
fn isocentre(a: (&ViewPose, &ViewGeometry), b: (&ViewPose, &ViewGeometry)) -> Option<Point3<f64>> {
    let central = |(pose, g): (&ViewPose, &ViewGeometry)| {
        pose.ray(g, g.principal_point_px[0], g.principal_point_px[1])
    };
    let ((p, u), (q, v)) = (central(a), central(b));
    // Closest points p + s u and q + t v of two lines.
    let w = p - q;
    let (uu, uv, vv) = (u.dot(&u), u.dot(&v), v.dot(&v));
    let (uw, vw) = (u.dot(&w), v.dot(&w));
    let det = uu * vv - uv * uv;
    if det.abs() < 1e-9 {
        return None;
    }
    let s = (uv * vw - vv * uw) / det;
    let t = (uu * vw - uv * uw) / det;
    Some(Point3::from(
        0.5 * ((p + u * s).coords + (q + v * t).coords),
    ))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::geometry::view::Projection;

    #[test]
    fn an_end_seen_in_one_view_lands_on_its_own_row_in_the_other() {
        // Two views 100 deg apart about the isocentre, the ends 40 mm off the central rays'
        // crossing along Y and a few mm off it across. In parallel projection a point's row is
        // its Y alone: exact. In the cone beam, taking the isocentre's depth instead of the
        // point's (`delta` off along view a's central ray) moves it along a ray that climbs
        // `height / SOD` per metre, and changes its magnification in view b by about
        // `delta / SOD`: each moves the row by some `M height delta / SOD`, M the
        // magnification.
        let isocentre = Point3::new(0.05, -0.04, 0.01);
        for projection in [Projection::Parallel, Projection::Perspective] {
            let g = ViewGeometry::example(projection);
            let a = ViewPose::from_angle(&g, &isocentre, (-40f64).to_radians());
            let b = ViewPose::from_angle(&g, &isocentre, 60f64.to_radians());
            let ends = [
                isocentre + nalgebra::Vector3::new(0.005, -0.04, -0.003),
                isocentre + nalgebra::Vector3::new(-0.004, 0.04, 0.005),
            ];
            let seen = ends.map(|p| a.project(&g, &p).unwrap());
            let rows = end_rows((&g, &a, seen), (&g, &b)).unwrap();
            for (row, p) in rows.iter().zip(&ends) {
                let want = b.project(&g, p).unwrap()[1];
                let height = (p - isocentre).y.abs();
                let delta = (p - isocentre).dot(&a.w).abs();
                let allowed = match projection {
                    Projection::Parallel => 1e-9,
                    Projection::Perspective => {
                        2.0 * g.magnification() * height * delta / g.sod_m() / g.pitch_m()
                    }
                };
                assert!(
                    (row - want).abs() < allowed,
                    "{projection:?}: {row} against {want} (allowed {allowed})"
                );
            }
        }
    }
}
