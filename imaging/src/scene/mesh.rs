//! Surface-mesh bodies for the renderer: a closed triangle mesh (STL, read with `stl_io`), posed
//! in the marker frame and cut by half-spaces, and the length each ray of a view travels inside
//! it.
//!
//! For a closed, outward-wound mesh the length inside along a ray `o + t d` is the sum over the
//! triangles it crosses of `sign(n . d) t` (exits minus entries), and inside a half-space
//! interval `[lo, hi]` of the ray it is the same sum with `t` clamped to the interval. So the
//! order of the crossings never matters, and a view is rendered by splatting each projected
//! triangle onto the detector's sample grid (no acceleration structure; written here because no
//! crate does this clipped-length splatting).

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use crate::error::ImagingError;
use crate::geometry::view::{ViewGeometry, ViewPose};
use crate::scene::bodies::HalfSpace;

/// A closed triangle mesh with outward winding, in its own frame, m.
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleMesh {
    /// Vertices, m.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[usize; 3]>,
}

/// A mesh body of a scene: where the mesh is, what cuts it, and its attenuation.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshBody {
    /// Name, for the truth sidecar.
    pub name: String,
    /// The mesh (shared between views and fragments).
    pub mesh: std::sync::Arc<TriangleMesh>,
    /// The mesh's pose in the marker frame.
    pub marker_from_mesh: Isometry3<f64>,
    /// Half-spaces (marker frame) the body is cut to, each keeping its inside.
    pub cuts: Vec<HalfSpace>,
    /// What it adds over the displaced medium.
    pub attenuation: crate::scene::materials::Attenuator,
}

impl TriangleMesh {
    /// Read an STL file (ASCII or binary). Units are taken as metres. The mesh must be closed
    /// (every edge shared by exactly two triangles, once in each direction); its winding is
    /// made outward (positive volume).
    pub fn from_stl(bytes: &[u8], origin: &str) -> Result<Self, ImagingError> {
        Self::read_stl(bytes, origin, true)
    }

    /// Read an STL file as [`TriangleMesh::from_stl`] does, but allow edges shared by more than
    /// two triangles as long as every edge is crossed as often in each direction (a closed,
    /// consistently wound surface that touches itself, as marching cubes and surface nets
    /// can give): enough for line integrals and registration, not for plane cuts.
    pub fn from_stl_closed(bytes: &[u8], origin: &str) -> Result<Self, ImagingError> {
        Self::read_stl(bytes, origin, false)
    }

