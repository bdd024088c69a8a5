//! The calibration grid of an image intensifier: a plate of steel beads on a square lattice
//! held on the intensifier's input face, its synthetic shot, the beads found in a shot, and the
//! correction fitted to them (a polynomial map of the lattice as seen).

use image::{GrayImage, Luma};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::calibrate::polynomial_map::{self, AtCentre, LatticeMap, MAX_DEGREE, Poly2, terms};
use crate::error::ImagingError;
use crate::geometry::view::ViewGeometry;
use crate::image::attenuation::{Attenuation, Circle, field_of};
use crate::image::transmission::Image16;
use crate::render::distortion::{fold_in_field, largest_shift_px};
use crate::render::radiograph::RenderOptions;
use crate::scene::materials::Material;

/// The fitted beads must reach this share of the field's radius: beyond them the correction
/// would be extrapolated, and the distortion is largest at the edge.
const MIN_COVERAGE: f64 = 0.8;
/// Largest rms distance, px, between the beads and where the fitted map puts their nodes for
/// the calibration to be used (several times the centroid noise of a bead a few pixels wide).
const MAX_FIT_RMS_PX: f64 = 0.5;
/// A bead is taken for the lattice node it lies within this share of the pitch of.
const ASSIGN_SHARE_OF_PITCH: f64 = 0.25;
/// The bead spots must stand this many noise standard deviations above the open field.
const MIN_CONTRAST_SIGMAS: f64 = 5.0;

/// A calibration plate on the input face (the detector plane: magnification 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridPlate {
    /// Lattice pitch, mm.
    pub pitch_mm: f64,
    /// Bead diameter, mm (steel balls).
    pub bead_diameter_mm: f64,
    /// Where one bead sits from the principal point, mm along `(u, v)`.
    pub offset_mm: [f64; 2],
    /// The lattice's turn in the detector plane, rad.
    pub rotation_rad: f64,
}

impl GridPlate {
    /// Check the plate's numbers; `Err` names the field.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if !(self.pitch_mm.is_finite() && self.pitch_mm > 0.0) {
            return Err(("pitch_mm".into(), "must be a positive number".into()));
        }
        if !(self.bead_diameter_mm.is_finite()
            && self.bead_diameter_mm > 0.0
            && self.bead_diameter_mm < 0.7 * self.pitch_mm)
        {
            return Err((
                "bead_diameter_mm".into(),
                format!(
                    "{} must be positive and under 0.7 of the pitch ({} mm), or the beads merge",
                    self.bead_diameter_mm, self.pitch_mm
                ),
            ));
        }
        let eighth_turn = std::f64::consts::FRAC_PI_4;
        if !(-eighth_turn..=eighth_turn).contains(&self.rotation_rad) {
            return Err((
                "rotation_rad".into(),
                format!(
                    "{:.2} deg must be within 45 deg either way (a square lattice's quarter turns are alike)",
                    self.rotation_rad.to_degrees().abs()
                ),
            ));
        }
        Ok(())
    }
}

