//! A fragment as a CT would give it: its closed surface resampled on a voxel grid (each voxel the
//! share of it inside the bone, the partial-volume effect of a scanner) and segmented again at
//! half occupancy by surface nets. The mesh that registration poses is this one, never the mesh
//! that was rendered.
//!
//! Each voxel holds the share of its cube inside the surface (an ideal scanner's box-shaped
//! point-spread function): along z exactly, from the heights at which lines parallel to z cross
//! the closed surface, and across the voxel from `SUB` x `SUB` such lines through it. A real
//! scanner's blur is wider and its slices thicker, which makes this an optimistic CT. Surface
//! extraction uses `fast-surface-nets` (naive surface nets, a standard isosurface method for
//! voxel data).

use fast_surface_nets::ndshape::{RuntimeShape, Shape};
use fast_surface_nets::{SurfaceNetsBuffer, surface_nets};
use nalgebra::{Point3, Vector3};

use crate::error::ImagingError;
use crate::scene::mesh::TriangleMesh;

/// The voxel sizes a CT resampling is allowed, m.
pub const VOXEL_RANGE_M: (f64, f64) = (0.2e-3, 3.0e-3);

/// Lines along z through each voxel along x and along y.
const SUB: usize = 3;

/// The largest grid resampled, voxels (about 64 million: 256 MB of occupancy).
const MAX_VOXELS: usize = 1 << 26;

/// For each line parallel to z through `columns` (x, y, m), the heights (z, m) at which it
/// crosses the mesh, each with +1 where it leaves the inside and -1 where it enters, sorted.
fn crossings(
    mesh: &TriangleMesh,
    columns: &[(f64, f64)],
    index: &ColumnIndex,
) -> Vec<Vec<(f64, i8)>> {
    let mut out = vec![Vec::new(); columns.len()];
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i]);
        let n = (b - a).cross(&(c - a));
        if n.z.abs() < 1e-30 {
            continue; // vertical: no column crosses it through its inside
        }
        let (x0, x1) = (a.x.min(b.x).min(c.x), a.x.max(b.x).max(c.x));
        let (y0, y1) = (a.y.min(b.y).min(c.y), a.y.max(b.y).max(c.y));
        for (k, (x, y)) in index.within(x0, x1, y0, y1) {
            // Barycentric test in the xy projection, half-open on shared edges so that a column
            // through an edge counts it once.
            let e = |p: &Point3<f64>, q: &Point3<f64>| {
                (q.x - p.x) * (y - p.y) - (q.y - p.y) * (x - p.x)
            };
            let (ea, eb, ec) = (e(&a, &b), e(&b, &c), e(&c, &a));
            let s = n.z.signum();
            let owns = |v: f64, p: &Point3<f64>, q: &Point3<f64>| {
                let v = v * s;
                let (dx, dy) = ((q.x - p.x) * s, (q.y - p.y) * s);
                v > 0.0 || (v == 0.0 && (dy < 0.0 || (dy == 0.0 && dx > 0.0)))
            };
            if !(owns(ea, &a, &b) && owns(eb, &b, &c) && owns(ec, &c, &a)) {
                continue;
            }
            let z = a.z - (n.x * (x - a.x) + n.y * (y - a.y)) / n.z;
            out[k].push((z, if n.z > 0.0 { 1 } else { -1 }));
        }
    }
    for list in &mut out {
        list.sort_by(|p, q| p.0.total_cmp(&q.0));
    }
    out
}

/// The columns of a regular grid in x and y, for finding those inside a box.
struct ColumnIndex {
    origin: [f64; 2],
    step: f64,
    size: [usize; 2],
}

impl ColumnIndex {
    fn within(
        &self,
        x0: f64,
        x1: f64,
        y0: f64,
        y1: f64,
    ) -> impl Iterator<Item = (usize, (f64, f64))> + '_ {
        let range = |lo: f64, hi: f64, o: f64, n: usize| {
            let a = ((lo - o) / self.step).ceil().max(0.0) as usize;
            let b = (((hi - o) / self.step).floor() + 1.0).clamp(0.0, n as f64) as usize;
            a..b.max(a)
        };
        let xs = range(x0, x1, self.origin[0], self.size[0]);
        let ys = range(y0, y1, self.origin[1], self.size[1]);
        ys.flat_map(move |j| {
            xs.clone().map(move |i| {
                (
                    j * self.size[0] + i,
                    (
                        self.origin[0] + i as f64 * self.step,
                        self.origin[1] + j as f64 * self.step,
                    ),
                )
            })
        })
    }
}