    fn read_stl(bytes: &[u8], origin: &str, manifold: bool) -> Result<Self, ImagingError> {
        let bad = |problem: String| ImagingError::BadMesh {
            origin: origin.to_string(),
            problem,
        };
        let mesh = stl_io::read_stl(&mut std::io::Cursor::new(bytes))
            .map_err(|e| bad(format!("not a readable STL file: {e}")))?;
        let vertices: Vec<Point3<f64>> = mesh
            .vertices
            .iter()
            .map(|v| Point3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])))
            .collect();
        if vertices
            .iter()
            .any(|p| !p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(bad("a vertex is not a finite number".into()));
        }
        let triangles: Vec<[usize; 3]> = mesh
            .faces
            .iter()
            .map(|f| f.vertices)
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect();
        if triangles.len() < 4 {
            return Err(bad(format!(
                "{} triangles: a closed surface needs at least 4",
                triangles.len()
            )));
        }
        let mut out = Self {
            vertices,
            triangles,
        };
        out.check_closed(manifold).map_err(bad)?;
        let volume = out.volume_m3();
        if volume.abs() < 1e-12 {
            return Err(bad("the surface encloses no volume".into()));
        }
        if volume < 0.0 {
            for t in &mut out.triangles {
                t.swap(1, 2);
            }
        }
        Ok(out)
    }

    /// Whether every edge is shared by exactly two triangles, once in each direction.
    pub fn is_closed(&self) -> bool {
        self.check_closed(true).is_ok()
    }

    /// Every edge must be crossed as often in each direction (a closed, consistently wound
    /// surface) and, if `manifold`, by exactly two triangles.
    fn check_closed(&self, manifold: bool) -> Result<(), String> {
        // Per undirected edge: (uses, direction balance).
        let mut edges: HashMap<(usize, usize), (u32, i32)> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let e = edges.entry((a.min(b), a.max(b))).or_insert((0, 0));
                e.0 += 1;
                e.1 += if a < b { 1 } else { -1 };
            }
        }
        let open = edges
            .values()
            .filter(|(n, d)| *n < 2 || *d != 0 || (!manifold && n % 2 != 0))
            .count();
        let shared = edges.values().filter(|(n, _)| *n > 2).count();
        if manifold && shared > 0 {
            return Err(format!(
                "the surface is not manifold: {shared} of {} edges are shared by more than two triangles",
                edges.len()
            ));
        }
        if open > 0 {
            return Err(format!(
                "the surface is not closed or not consistently wound: {open} of {} edges are open",
                edges.len()
            ));
        }
        Ok(())
    }

    /// Enclosed volume, m^3 (negative for inward winding).
    pub fn volume_m3(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i].coords);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    /// The smallest and largest of `p . along` over the vertices, m (`along` unit).
    pub fn extent_along(&self, along: &Vector3<f64>) -> (f64, f64) {
        self.vertices
            .iter()
            .map(|p| p.coords.dot(along))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), h| {
                (a.min(h), b.max(h))
            })
    }

    /// The shaft axis of a long bone: the least-squares line through the centroids of the
    /// mesh's outlines in 20 planes perpendicular to `along`, evenly between the fractions
    /// `from` and `to` of its extent along `along` (0 at the minimum). A point on it and its
    /// unit direction (pointing along `along`); `None` for a degenerate mesh.
    pub fn shaft_axis(
        &self,
        along: &Vector3<f64>,
        from: f64,
        to: f64,
    ) -> Option<(Point3<f64>, Vector3<f64>)> {
        let along = along.try_normalize(1e-12)?;
        let heights: Vec<f64> = self.vertices.iter().map(|p| p.coords.dot(&along)).collect();
        let (lo, hi) = self.extent_along(&along);
        let planes = 20;
        let mut centroids = Vec::new();
        for s in 0..planes {
            let level = lo + (hi - lo) * (from + (to - from) * (s as f64 + 0.5) / planes as f64);
            // The outline: where each triangle crosses the plane, a segment; its centroid is
            // the length-weighted mean of the segments' midpoints.
            let (mut sum, mut total) = (Vector3::zeros(), 0.0);
            for t in &self.triangles {
                let mut ends = Vec::with_capacity(2);
                for k in 0..3 {
                    let (i, j) = (t[k], t[(k + 1) % 3]);
                    let (hi_, hj) = (heights[i] - level, heights[j] - level);
                    if (hi_ < 0.0) != (hj < 0.0) {
                        let f = hi_ / (hi_ - hj);
                        ends.push(
                            self.vertices[i].coords
                                + (self.vertices[j].coords - self.vertices[i].coords) * f,
                        );
                    }
                }
                if let [a, b] = ends[..] {
                    let length = (b - a).norm();
                    sum += (a + b) * (0.5 * length);
                    total += length;
                }
            }
            if total > 0.0 {
                centroids.push(sum / total);
            }
        }
        if centroids.len() < 2 {
            return None;
        }
        let mean = centroids.iter().sum::<Vector3<f64>>() / centroids.len() as f64;
        let scatter = centroids.iter().fold(nalgebra::Matrix3::zeros(), |m, c| {
            m + (c - mean) * (c - mean).transpose()
        });
        let eigen = scatter.symmetric_eigen();
        let k = eigen.eigenvalues.imax();
        let mut direction = eigen.eigenvectors.column(k).into_owned();
        if direction.dot(&along) < 0.0 {
            direction = -direction;
        }
        Some((Point3::from(mean), direction))
    }
}

/// The ray parameter interval inside every half-space, `None` when empty.
fn cut_interval(cuts: &[HalfSpace], o: &Point3<f64>, d: &Vector3<f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for c in cuts {
        let dn = c.normal.dot(d);
        let s = c.normal.dot(&(o - c.point));
        if dn.abs() < 1e-15 {
            if s > 0.0 {
                return None;
            }
            continue;
        }
        let t = -s / dn;
        if dn > 0.0 {
            hi = hi.min(t);
        } else {
            lo = lo.max(t);
        }
    }
    (lo < hi).then_some((lo, hi))
}

/// Whether an edge from `a` to `b` of a counter-clockwise (positive-area) triangle owns the
/// samples on it (the top-left rule, so that shared edges count once).
fn owns_edge(a: [f64; 2], b: [f64; 2]) -> bool {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    dy < 0.0 || (dy == 0.0 && dx > 0.0)
}