/// A shot of the plate alone through the intensifier: steel bead chords (one energy: the
/// centroids do not depend on the spectrum), sampled and warped by `options.distortion`, then
/// scatter, noise and blur as for any view.
pub fn render_grid(plate: &GridPlate, geometry: &ViewGeometry, options: &RenderOptions) -> Image16 {
    let mu_per_mm = Material::Steel.reference_mu_per_m() * 1e-3;
    let r = 0.5 * plate.bead_diameter_mm;
    let (s, c) = plate.rotation_rad.sin_cos();
    let chord_at = |x_mm: f64, y_mm: f64| {
        // Into the plate's lattice frame, then to the nearest node.
        let (dx, dy) = (x_mm - plate.offset_mm[0], y_mm - plate.offset_mm[1]);
        let (gx, gy) = (c * dx + s * dy, -s * dx + c * dy);
        let (nx, ny) = (
            gx - plate.pitch_mm * (gx / plate.pitch_mm).round(),
            gy - plate.pitch_mm * (gy / plate.pitch_mm).round(),
        );
        let d2 = nx * nx + ny * ny;
        if d2 < r * r {
            2.0 * (r * r - d2).sqrt()
        } else {
            0.0
        }
    };
    let primary = |sampling: &ViewGeometry, n: u32| {
        let (w, h) = (sampling.width_px as usize, sampling.height_px as usize);
        let p = sampling.pixel_pitch_mm;
        let [pu, pv] = sampling.principal_point_px;
        let mut out = vec![0.0; w * h];
        // Rows in parallel, as the renderer's (no noise here: the order does not matter).
        out.par_chunks_mut(w).enumerate().for_each(|(j, row)| {
            let j = j as f64;
            for (i, o) in row.iter_mut().enumerate() {
                let i = i as f64;
                if !crate::image::transmission::in_field(sampling, i + 0.5, j + 0.5) {
                    continue;
                }
                let mut sum = 0.0;
                for ky in 0..n {
                    for kx in 0..n {
                        let x = (i + (f64::from(kx) + 0.5) / f64::from(n) - pu) * p;
                        let y = (j + (f64::from(ky) + 0.5) / f64::from(n) - pv) * p;
                        sum += (-mu_per_mm * chord_at(x, y)).exp();
                    }
                }
                *o = sum / f64::from(n * n);
            }
        });
        out
    };
    crate::render::radiograph::finish(
        crate::render::radiograph::sample_primary(geometry, options, &primary),
        geometry,
        options,
    )
}

/// Stage input: a grid shot and what the plate is.
pub struct GridShot<'a> {
    /// The shot (the plate alone in the beam).
    pub image: &'a Image16,
    /// Its sidecar geometry.
    pub geometry: &'a ViewGeometry,
    /// The plate: its pitch, its beads, and its lattice's turn against the detector's `u` axis
    /// (the correction keeps the image's orientation to the plate's). Its offset is not known
    /// in a real shot and is not used.
    pub plate: &'a GridPlate,
}

/// Stage output: the intensifier's distortion and the figures that say how well it is known.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridCalibration {
    /// The fitted correction: where each lattice node is seen, and the lattice's place on the
    /// ideal plane.
    pub correction: LatticeMap,
    /// The grid shot's size, px `[width, height]`: the model holds for images of this size.
    pub image_size_px: [u32; 2],
    /// Bead-sized spots found in the field.
    pub beads_found: usize,
    /// Beads matched to lattice nodes and fitted.
    pub beads_used: usize,
    /// The fitted polynomial's degree (chosen by the Bayesian information criterion).
    pub degree: u32,
    /// Rms distance of the fitted beads from where the map puts their nodes, px.
    pub fit_rms_px: f64,
    /// Rms distance of the same beads from the best affine lattice, px: how much distortion
    /// the shot shows.
    pub affine_rms_px: f64,
    /// The farthest fitted bead's distance from the principal point over the field's radius.
    pub coverage: f64,
    /// The largest shift the correction gives a point of the field, px.
    pub largest_shift_px: f64,
    /// What the fitted map does at the principal point against the plate's frame (an
    /// intensifier's turn of the whole image shows here).
    pub at_centre: AtCentre,
}

/// One bead spot: its attenuation-weighted centroid.
#[derive(Debug, Clone, Copy)]
struct Bead {
    centre_px: [f64; 2],
}

/// Otsu's level of the values at or below `upper` (256 bins over their range): the split that
/// best separates them into two classes. By hand: imageproc's `otsu_level` takes a whole 8-bit
/// image, and the split here is of a subset of real values.
fn otsu_level(values: &[f64], upper: f64) -> Option<f64> {
    let kept: Vec<f64> = values.iter().copied().filter(|v| *v <= upper).collect();
    let (lo, hi) = kept
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    const BINS: usize = 256;
    let width = (hi - lo) / BINS as f64;
    let mut hist = [0.0f64; BINS];
    for v in &kept {
        hist[(((v - lo) / width) as usize).min(BINS - 1)] += 1.0;
    }
    let total: f64 = hist.iter().sum();
    let sum: f64 = hist.iter().enumerate().map(|(k, n)| k as f64 * n).sum();
    let (mut below, mut below_sum, mut best) = (0.0, 0.0, (f64::MIN, 0usize));
    for (k, n) in hist.iter().enumerate() {
        below += n;
        below_sum += k as f64 * n;
        let above = total - below;
        if below == 0.0 || above == 0.0 {
            continue;
        }
        let (m0, m1) = (below_sum / below, (sum - below_sum) / above);
        let between = below * above * (m0 - m1).powi(2);
        if between > best.0 {
            best = (between, k);
        }
    }
    Some(lo + (best.1 + 1) as f64 * width)
}

