//! Operations on closed triangle meshes that the anatomy needs: cutting a bone by a fracture
//! plane into two closed, capped pieces, building a capped cylinder, scaling and moving.
//!
//! Written here because the cut must keep both pieces closed and outward-wound (so that the
//! renderer's signed splatting, the mass properties and the containment tests stay exact), and
//! no mesh crate in use does a capped plane split.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Vector3};

use crate::scene::mesh::TriangleMesh;

/// Why a plane does not cut a mesh into two pieces.
#[derive(Debug, Clone, PartialEq)]
pub enum CutFailure {
    /// Every vertex is on one side of the plane: it misses the mesh.
    Misses {
        /// Signed distance of the nearest vertex from the plane (positive: the plane's normal
        /// side), m.
        nearest_m: f64,
    },
    /// The cut outline did not close (the mesh is not closed where the plane crosses it).
    OpenOutline,
}

impl std::fmt::Display for CutFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Misses { nearest_m } => write!(
                f,
                "the plane misses the mesh (every vertex on one side, the nearest {:.1} mm from it)",
                nearest_m * 1e3
            ),
            Self::OpenOutline => write!(f, "the cut outline does not close"),
        }
    }
}

impl TriangleMesh {
    /// A closed cylinder of `radius_m` from `z = z0_m` to `z = z1_m` about the z axis, with
    /// `facets` sides and `rings` rings of vertices along its length (so that a plane cut
    /// crosses side triangles, not only the caps), outward-wound.
    pub fn cylinder(radius_m: f64, z0_m: f64, z1_m: f64, facets: usize, rings: usize) -> Self {
        let facets = facets.max(3);
        let rings = rings.max(2);
        let mut vertices = Vec::with_capacity(facets * rings + 2);
        for r in 0..rings {
            let z = z0_m + (z1_m - z0_m) * r as f64 / (rings - 1) as f64;
            for k in 0..facets {
                let a = std::f64::consts::TAU * k as f64 / facets as f64;
                vertices.push(Point3::new(radius_m * a.cos(), radius_m * a.sin(), z));
            }
        }
        let bottom = vertices.len();
        vertices.push(Point3::new(0.0, 0.0, z0_m));
        let top = vertices.len();
        vertices.push(Point3::new(0.0, 0.0, z1_m));
        let at = |r: usize, k: usize| r * facets + k % facets;
        let mut triangles = Vec::with_capacity(2 * facets * rings);
        for r in 0..rings - 1 {
            for k in 0..facets {
                triangles.push([at(r, k), at(r, k + 1), at(r + 1, k + 1)]);
                triangles.push([at(r, k), at(r + 1, k + 1), at(r + 1, k)]);
            }
        }
        for k in 0..facets {
            triangles.push([bottom, at(0, k + 1), at(0, k)]);
            triangles.push([top, at(rings - 1, k), at(rings - 1, k + 1)]);
        }
        Self {
            vertices,
            triangles,
        }
    }

    /// A closed box of full side lengths `size_m`, centred at the origin, outward-wound.
    pub fn cuboid(size_m: [f64; 3]) -> Self {
        let [a, b, c] = size_m.map(|s| 0.5 * s);
        let vertices = (0..8)
            .map(|k| {
                Point3::new(
                    if k & 1 == 0 { -a } else { a },
                    if k & 2 == 0 { -b } else { b },
                    if k & 4 == 0 { -c } else { c },
                )
            })
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        Self {
            vertices,
            triangles: quads
                .iter()
                .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
                .collect(),
        }
    }

