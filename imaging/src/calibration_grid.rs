//! The calibration grid of an image intensifier: a plate of steel beads on a square lattice
//! held on the intensifier's input face, its synthetic shot, the beads found in a shot, and the
//! distortion model fitted to them (pincushion, S-distortion and their centre).

use image::{GrayImage, Luma};
use serde::{Deserialize, Serialize};

use crate::attenuation::{Attenuation, field_of};
use crate::distortion::Distortion;
use crate::error::ImagingError;
use crate::gauss_newton;
use crate::geometry::ViewGeometry;
use crate::materials::Material;
use crate::render::{Image16, RenderOptions};

/// Beads fewer than this many per fitted parameter do not make a calibration.
const BEADS_PER_PARAMETER: usize = 3;
/// The fitted beads must reach this share of the field's radius: beyond them the correction
/// would be extrapolated, and the distortion is largest at the edge.
const MIN_COVERAGE: f64 = 0.8;
/// Largest rms distance, px, between the beads and the fitted model's lattice for the
/// calibration to be used (several times the centroid noise of a bead a few pixels wide).
const MAX_FIT_RMS_PX: f64 = 0.5;
/// A bead is taken for the lattice node the model puts within this share of the pitch.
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
        for (k, o) in out.iter_mut().enumerate() {
            let (i, j) = ((k % w) as f64, (k / w) as f64);
            if !crate::render::in_field(sampling, i + 0.5, j + 0.5) {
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
        out
    };
    crate::render::finish(
        crate::render::sample_primary(geometry, options, &primary),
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
    /// The lattice pitch, mm.
    pub pitch_mm: f64,
    /// The beads' diameter, mm.
    pub bead_diameter_mm: f64,
}

/// Stage output: the intensifier's distortion and the figures that say how well it is known.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridCalibration {
    /// The fitted model (seen = distort(ideal)).
    pub distortion: Distortion,
    /// The grid shot's size, px `[width, height]`: the model holds for images of this size.
    pub image_size_px: [u32; 2],
    /// Bead-sized spots found in the field.
    pub beads_found: usize,
    /// Beads matched to lattice nodes and fitted.
    pub beads_used: usize,
    /// Rms distance of the fitted beads from the model's lattice, px.
    pub fit_rms_px: f64,
    /// Rms distance of the same beads from the best undistorted lattice (a similarity), px:
    /// how much distortion the shot shows.
    pub undistorted_rms_px: f64,
    /// The farthest fitted bead's distance from the principal point over the field's radius.
    pub coverage: f64,
    /// The largest shift the model gives a point of the field, px.
    pub largest_shift_px: f64,
    /// The lattice pitch the fit found at the centre, px.
    pub pitch_px: f64,
}

/// One bead spot: its attenuation-weighted centroid.
#[derive(Debug, Clone, Copy)]
struct Bead {
    centre_px: [f64; 2],
}