/// The bead spots of a shot: pixels above half the beads' peak attenuation over the open field,
/// grouped, kept when bead-sized and clear of the field's edge, each at its attenuation-weighted
/// centroid.
fn find_beads(shot: &GridShot<'_>, field: Circle) -> Result<Vec<Bead>, ImagingError> {
    let att = Attenuation::new(shot.image, field);
    let (w, h) = (att.width, att.height);
    let inside: Vec<usize> = (0..w * h)
        .filter(|&k| field.contains((k % w) as f64 + 0.5, (k / w) as f64 + 0.5, 0.0))
        .collect();
    let no_grid = |reason: String| ImagingError::NoGrid { reason };
    if inside.len() < 16 {
        return Err(no_grid("the field holds no pixels".into()));
    }
    let mut values: Vec<f64> = inside.iter().map(|&k| f64::from(att.values[k])).collect();
    values.sort_by(f64::total_cmp);
    let open = values[values.len() / 2];
    let mut deviations: Vec<f64> = values.iter().map(|v| (v - open).abs()).collect();
    deviations.sort_by(f64::total_cmp);
    let sigma = 1.4826 * deviations[deviations.len() / 2];
    let excess = |x: usize, y: usize| f64::from(att.values[y * w + x]) - open;
    let bead_radius_px = 0.5 * shot.plate.bead_diameter_mm / shot.geometry.pixel_pitch_mm;
    let disc = std::f64::consts::PI * bead_radius_px * bead_radius_px;
    // Bead-sized spots above `threshold` (their area within a factor of four of `area`), with
    // their peak attenuation over the open field.
    let spots = |threshold: f64, area: f64| {
        let binary = GrayImage::from_fn(w as u32, h as u32, |x, y| {
            Luma([u8::from(excess(x as usize, y as usize) > threshold)])
        });
        crate::image::components::components(&binary, 1)
            .into_iter()
            .filter(|c| (0.25 * area..=4.0 * area).contains(&(c.pixels.len() as f64)))
            .map(|c| {
                let peak = c
                    .pixels
                    .iter()
                    .map(|&(x, y)| excess(x, y))
                    .fold(f64::MIN, f64::max);
                (c, peak)
            })
            .collect::<Vec<_>>()
    };
    // First the spots above Otsu's level between the open field and the beads (the noise
    // estimate above is too low where the open field saturates), whose median peak is the
    // beads' (a dead patch, a stray mark, a cut bead does not move it); then each bead's spot
    // above half that peak, where its edge is steepest. Anything darker than the beads (a dead
    // patch) takes the first split: the split is retried below it until bead-sized spots are
    // above it.
    let excesses: Vec<f64> = values.iter().map(|v| v - open).collect();
    let mut upper = f64::INFINITY;
    let mut peaks: Vec<f64> = Vec::new();
    for _ in 0..4 {
        let Some(level) = otsu_level(&excesses, upper) else {
            break;
        };
        peaks = spots(level.max(MIN_CONTRAST_SIGMAS * sigma), disc)
            .into_iter()
            .map(|(_, p)| p)
            .filter(|p| *p <= upper)
            .collect();
        if !peaks.is_empty() {
            break;
        }
        upper = level;
    }
    if peaks.is_empty() {
        return Err(no_grid(format!(
            "no bead-sized spot ({:.1} px across) stands {MIN_CONTRAST_SIGMAS} noise sigmas above the open field",
            2.0 * bead_radius_px
        )));
    }
    peaks.sort_by(f64::total_cmp);
    let threshold = 0.5 * peaks[peaks.len() / 2];
    if threshold < MIN_CONTRAST_SIGMAS * sigma {
        return Err(no_grid(format!(
            "the beads are faint: half their peak attenuation is {:.1} noise sigmas (at least {MIN_CONTRAST_SIGMAS} are needed)",
            threshold / sigma.max(1e-12)
        )));
    }
    let edge_clearance = 2.0 * bead_radius_px + 1.0;
    let bead_peak = 2.0 * threshold;
    // The spot above half the peak: the chord exceeds the radius within sqrt(3)/2 of it.
    let beads = spots(threshold, 0.75 * disc)
        .into_iter()
        // Steel balls of one size peak alike; a spot twice as dark or half as faint is
        // something else (a dead patch, a marker, a cut bead).
        .filter(|(_, peak)| (0.5 * bead_peak..=2.0 * bead_peak).contains(peak))
        .map(|(c, _)| {
            let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
            for &(x, y) in &c.pixels {
                let a = excess(x, y);
                sw += a;
                sx += a * (x as f64 + 0.5);
                sy += a * (y as f64 + 0.5);
            }
            Bead {
                centre_px: [sx / sw, sy / sw],
            }
        })
        .filter(|b| field.contains(b.centre_px[0], b.centre_px[1], edge_clearance))
        .collect();
    Ok(beads)
}