    /// The mesh with every vertex mapped by `to_from_mesh`.
    pub fn transformed(&self, to_from_mesh: &Isometry3<f64>) -> Self {
        Self {
            vertices: self.vertices.iter().map(|p| to_from_mesh * p).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// The mesh scaled about its frame's origin.
    pub fn scaled(&self, factor: f64) -> Self {
        Self {
            vertices: self.vertices.iter().map(|p| p * factor).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// The mirror image across the plane z = 0 (a left bone from a right one), outward-wound.
    pub fn mirrored_z(&self) -> Self {
        Self {
            vertices: self
                .vertices
                .iter()
                .map(|p| Point3::new(p.x, p.y, -p.z))
                .collect(),
            triangles: self.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect(),
        }
    }

    /// The mesh with every vertex mapped by `f` (a smooth deformation keeps it closed).
    pub fn deformed(&self, f: impl Fn(&Point3<f64>) -> Point3<f64>) -> Self {
        Self {
            vertices: self.vertices.iter().map(f).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// Cut by the plane through `point` with unit `normal` into the piece on the side
    /// `normal . (p - point) <= 0` and the piece on the normal side, each closed by a cap in
    /// the plane. Both pieces share the cut outline's vertices exactly.
    ///
    /// Each cap is a fan of triangles about its outline's centroid: for any outline (star-shaped
    /// or not, one loop or several) the fan's signed areas sum to the exact cap, so volumes,
    /// mass properties and the renderer's signed path lengths stay exact.
    pub fn split_by_plane(
        &self,
        point: &Point3<f64>,
        normal: &Vector3<f64>,
    ) -> Result<(TriangleMesh, TriangleMesh), CutFailure> {
        // A vertex exactly on the plane would make zero-length edges: move the plane by a
        // nanometre until none is.
        let mut offset = 0.0;
        let mut side: Vec<f64> = Vec::new();
        for _ in 0..8 {
            side = self
                .vertices
                .iter()
                .map(|p| normal.dot(&(p - point)) - offset)
                .collect();
            if side.iter().all(|d| d.abs() > 1e-12) {
                break;
            }
            offset += 1e-9;
        }
        let below = side.iter().filter(|d| **d < 0.0).count();
        if below == 0 || below == side.len() {
            let nearest = side
                .iter()
                .copied()
                .min_by(|a, b| a.abs().total_cmp(&b.abs()))
                .unwrap_or(f64::INFINITY);
            return Err(CutFailure::Misses { nearest_m: nearest });
        }
        // Shared vertex list: the originals, then the edge crossings.
        let mut vertices = self.vertices.clone();
        let mut crossing: HashMap<(usize, usize), usize> = HashMap::new();
        let mut cross = |i: usize, j: usize, vertices: &mut Vec<Point3<f64>>| {
            *crossing.entry((i.min(j), i.max(j))).or_insert_with(|| {
                let f = side[i] / (side[i] - side[j]);
                let p = vertices[i] + (vertices[j] - vertices[i]) * f;
                vertices.push(p);
                vertices.len() - 1
            })
        };
        let (mut lower, mut upper) = (Vec::new(), Vec::new());
        // The cap edges of the lower piece, directed so that they close it (from -> to).
        let mut cap_edges: HashMap<usize, usize> = HashMap::new();
        for t in &self.triangles {
            let neg = t.map(|i| side[i] < 0.0);
            let count = neg.iter().filter(|n| **n).count();
            match count {
                3 => lower.push(*t),
                0 => upper.push(*t),
                _ => {
                    // Rotate so that vertex 0 is the lone one on its side.
                    let lone_neg = count == 1;
                    let r = (0..3).find(|&k| neg[k] == lone_neg).unwrap_or_default();
                    let [a, b, c] = [t[r], t[(r + 1) % 3], t[(r + 2) % 3]];
                    let pab = cross(a, b, &mut vertices);
                    let pca = cross(c, a, &mut vertices);
                    let (lone, pair) = if lone_neg {
                        (&mut lower, &mut upper)
                    } else {
                        (&mut upper, &mut lower)
                    };
                    lone.push([a, pab, pca]);
                    pair.push([pab, b, c]);
                    pair.push([pab, c, pca]);
                    // The lone piece runs pab -> pca along the cut; the pair piece pca -> pab.
                    // The lower piece's cap needs the reverse of its own cut edge.
                    if lone_neg {
                        cap_edges.insert(pca, pab);
                    } else {
                        cap_edges.insert(pab, pca);
                    }
                }
            }
        }
        let loops = chain_loops(&cap_edges).ok_or(CutFailure::OpenOutline)?;
        for outline in &loops {
            let centroid = outline
                .iter()
                .map(|&i| vertices[i].coords)
                .sum::<Vector3<f64>>()
                / outline.len() as f64;
            vertices.push(Point3::from(centroid));
            let c = vertices.len() - 1;
            for k in 0..outline.len() {
                let (u, v) = (outline[k], outline[(k + 1) % outline.len()]);
                lower.push([c, u, v]);
                upper.push([c, v, u]);
            }
        }
        Ok((compact(&vertices, &lower), compact(&vertices, &upper)))
    }
}

/// Follow directed edges `from -> to` into closed loops; `None` if one does not close.
fn chain_loops(edges: &HashMap<usize, usize>) -> Option<Vec<Vec<usize>>> {
    let mut starts: Vec<usize> = edges.keys().copied().collect();
    starts.sort_unstable();
    let mut used = std::collections::HashSet::new();
    let mut loops = Vec::new();
    for start in starts {
        if used.contains(&start) {
            continue;
        }
        let mut outline = vec![start];
        used.insert(start);
        let mut at = *edges.get(&start)?;
        while at != start {
            if !used.insert(at) {
                return None;
            }
            outline.push(at);
            at = *edges.get(&at)?;
        }
        loops.push(outline);
    }
    Some(loops)
}

/// The mesh of `triangles` over the vertices they use.
fn compact(vertices: &[Point3<f64>], triangles: &[[usize; 3]]) -> TriangleMesh {
    let mut index: HashMap<usize, usize> = HashMap::new();
    let mut out = Vec::new();
    let triangles = triangles
        .iter()
        .map(|t| {
            t.map(|i| {
                *index.entry(i).or_insert_with(|| {
                    out.push(vertices[i]);
                    out.len() - 1
                })
            })
        })
        .collect();
    TriangleMesh {
        vertices: out,
        triangles,
    }
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn cuboid_is_closed_with_its_volume() {
        let m = TriangleMesh::cuboid([0.1, 0.2, 0.3]);
        assert!(m.is_closed());
        assert!((m.volume_m3() - 0.006).abs() < 1e-15);
    }

    #[test]
    fn cylinder_is_closed_with_the_prism_volume() {
        let m = TriangleMesh::cylinder(0.01, -0.1, 0.2, 64, 5);
        assert!(m.is_closed());
        let prism = 0.5 * 64.0 * 0.01f64.powi(2) * (std::f64::consts::TAU / 64.0).sin() * 0.3;
        assert!((m.volume_m3() - prism).abs() < 1e-15 * prism.max(1.0));
    }

    #[test]
    fn oblique_split_gives_two_closed_pieces_that_add_up() {
        let m = TriangleMesh::cylinder(0.0135, -0.2, 0.25, 48, 10);
        let normal = Vector3::new(0.0, 0.4, 1.0).normalize();
        let (lo, hi) = m
            .split_by_plane(&Point3::new(0.001, -0.002, 0.013), &normal)
            .expect("the plane crosses the cylinder");
        assert!(lo.is_closed() && hi.is_closed());
        let sum = lo.volume_m3() + hi.volume_m3();
        assert!((sum - m.volume_m3()).abs() < 1e-12 * m.volume_m3() / 1e-6);
        assert!(lo.volume_m3() > 0.0 && hi.volume_m3() > 0.0);
    }

    #[test]
    fn a_plane_that_misses_is_refused_with_the_distance() {
        let m = TriangleMesh::cylinder(0.01, 0.0, 0.1, 16, 2);
        match m.split_by_plane(&Point3::new(0.0, 0.0, 0.3), &Vector3::z()) {
            Err(CutFailure::Misses { nearest_m }) => assert!((nearest_m + 0.2).abs() < 1e-12),
            other => panic!("expected a miss, got {other:?}"),
        }
    }
}