/// The bead spots of a shot: pixels above half the beads' peak attenuation over the open field,
/// grouped, kept when bead-sized and clear of the field's edge.
fn find_beads(shot: &GridShot<'_>) -> Result<Vec<Bead>, ImagingError> {
    let field = field_of(shot.image, shot.geometry)?;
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
    let quantile = |q: f64| values[((values.len() - 1) as f64 * q) as usize];
    let open = quantile(0.5);
    let mut deviations: Vec<f64> = values.iter().map(|v| (v - open).abs()).collect();
    deviations.sort_by(f64::total_cmp);
    let sigma = 1.4826 * deviations[deviations.len() / 2];
    // The brightest thousandth of the field lies in the beads' cores (steel balls fill a few
    // percent of a plate); their spots are taken at half that peak.
    let peak = quantile(0.999) - open;
    let threshold = 0.5 * peak;
    if threshold < MIN_CONTRAST_SIGMAS * sigma {
        return Err(no_grid(format!(
            "nothing stands out of the open field: half the brightest spots' attenuation is {:.1} noise sigmas (at least {MIN_CONTRAST_SIGMAS} are needed)",
            threshold / sigma.max(1e-12)
        )));
    }
    let binary = GrayImage::from_fn(w as u32, h as u32, |x, y| {
        let k = y as usize * w + x as usize;
        Luma([u8::from(f64::from(att.values[k]) - open > threshold)])
    });
    let bead_radius_px = 0.5 * shot.bead_diameter_mm / shot.geometry.pixel_pitch_mm;
    // The spot above half the peak: the chord exceeds the radius within sqrt(3)/2 of it.
    let spot_area = 0.75 * std::f64::consts::PI * bead_radius_px * bead_radius_px;
    let edge_clearance = 2.0 * bead_radius_px + 1.0;
    let beads = crate::detect::components(&binary, 1)
        .into_iter()
        .filter(|c| (0.25 * spot_area..=4.0 * spot_area).contains(&(c.pixels.len() as f64)))
        .map(|c| {
            let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
            for &(x, y) in &c.pixels {
                let a = f64::from(att.values[y * w + x]) - open;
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

/// The model's parameters: `[tx, ty, alpha, beta, k1, k2, twist, cx, cy]`: lattice node
/// `(m, n)` lies on the ideal plane at `t + m (alpha, beta) + n (-beta, alpha)` px.
fn model_of(params: &[f64], radius_px: f64) -> Distortion {
    Distortion {
        centre_px: [params[7], params[8]],
        radius_px,
        radial: [params[4], params[5]],
        twist_rad: params[6],
    }
}

fn node_ideal(params: &[f64], node: [f64; 2]) -> [f64; 2] {
    let [m, n] = node;
    [
        params[0] + m * params[2] - n * params[3],
        params[1] + m * params[3] + n * params[2],
    ]
}

/// Residuals, px, of the beads seen against where the model puts their nodes.
fn residuals(params: &[f64], matched: &[([f64; 2], [f64; 2])], radius_px: f64) -> Option<Vec<f64>> {
    let model = model_of(params, radius_px);
    let mut out = Vec::with_capacity(2 * matched.len());
    for (seen, node) in matched {
        let q = model.distort(node_ideal(params, *node));
        out.push(q[0] - seen[0]);
        out.push(q[1] - seen[1]);
    }
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// Match beads to lattice nodes under the current model: each bead's ideal position, its
/// nearest node, kept when the model puts that node within a quarter pitch of it (the closer
/// bead when two claim one node).
fn assign(
    beads: &[Bead],
    params: &[f64],
    radius_px: f64,
    reach: (&[f64; 2], f64),
) -> Vec<([f64; 2], [f64; 2])> {
    let model = model_of(params, radius_px);
    let pitch = params[2].hypot(params[3]);
    let (alpha, beta) = (params[2] / (pitch * pitch), params[3] / (pitch * pitch));
    let mut by_node: std::collections::BTreeMap<(i64, i64), ([f64; 2], f64)> = Default::default();
    for b in beads {
        let (dx, dy) = (b.centre_px[0] - reach.0[0], b.centre_px[1] - reach.0[1]);
        if dx.hypot(dy) > reach.1 {
            continue;
        }
        let p = model.undistort(b.centre_px);
        let (ex, ey) = (p[0] - params[0], p[1] - params[1]);
        let node = [
            (alpha * ex + beta * ey).round(),
            (-beta * ex + alpha * ey).round(),
        ];
        let q = model.distort(node_ideal(params, node));
        let miss = (q[0] - b.centre_px[0]).hypot(q[1] - b.centre_px[1]);
        if miss > ASSIGN_SHARE_OF_PITCH * pitch {
            continue;
        }
        let key = (node[0] as i64, node[1] as i64);
        if by_node.get(&key).is_none_or(|(_, m)| miss < *m) {
            by_node.insert(key, (b.centre_px, miss));
        }
    }
    by_node
        .into_iter()
        .map(|((m, n), (seen, _))| (seen, [m as f64, n as f64]))
        .collect()
}

fn rms_distance(r: &[f64]) -> f64 {
    (gauss_newton::cost(r) / (r.len() / 2).max(1) as f64).sqrt()
}

/// The calibration: beads found, matched to the lattice outwards from the centre (a third, two
/// thirds, then all of the field, the model refitted at each), and the distortion fitted to
/// every matched bead. Refused (with the figure) when too few beads are matched, when they do
/// not reach the field's edge, or when the model does not fit them.
pub fn calibrate(shot: &GridShot<'_>) -> Result<GridCalibration, ImagingError> {
    let refused = |figure: String| ImagingError::Refused {
        item: "calibration grid".into(),
        figure,
    };
    let geometry = shot.geometry;
    let field = field_of(shot.image, geometry)?;
    let beads = find_beads(shot)?;
    let pitch_nominal = shot.pitch_mm / geometry.pixel_pitch_mm;
    let pp = geometry.principal_point_px;
    let near = |p: &[f64; 2], q: &[f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    let Some(origin) = beads
        .iter()
        .min_by(|a, b| near(&a.centre_px, &pp).total_cmp(&near(&b.centre_px, &pp)))
    else {
        return Err(ImagingError::NoGrid {
            reason: "no bead-sized spot in the field".into(),
        });
    };
    let Some(neighbour) = beads
        .iter()
        .filter(|b| near(&b.centre_px, &origin.centre_px) > 0.0)
        .min_by(|a, b| {
            near(&a.centre_px, &origin.centre_px).total_cmp(&near(&b.centre_px, &origin.centre_px))
        })
    else {
        return Err(ImagingError::NoGrid {
            reason: "one bead-sized spot in the field; a grid shows a lattice of them".into(),
        });
    };
    let step = [
        neighbour.centre_px[0] - origin.centre_px[0],
        neighbour.centre_px[1] - origin.centre_px[1],
    ];
    let spacing = step[0].hypot(step[1]);
    if !(0.7..=1.3).contains(&(spacing / pitch_nominal)) {
        return Err(ImagingError::NoGrid {
            reason: format!(
                "the beads nearest the centre are {spacing:.1} px apart, but a {} mm lattice at {} mm per pixel is {pitch_nominal:.1} px: check the grid's pitch",
                shot.pitch_mm, geometry.pixel_pitch_mm
            ),
        });
    }
    let radius_px = field.radius_px;
    let mut params = vec![
        origin.centre_px[0],
        origin.centre_px[1],
        step[0],
        step[1],
        0.0,
        0.0,
        0.0,
        pp[0],
        pp[1],
    ];
    let steps = [1e-4, 1e-4, 1e-5, 1e-5, 1e-7, 1e-7, 1e-7, 1e-3, 1e-3];
    let mut matched = Vec::new();
    for share in [1.0 / 3.0, 2.0 / 3.0, 1.0, 1.0] {
        matched = assign(&beads, &params, radius_px, (&pp, share * radius_px));
        // The undistorted lattice first, then the distortion about the principal point, then
        // its centre too (which only the distortion itself shows).
        for free in [4, 7, 9] {
            let held = params[free..].to_vec();
            let fit = |p: &[f64]| {
                let mut all = p.to_vec();
                all.extend_from_slice(&held);
                residuals(&all, &matched, radius_px)
            };
            if matched.len() * 2 <= free {
                break;
            }
            if let Some((solution, _)) =
                gauss_newton::minimise(params[..free].to_vec(), 30, &steps[..free], &fit)
            {
                let mut all = solution;
                all.extend_from_slice(&held);
                if model_of(&all, radius_px).validate().is_ok() {
                    params = all;
                }
            }
        }
    }
    let model = model_of(&params, radius_px);
    let needed = BEADS_PER_PARAMETER * params.len();
    if matched.len() < needed {
        return Err(refused(format!(
            "{} beads matched to the lattice ({} spots found); at least {needed} are needed",
            matched.len(),
            beads.len()
        )));
    }
    let fit_rms_px = rms_distance(&residuals(&params, &matched, radius_px).unwrap_or_default());
    let coverage = matched
        .iter()
        .map(|(seen, _)| near(seen, &pp))
        .fold(0.0, f64::max)
        / radius_px;
    if coverage < MIN_COVERAGE {
        return Err(refused(format!(
            "the matched beads reach {:.0} % of the field's radius (at least {:.0} % are needed: beyond them the correction is extrapolated)",
            100.0 * coverage,
            100.0 * MIN_COVERAGE
        )));
    }
    if fit_rms_px > MAX_FIT_RMS_PX {
        return Err(refused(format!(
            "the distortion model leaves {fit_rms_px:.2} px rms at the beads (limit {MAX_FIT_RMS_PX} px): the intensifier's distortion is not of the pincushion-and-S form"
        )));
    }
    // How far the shot is from an undistorted lattice: the similarity alone, refitted.
    let mut flat = params.clone();
    flat[4..7].iter_mut().for_each(|v| *v = 0.0);
    let held = flat[4..].to_vec();
    let similarity = |p: &[f64]| {
        let mut all = p.to_vec();
        all.extend_from_slice(&held);
        residuals(&all, &matched, radius_px)
    };
    let undistorted_rms_px =
        gauss_newton::minimise(flat[..4].to_vec(), 30, &steps[..4], &similarity)
            .map_or(f64::NAN, |(_, r)| rms_distance(&r));
    Ok(GridCalibration {
        distortion: model,
        image_size_px: [shot.image.width(), shot.image.height()],
        beads_found: beads.len(),
        beads_used: matched.len(),
        fit_rms_px,
        undistorted_rms_px,
        coverage,
        largest_shift_px: model.largest_shift_px(),
        pitch_px: params[2].hypot(params[3]),
    })
}