fn edge(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Sum of `weight x length inside` (weight per body, 1/m; a zero weight skips the body) of the
/// mesh bodies, for every ray of the view's sample grid (`samples` rays per pixel along each
/// axis; row-major, `width * samples` per row).
pub fn mesh_line_integrals(
    bodies: &[MeshBody],
    weights: &[f64],
    geometry: &ViewGeometry,
    pose: &ViewPose,
    samples: u32,
) -> Vec<f64> {
    let n = samples.max(1) as usize;
    let (w, h) = (
        geometry.width_px as usize * n,
        geometry.height_px as usize * n,
    );
    let mut out = vec![0.0; w * h];
    if bodies.is_empty() {
        return out;
    }
    // Each projected triangle: 2D vertices in sample units (counter-clockwise), the 3D plane,
    // the body.
    struct Projected {
        p: [[f64; 2]; 3],
        a: Point3<f64>,
        normal: Vector3<f64>,
        body: usize,
        rows: (usize, usize),
    }
    let mut projected = Vec::new();
    // Pixel coordinates to sample units: sample k sits at (k + 0.5) / n pixels.
    let to_samples = |p: [f64; 2]| [p[0] * n as f64 - 0.5, p[1] * n as f64 - 0.5];
    for (b, body) in bodies.iter().enumerate() {
        if weights.get(b).copied().unwrap_or(0.0) == 0.0 {
            continue;
        }
        // Each vertex posed and projected once, not once per triangle it belongs to.
        let posed: Vec<Point3<f64>> = body
            .mesh
            .vertices
            .iter()
            .map(|v| body.marker_from_mesh * v)
            .collect();
        let seen: Vec<Option<[f64; 2]>> = posed
            .iter()
            .map(|v| pose.project(geometry, v).map(to_samples))
            .collect();
        for t in &body.mesh.triangles {
            let (Some(p0), Some(p1), Some(p2)) = (seen[t[0]], seen[t[1]], seen[t[2]]) else {
                continue;
            };
            let v = t.map(|i| posed[i]);
            let mut p = [p0, p1, p2];
            let area = edge(p[0], p[1], p[2]);
            if area.abs() < 1e-12 {
                continue; // seen edge-on
            }
            if area < 0.0 {
                p.swap(1, 2);
            }
            let ys = [p[0][1], p[1][1], p[2][1]];
            let ymin = ys
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min)
                .ceil()
                .max(0.0);
            let ymax = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max).floor();
            if ymax < 0.0 || ymin > (h - 1) as f64 {
                continue;
            }
            projected.push(Projected {
                p,
                a: v[0],
                normal: (v[1] - v[0]).cross(&(v[2] - v[0])),
                body: b,
                rows: (ymin as usize, (ymax as usize).min(h - 1)),
            });
        }
    }
    // Each row's triangles, in the triangles' order (so each sample's sum is the same as over
    // all triangles in turn).
    let mut by_row: Vec<Vec<u32>> = vec![Vec::new(); h];
    for (k, t) in projected.iter().enumerate() {
        for list in &mut by_row[t.rows.0..=t.rows.1] {
            list.push(k as u32);
        }
    }
    out.par_chunks_mut(w).enumerate().for_each(|(row, line)| {
        let y = row as f64;
        for t in by_row[row].iter().map(|&k| &projected[k as usize]) {
            let xs = [t.p[0][0], t.p[1][0], t.p[2][0]];
            let xmin = xs
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min)
                .ceil()
                .max(0.0);
            let xmax = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max).floor();
            if xmax < 0.0 {
                continue;
            }
            let (x0, x1) = (xmin as usize, (xmax as usize).min(w - 1));
            for (col, value) in line.iter_mut().enumerate().take(x1 + 1).skip(x0) {
                let q = [col as f64, y];
                let inside = (0..3).all(|k| {
                    let (a, b) = (t.p[k], t.p[(k + 1) % 3]);
                    let e = edge(a, b, q);
                    e > 0.0 || (e == 0.0 && owns_edge(a, b))
                });
                if !inside {
                    continue;
                }
                // Unnormalised: the hit's parameter and the cuts' are in units of |d|.
                let (o, d) = pose.ray_to_detector(
                    geometry,
                    (col as f64 + 0.5) / n as f64,
                    (row as f64 + 0.5) / n as f64,
                );
                let dn = t.normal.dot(&d);
                if dn.abs() < 1e-18 {
                    continue;
                }
                let body = &bodies[t.body];
                let Some((lo, hi)) = cut_interval(&body.cuts, &o, &d) else {
                    continue;
                };
                let hit = t.normal.dot(&(t.a - o)) / dn;
                *value += weights[t.body] * dn.signum() * hit.clamp(lo, hi) * d.norm();
            }
        }
    });
    out
}