/// Match beads to lattice nodes with the current seen-to-lattice map: each bead within
/// `reach` (centre, radius px) to its nearest node, kept when it lies within a quarter pitch of
/// it (the closer bead when two claim one node). Pairs of (seen px, node).
fn assign(
    beads: &[Bead],
    lattice_from_seen: &Poly2,
    reach: ([f64; 2], f64),
) -> Vec<([f64; 2], [f64; 2])> {
    let mut by_node: std::collections::BTreeMap<(i64, i64), ([f64; 2], f64)> = Default::default();
    for b in beads {
        let q = b.centre_px;
        if (q[0] - reach.0[0]).hypot(q[1] - reach.0[1]) > reach.1 {
            continue;
        }
        let l = lattice_from_seen.eval(q);
        let node = [l[0].round(), l[1].round()];
        let miss = (l[0] - node[0]).hypot(l[1] - node[1]);
        if miss > ASSIGN_SHARE_OF_PITCH {
            continue;
        }
        let key = (node[0] as i64, node[1] as i64);
        if by_node.get(&key).is_none_or(|(_, m)| miss < *m) {
            by_node.insert(key, (q, miss));
        }
    }
    by_node
        .into_iter()
        .map(|((m, n), (seen, _))| (seen, [m as f64, n as f64]))
        .collect()
}

