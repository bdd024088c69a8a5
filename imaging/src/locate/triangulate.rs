//! Two-view triangulation of the shaft axes: the paper's parallel method (eqs. 3-5, points of
//! equal Y in both views) and a perspective method (each centreline back-projects to a plane
//! through its source; the axis is the two planes' intersection).

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::detect::centreline::Centreline;
use crate::detect::chain::Detection;
use crate::error::ImagingError;
use crate::geometry::view::{Projection, ViewGeometry};

/// Which triangulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// The paper's: parallel projection, the paper's angle and scale, equal-Y points.
    Paper,
    /// Back-projected planes through each view's source, from the coin's pose fit.
    Perspective,
}

/// A shaft axis in the marker frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ShaftAxis {
    /// On the axis at the fracture end, m.
    pub point_in_marker: Point3<f64>,
    /// Unit, pointing distally.
    pub direction: Vector3<f64>,
}

/// Both axes and the relative pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Triangulation {
    /// The method used.
    pub method: Method,
    /// Hip-side fragment.
    pub proximal: ShaftAxis,
    /// Knee-side fragment.
    pub distal: ShaftAxis,
}

/// Smallest angle between the two views for a usable triangulation, rad.
const MIN_VIEW_SEPARATION_RAD: f64 = 0.0873;

impl ShaftAxis {
    /// The fragment frame: origin at the fracture end, z along the axis, x the marker's X made
    /// perpendicular (the axial rotation is not observable without pins).
    pub fn marker_from_fragment(&self) -> Isometry3<f64> {
        let z = self.direction;
        let x = (Vector3::x() - z * z.dot(&Vector3::x()))
            .try_normalize(1e-9)
            .unwrap_or_else(|| (Vector3::z() - z * z.dot(&Vector3::z())).normalize());
        let y = z.cross(&x);
        let rotation = UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, y, z]));
        Isometry3::from_parts(Translation3::from(self.point_in_marker.coords), rotation)
    }
}

impl Triangulation {
    /// `proximal_from_distal` from the two axes (axial rotation not measured).
    pub fn proximal_from_distal(&self) -> Isometry3<f64> {
        self.proximal.marker_from_fragment().inverse() * self.distal.marker_from_fragment()
    }
}

/// The point of the line `p + s d` closest to the ray `o + t r`.
pub(crate) fn closest_on_line_to_ray(
    p: &Point3<f64>,
    d: &Vector3<f64>,
    o: &Point3<f64>,
    r: &Vector3<f64>,
) -> Point3<f64> {
    // Minimise |p + s d - (o + t r)|.
    let w = p - o;
    let (a, b, c) = (d.dot(d), d.dot(r), r.dot(r));
    let (dd, e) = (d.dot(&w), r.dot(&w));
    let denom = a * c - b * b;
    let s = if denom.abs() < 1e-15 {
        0.0
    } else {
        (b * e - c * dd) / denom
    };
    p + d * s
}

fn perspective_axis(
    views: &[(&ViewGeometry, &Detection); 2],
    pick: fn(&Detection) -> &Centreline,
    name: &str,
) -> Result<ShaftAxis, ImagingError> {
    let mut planes = Vec::new();
    let mut end_rays = Vec::new();
    let mut far_rays = Vec::new();
    for (g, det) in views {
        let line = pick(det);
        let pose = &det.marker.pose;
        let (o1, d1) = pose.ray(g, line.end_px[0], line.end_px[1]);
        let (o2, d2) = pose.ray(g, line.far_px[0], line.far_px[1]);
        let normal = match g.projection {
            Projection::Perspective => d1.cross(&d2),
            Projection::Parallel => (o2 - o1).cross(&d1),
        };
        let normal = normal
            .try_normalize(1e-12)
            .ok_or_else(|| ImagingError::Degenerate {
                reason: format!("the {name} centreline has no length in one view"),
            })?;
        planes.push((normal, normal.dot(&o1.coords)));
        end_rays.push((o1, d1));
        far_rays.push((o2, d2));
    }
    let (n1, c1) = planes[0];
    let (n2, c2) = planes[1];
    let direction = n1.cross(&n2);
    let sin = direction.norm();
    if sin < 2f64.to_radians().sin() {
        return Err(ImagingError::Degenerate {
            reason: format!(
                "the {name} axis lies within {:.2} deg of the epipolar plane: its two back-projected planes barely intersect",
                sin.asin().to_degrees()
            ),
        });
    }
    let direction = direction / sin;
    // A point on both planes: the one nearest the first view's end ray origin.
    let m = Matrix3::from_rows(&[n1.transpose(), n2.transpose(), direction.transpose()]);
    let rhs = Vector3::new(c1, c2, direction.dot(&end_rays[0].0.coords));
    let point = Point3::from(m.lu().solve(&rhs).ok_or_else(|| ImagingError::Degenerate {
        reason: format!("the {name} planes are parallel"),
    })?);
    let ends: Vec<Point3<f64>> = end_rays
        .iter()
        .map(|(o, r)| closest_on_line_to_ray(&point, &direction, o, r))
        .collect();
    let fars: Vec<Point3<f64>> = far_rays
        .iter()
        .map(|(o, r)| closest_on_line_to_ray(&point, &direction, o, r))
        .collect();
    let end = Point3::from((ends[0].coords + ends[1].coords) * 0.5);
    let far = Point3::from((fars[0].coords + fars[1].coords) * 0.5);
    Ok(ShaftAxis {
        point_in_marker: end,
        direction: orient(direction, &far, &end, name),
    })
}