/// `mesh` (closed, outward, m) resampled on cubic voxels of `voxel_m` and segmented at half
/// occupancy: the closed, outward-wound surface a CT segmentation would give, in the same frame.
pub fn resample(
    mesh: &TriangleMesh,
    voxel_m: f64,
    origin: &str,
) -> Result<TriangleMesh, ImagingError> {
    let bad = |problem: String| ImagingError::BadMesh {
        origin: origin.to_string(),
        problem,
    };
    if !(VOXEL_RANGE_M.0..=VOXEL_RANGE_M.1).contains(&voxel_m) {
        return Err(bad(format!(
            "a CT voxel of {:.3} mm: allowed {} to {} mm",
            voxel_m * 1e3,
            VOXEL_RANGE_M.0 * 1e3,
            VOXEL_RANGE_M.1 * 1e3
        )));
    }
    let (lo, hi) = mesh.vertices.iter().fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
    );
    // Two empty voxels on every side (surface nets makes no faces on a grid's upper faces).
    let pad = 2.0 * voxel_m;
    let start = lo - Vector3::repeat(pad);
    let counts = ((hi - lo + Vector3::repeat(2.0 * pad)) / voxel_m).map(|v| v.ceil() as usize + 1);
    let [nx, ny, nz] = [counts.x, counts.y, counts.z];
    if nx.saturating_mul(ny).saturating_mul(nz) > MAX_VOXELS {
        return Err(bad(format!(
            "{nx} x {ny} x {nz} voxels of {:.2} mm: more than {MAX_VOXELS} (a larger voxel, or a smaller bone)",
            voxel_m * 1e3
        )));
    }
    // The lines: SUB x SUB through each voxel, evenly across it.
    let step = voxel_m / SUB as f64;
    let first = -0.5 * voxel_m + 0.5 * step;
    let index = ColumnIndex {
        origin: [start.x + first, start.y + first],
        step,
        size: [nx * SUB, ny * SUB],
    };
    let columns: Vec<(f64, f64)> = (0..ny * SUB)
        .flat_map(|j| (0..nx * SUB).map(move |i| (i, j)))
        .map(|(i, j)| {
            (
                index.origin[0] + i as f64 * step,
                index.origin[1] + j as f64 * step,
            )
        })
        .collect();
    let hits = crossings(mesh, &columns, &index);
    let weight = 1.0 / (SUB * SUB) as f64;
    // Occupancy in [0, 1], signed for surface nets: negative inside.
    let shape = RuntimeShape::<u32, 3>::new([nx as u32, ny as u32, nz as u32]);
    let mut field = vec![0.5f32; nx * ny * nz];
    for (k, list) in hits.iter().enumerate() {
        let (i, j) = ((k % (nx * SUB)) / SUB, (k / (nx * SUB)) / SUB);
        // Inside intervals: the running sum of entries (-1) and exits (+1) from below.
        let mut depth = 0i32;
        let mut enter = 0.0;
        for &(z, sign) in list {
            if sign < 0 {
                if depth == 0 {
                    enter = z;
                }
                depth += 1;
            } else {
                depth -= 1;
                if depth == 0 {
                    // Voxel m covers heights start.z + (m - 0.5 .. m + 0.5) voxel.
                    let to_index = |h: f64| (h - start.z) / voxel_m + 0.5;
                    let (a, b) = (to_index(enter), to_index(z));
                    let first = a.floor().max(0.0) as usize;
                    let last = (b.floor() as usize).min(nz - 1);
                    for m in first..=last {
                        let share = (b.min(m as f64 + 1.0) - a.max(m as f64)).max(0.0);
                        let at = shape.linearize([i as u32, j as u32, m as u32]) as usize;
                        field[at] -= (share * weight) as f32;
                    }
                }
            }
        }
    }
    let mut buffer = SurfaceNetsBuffer::default();
    surface_nets(
        &field,
        &shape,
        [0, 0, 0],
        [nx as u32 - 1, ny as u32 - 1, nz as u32 - 1],
        &mut buffer,
    );
    let vertices: Vec<Point3<f64>> = buffer
        .positions
        .iter()
        .map(|p| {
            Point3::from(
                start + Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])) * voxel_m,
            )
        })
        .collect();
    let triangles: Vec<[usize; 3]> = buffer
        .indices
        .chunks_exact(3)
        .map(|t| [t[0] as usize, t[1] as usize, t[2] as usize])
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect();
    let mut out = TriangleMesh {
        vertices,
        triangles,
    };
    let volume = out.volume_m3();
    if out.triangles.len() < 4 || volume.abs() < voxel_m.powi(3) {
        return Err(bad(format!(
            "resampled on {:.2} mm voxels it encloses no volume (is it smaller than a voxel?)",
            voxel_m * 1e3
        )));
    }
    if volume < 0.0 {
        for t in &mut out.triangles {
            t.swap(1, 2);
        }
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_resampled_cylinder_keeps_its_volume() {
        // A 12 mm radius, 80 mm cylinder on 0.7 mm voxels: the segmentation at half occupancy
        // keeps the volume to a small share of a voxel's layer over the surface (the surface's
        // place: `tests/registration.rs`).
        let (r, length, voxel) = (12e-3, 80e-3, 0.7e-3);
        let truth = TriangleMesh::cylinder(r, 0.0, length, 720, 2);
        let ct = resample(&truth, voxel, "test").unwrap();
        let exact = std::f64::consts::PI * r * r * length;
        let relative = (ct.volume_m3() - exact).abs() / exact;
        assert!(relative < 0.02, "volume off by {:.3} %", 100.0 * relative);
    }

    #[test]
    fn a_voxel_outside_its_range_is_refused_with_the_range() {
        let mesh = TriangleMesh::cuboid([0.02, 0.02, 0.02]);
        let e = resample(&mesh, 5e-3, "cube").unwrap_err().to_string();
        assert!(e.contains("0.2 to 3 mm"), "{e}");
    }
}