/// The calibration: beads found, matched to the lattice outwards from the centre (a third, two
/// thirds, then all of the field, the seen-to-lattice polynomial refitted at each), and the
/// lattice-to-seen polynomial fitted to every matched bead, its degree chosen by the
/// information criterion. Refused (with the figure) when too few beads are matched, when they
/// do not reach the field's edge, when the map does not fit them or folds the field.
pub fn calibrate(shot: &GridShot<'_>) -> Result<GridCalibration, ImagingError> {
    let refused = |figure: String| ImagingError::Refused {
        item: "calibration grid".into(),
        figure,
    };
    let no_grid = |reason: String| ImagingError::NoGrid { reason };
    let geometry = shot.geometry;
    let field = field_of(shot.image, geometry)?;
    let beads = find_beads(shot, field)?;
    let pitch_nominal = shot.plate.pitch_mm / geometry.pixel_pitch_mm;
    let pp = geometry.principal_point_px;
    let near = |p: &[f64; 2], q: &[f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    let Some(origin) = beads
        .iter()
        .min_by(|a, b| near(&a.centre_px, &pp).total_cmp(&near(&b.centre_px, &pp)))
    else {
        return Err(no_grid("no bead-sized spot in the field".into()));
    };
    let o = origin.centre_px;
    let Some(neighbour) = beads
        .iter()
        .filter(|b| near(&b.centre_px, &o) > 0.0)
        .min_by(|a, b| near(&a.centre_px, &o).total_cmp(&near(&b.centre_px, &o)))
    else {
        return Err(no_grid(
            "one bead-sized spot in the field; a grid shows a lattice of them".into(),
        ));
    };
    let step = [neighbour.centre_px[0] - o[0], neighbour.centre_px[1] - o[1]];
    let spacing = step[0].hypot(step[1]);
    if !(0.7..=1.3).contains(&(spacing / pitch_nominal)) {
        return Err(no_grid(format!(
            "the beads nearest the centre are {spacing:.1} px apart, but a {} mm lattice at {} mm per pixel is {pitch_nominal:.1} px: check the grid's pitch",
            shot.plate.pitch_mm, geometry.pixel_pitch_mm
        )));
    }
    // The lattice at the centre: node (m, n) at o + m step + n step turned a quarter (the
    // lattice is square, so either quarter turn will do). Its inverse, as a first-degree map
    // in coordinates about o divided by the field's radius.
    let r = field.radius_px;
    let s2 = spacing * spacing;
    let (sx, sy) = (step[0] / s2, step[1] / s2);
    let mut lattice_from_seen = Poly2 {
        centre: o,
        scale: r,
        degree: 1,
        first: vec![0.0, r * sx, r * sy],
        second: vec![0.0, -r * sy, r * sx],
    };
    let mut matched = Vec::new();
    for share in [1.0 / 3.0, 2.0 / 3.0, 1.0, 1.0] {
        matched = assign(&beads, &lattice_from_seen, (pp, share * r));
        if let Some((poly, _)) = polynomial_map::fit_chosen(&matched, MAX_DEGREE, pp, r) {
            lattice_from_seen = poly;
        }
    }
    let needed = polynomial_map::RESIDUALS_PER_TERM * terms(5);
    if matched.len() < needed {
        return Err(refused(format!(
            "{} beads matched to the lattice ({} spots found); at least {needed} are needed ({} residuals per coefficient of a fifth-degree map)",
            matched.len(),
            beads.len(),
            polynomial_map::RESIDUALS_PER_TERM
        )));
    }
    let coverage = matched
        .iter()
        .map(|(seen, _)| near(seen, &pp))
        .fold(0.0, f64::max)
        / r;
    if coverage < MIN_COVERAGE {
        return Err(refused(format!(
            "the matched beads reach {:.0} % of the field's radius (at least {:.0} % are needed: beyond them the correction is extrapolated)",
            100.0 * coverage,
            100.0 * MIN_COVERAGE
        )));
    }
    let nodes: Vec<([f64; 2], [f64; 2])> = matched.iter().map(|(q, l)| (*l, *q)).collect();
    let extent = nodes
        .iter()
        .map(|(l, _)| l[0].hypot(l[1]))
        .fold(1.0, f64::max);
    let rms = |rss: f64| (rss / nodes.len() as f64).sqrt();
    let (seen_from_lattice, rss) =
        polynomial_map::fit_chosen(&nodes, MAX_DEGREE, [0.0, 0.0], extent)
            .ok_or_else(|| refused("the matched beads do not determine a map".into()))?;
    let fit_rms_px = rms(rss);
    if fit_rms_px > MAX_FIT_RMS_PX {
        return Err(refused(format!(
            "the degree-{} map leaves {fit_rms_px:.2} px rms at the beads (limit {MAX_FIT_RMS_PX} px)",
            seen_from_lattice.degree
        )));
    }
    let affine_rms_px =
        polynomial_map::fit(&nodes, 1, [0.0, 0.0], extent).map_or(f64::NAN, |(_, rss)| rms(rss));
    let degree = seen_from_lattice.degree;
    let (correction, at_centre) = LatticeMap::anchored(
        seen_from_lattice,
        pp,
        lattice_from_seen.eval(pp),
        pitch_nominal,
        shot.plate.rotation_rad,
    )
    .ok_or_else(|| refused("the fitted map is singular at the principal point".into()))?;
    if let Some(p) = fold_in_field(&correction, geometry) {
        return Err(refused(format!(
            "the fitted map folds the field over near ({:.0}, {:.0}) px",
            p[0], p[1]
        )));
    }
    Ok(GridCalibration {
        image_size_px: [shot.image.width(), shot.image.height()],
        beads_found: beads.len(),
        beads_used: matched.len(),
        degree,
        fit_rms_px,
        affine_rms_px,
        coverage,
        largest_shift_px: largest_shift_px(&correction, geometry),
        at_centre,
        correction,
    })
}