/// Point the axis distally: the proximal fragment runs from its far end to its fracture end,
/// the distal one from its fracture end to its far end.
fn orient(
    direction: Vector3<f64>,
    far: &Point3<f64>,
    end: &Point3<f64>,
    name: &str,
) -> Vector3<f64> {
    let along = if name == "proximal" {
        end - far
    } else {
        far - end
    };
    if along.dot(&direction) < 0.0 {
        -direction
    } else {
        direction
    }
}

fn paper_axis(
    views: &[(&ViewGeometry, &Detection); 2],
    pick: fn(&Detection) -> &Centreline,
    name: &str,
) -> Result<ShaftAxis, ImagingError> {
    // Per view: theta (signed), scale (mm/px), coin centre, and the centreline as u(v).
    let mut lines = Vec::new();
    for (g, det) in views {
        let m = &det.marker;
        let theta = f64::from(g.angle_sign) * m.theta_paper_deg.to_radians();
        let s = m.scale_mm_per_px * 1e-3;
        let c = m.ellipse.centre_px;
        let l = pick(det);
        let to_uv = |p: [f64; 2]| ((p[0] - c[0]) * s, (p[1] - c[1]) * s);
        let (u1, v1) = to_uv(l.end_px);
        let (u2, v2) = to_uv(l.far_px);
        if (v2 - v1).abs() < 1e-9 + 0.1 * (u2 - u1).abs() {
            return Err(ImagingError::Degenerate {
                reason: format!(
                    "the {name} centreline is nearly horizontal in an image: points of equal Y cannot be matched"
                ),
            });
        }
        let slope = (u2 - u1) / (v2 - v1);
        lines.push((theta, u1 - slope * v1, slope, v1, v2));
    }
    let (t1, t2) = (lines[0].0, lines[1].0);
    let det = (t1 - t2).sin();
    if det.abs() < MIN_VIEW_SEPARATION_RAD.sin() {
        return Err(ImagingError::Degenerate {
            reason: format!(
                "the views are {:.1} deg apart; at least {:.0} are needed",
                (t1 - t2).abs().to_degrees(),
                MIN_VIEW_SEPARATION_RAD.to_degrees()
            ),
        });
    }
    let point_at = |v: f64| {
        let u1 = lines[0].1 + lines[0].2 * v;
        let u2 = lines[1].1 + lines[1].2 * v;
        // u = X cos(theta) - Z sin(theta), solved for X and Z.
        let m = nalgebra::Matrix2::new(t1.cos(), -t1.sin(), t2.cos(), -t2.sin());
        let xz = m.lu().solve(&nalgebra::Vector2::new(u1, u2))?;
        Some(Point3::new(xz[0], -v, xz[1]))
    };
    let v_end = 0.5 * (lines[0].3 + lines[1].3);
    let v_far = 0.5 * (lines[0].4 + lines[1].4);
    let end = point_at(v_end).ok_or_else(|| ImagingError::Degenerate {
        reason: "singular view pair".into(),
    })?;
    let far = point_at(v_far).ok_or_else(|| ImagingError::Degenerate {
        reason: "singular view pair".into(),
    })?;
    let direction = (end - far)
        .try_normalize(1e-12)
        .ok_or_else(|| ImagingError::Degenerate {
            reason: format!("the {name} axis has no length"),
        })?;
    Ok(ShaftAxis {
        point_in_marker: end,
        direction: orient(direction, &far, &end, name),
    })
}

/// Triangulate both shafts from two detected views.
pub fn triangulate(
    views: [(&ViewGeometry, &Detection); 2],
    method: Method,
) -> Result<Triangulation, ImagingError> {
    let separation = (views[0].1.marker.theta_deg - views[1].1.marker.theta_deg)
        .abs()
        .to_radians();
    if separation < MIN_VIEW_SEPARATION_RAD {
        return Err(ImagingError::Degenerate {
            reason: format!(
                "the views are {:.1} deg apart; at least {:.0} are needed",
                separation.to_degrees(),
                MIN_VIEW_SEPARATION_RAD.to_degrees()
            ),
        });
    }
    let axis = match method {
        Method::Paper => paper_axis,
        Method::Perspective => perspective_axis,
    };
    Ok(Triangulation {
        method,
        proximal: axis(&views, |d| &d.proximal, "proximal")?,
        distal: axis(&views, |d| &d.distal, "distal")?,
    })
}
