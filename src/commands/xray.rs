//! `robossis xray render|detect|locate`: the acquisition stage (scenario -> phantom -> two
//! synthetic radiographs with sidecars) and the detection and triangulation stages on image files.

use std::path::{Path, PathBuf};

use imaging::calibrate::GridCalibration;
use imaging::geometry::Sidecar;
use imaging::io::{read_view, write_atomic, write_view};
use imaging::{Detection, Method, Triangulation, triangulate};
use nalgebra::{Isometry3, Point3, Vector3};
use serde_json::json;
use sim::PoseRecord;
use sim::scenario::Scenario;

use crate::error::{Error, Result, ResultExt};

/// One rendered view.
pub struct RenderedView {
    /// Where the PNG was written.
    pub path: PathBuf,
}

fn axis_json(pose: &Isometry3<f64>) -> serde_json::Value {
    let p = pose.translation.vector * 1e3;
    let d = pose.rotation * Vector3::z();
    json!({ "point_mm": [p.x, p.y, p.z], "direction": [d.x, d.y, d.z] })
}

/// Render both views of a scenario into `out_dir` (view1.png/.json, view2.png/.json).
pub fn render_views(
    scenario: &Scenario,
    scenario_dir: Option<&Path>,
    out_dir: &Path,
) -> Result<Vec<RenderedView>> {
    let prep = crate::pipeline::prepare::prepare(scenario.clone(), scenario_dir)?;
    let acq = crate::pipeline::acquire::acquire(&prep)?;
    std::fs::create_dir_all(out_dir).environment(format!("cannot create {}", out_dir.display()))?;
    let (marker_from_proximal, marker_from_distal) =
        (acq.marker_from_proximal, acq.marker_from_distal);
    let anatomy = &prep.anatomy;
    let mut views = Vec::new();
    for (k, ((image, geometry), pose)) in acq
        .images
        .iter()
        .zip(&acq.geometries)
        .zip(&acq.true_poses)
        .enumerate()
    {
        let theta = scenario.carm.view_angles_deg[k];
        let coin_centre = pose.project(geometry, &Point3::origin());
        // The coin's mid-plane circle as projected: the ellipse a perfect detector would fit.
        let r = 0.5e-3 * scenario.marker.diameter_mm;
        let rim: Vec<[f64; 2]> = (0..72)
            .filter_map(|k| {
                let a = std::f64::consts::TAU * f64::from(k) / 72.0;
                pose.project(geometry, &Point3::new(r * a.cos(), r * a.sin(), 0.0))
            })
            .collect();
        let ellipse = imaging::detect::fit_ellipse(&rim);
        let truth = json!({
            "theta_deg": theta,
            "coin_pose_in_marker": PoseRecord::from(&Isometry3::identity()),
            "projected_ellipse": ellipse,
            "view_origin_in_marker_mm": (pose.origin_in_marker.coords * 1e3).as_slice(),
            "coin_centre_px": coin_centre,
            "proximal": axis_json(&marker_from_proximal),
            "distal": axis_json(&marker_from_distal),
            "proximal_from_distal": PoseRecord::from(&anatomy.proximal_from_distal_start),
        });
        let path = out_dir.join(format!("view{}.png", k + 1));
        write_view(
            &path,
            image,
            &Sidecar {
                geometry: geometry.clone(),
                truth: Some(truth),
            },
        )
        .environment("cannot write the view")?;
        views.push(RenderedView { path });
    }
    if let Some(intensifier) = &acq.intensifier {
        let path = out_dir.join("grid.png");
        let truth = json!({
            "distortion": intensifier.truth,
            "grid_pitch_mm": intensifier.plate.pitch_mm,
            "grid_bead_diameter_mm": intensifier.plate.bead_diameter_mm,
        });
        write_view(
            &path,
            &intensifier.grid_shot,
            &Sidecar {
                geometry: acq.geometries[0].clone(),
                truth: Some(truth),
            },
        )
        .environment("cannot write the calibration-grid shot")?;
        views.push(RenderedView { path });
    }
    Ok(views)
}

/// What `xray detect` must find for exit 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    /// The coin (a calibration shot: the view angle and the scale).
    Coin,
    /// Both fragments' centrelines.
    Fragments,
    /// The coin and both fragments (what `locate` needs).
    All,
    /// One fragment's centreline, found with the other or alone in the field.
    Fragment(imaging::Holder),
}

fn marker_json(m: &imaging::MarkerDetection) -> serde_json::Value {
    json!({
        "centre_px": m.ellipse.centre_px,
        "major_px": m.ellipse.major_px,
        "minor_px": m.ellipse.minor_px,
        "angle_deg": m.ellipse.angle_rad.to_degrees(),
        "fit_rms_px": m.fit_rms_px,
        "arc_coverage": m.arc_coverage,
        "theta_sigma_deg": m.theta_sigma_deg,
        "contrast_read": m.contrast_read,
        "contrast_primary": m.contrast_primary,
        "blur_px": m.blur_px,
        "beam_hardening": m.beam_hardening,
        "profile_rms": m.profile_rms,
        "outline_px": m.outline_px,
    })
}

fn centreline_json(c: &imaging::Centreline) -> serde_json::Value {
    json!({ "end_px": c.end_px, "end_sigma_px": c.end_sigma_px, "far_px": c.far_px, "rms_px": c.rms_px, "samples": c.samples, "effective_samples": c.effective_samples, "fit_length_px": c.fit_length_px, "half_width_px": c.half_width_px })
}

fn fragments_json(f: &imaging::detect::Fragments) -> serde_json::Value {
    json!({ "proximal": centreline_json(&f.proximal), "distal": centreline_json(&f.distal) })
}

/// What one view shows, as JSON: each item found with its quality figures, and each item not
/// found or refused under `refusals` with the reason.
pub fn survey_json(path: &Path, survey: &imaging::detect::Survey) -> serde_json::Value {
    let mut value = json!({
        "image": path.display().to_string(),
        "field": { "centre_px": survey.field.centre_px, "radius_px": survey.field.radius_px },
    });
    let mut refusals = Vec::new();
    match &survey.marker {
        Ok(m) => {
            value["marker"] = marker_json(m);
            value["theta_paper_deg"] = json!(m.theta_paper_deg);
            value["theta_deg"] = json!(m.theta_deg);
            value["scale_mm_per_px"] = json!(m.scale_mm_per_px);
        }
        Err(e) => refusals.push(json!({ "item": "coin", "reason": e.to_string() })),
    }
    match &survey.fragments {
        Ok(f) => {
            value["fragments"] = fragments_json(f);
            value["pins"] = json!(f.pins);
        }
        Err(e) => refusals.push(json!({ "item": "fragments", "reason": e.to_string() })),
    }
    if let Some(lone) = &survey.lone_fragment {
        let mut line = centreline_json(&lone.centreline);
        line["fragment"] = json!(lone.holder);
        value["lone_fragment"] = line;
        value["pins"] = json!(lone.pins);
    }
    value["refusals"] = json!(refusals);
    value
}

/// Read a grid calibration written by `xray calibrate`, checked.
pub fn read_calibration(path: &Path) -> Result<GridCalibration> {
    let text = std::fs::read_to_string(path).bad_input(format!(
        "--distortion {}: cannot read the calibration",
        path.display()
    ))?;
    let calibration: GridCalibration = serde_json::from_str(&text).map_err(|e| {
        Error::bad_input(format!(
            "--distortion {}: {e} (write it with `robossis xray calibrate`)",
            path.display()
        ))
    })?;
    calibration.correction.validate().map_err(|problem| {
        Error::bad_input(format!(
            "--distortion {}: correction: {problem}",
            path.display()
        ))
    })?;
    Ok(calibration)
}

/// `xray calibrate`: the intensifier's distortion fitted to a calibration-grid shot, written
/// (or returned for printing).
pub fn calibrate_command(
    shot: &Path,
    plate: &imaging::calibrate::GridPlate,
    json_out: Option<&Path>,
) -> Result<serde_json::Value> {
    plate.validate().map_err(|(field, problem)| {
        let flag = match field.as_str() {
            "pitch_mm" => "--pitch-mm",
            "bead_diameter_mm" => "--bead-mm",
            _ => "--turn-deg",
        };
        Error::bad_input(format!("{flag}: {problem}"))
    })?;
    let (image, sidecar) = read_view(shot).bad_input(format!("{}", shot.display()))?;
    let calibration = imaging::calibrate::calibrate(&imaging::calibrate::GridShot {
        image: &image,
        geometry: &sidecar.geometry,
        plate,
    })
    .map_err(|e| match e {
        imaging::ImagingError::SizeMismatch { .. } => {
            Error::bad_input(format!("{}: {e}", shot.display()))
        }
        e => Error::check_failed(format!("{}: {e}", shot.display())),
    })?;
    let value = json!(calibration);
    if let Some(path) = json_out {
        write_json(path, &value)?;
    }
    Ok(value)
}

/// A view resampled onto the ideal detector plane with `calibration` (an image of another size
/// than the grid shot's is bad input).
fn corrected(
    path: &Path,
    image: imaging::Image16,
    sidecar: Sidecar,
    calibration: &GridCalibration,
) -> Result<(imaging::Image16, Sidecar)> {
    let size = [image.width(), image.height()];
    if size != calibration.image_size_px {
        return Err(Error::bad_input(format!(
            "{}: the image is {}x{} px but the distortion was fitted to a {}x{} px grid shot",
            path.display(),
            size[0],
            size[1],
            calibration.image_size_px[0],
            calibration.image_size_px[1]
        )));
    }
    if let Some(p) = imaging::render::fold_in_field(&calibration.correction, &sidecar.geometry) {
        return Err(Error::bad_input(format!(
            "{}: the calibration's correction folds this view's field over near ({:.0}, {:.0}) px",
            path.display(),
            p[0],
            p[1]
        )));
    }
    let out = imaging::calibrate::correct(&imaging::calibrate::Correction {
        image: &image,
        geometry: &sidecar.geometry,
        map: &calibration.correction,
    });
    Ok((
        out.image,
        Sidecar {
            geometry: out.geometry,
            ..sidecar
        },
    ))
}

/// Read one view (corrected with `calibration` when given) and survey it: a file that cannot
/// be read, or whose sidecar does not match the image, is bad input.
fn survey_file(
    path: &Path,
    options: &imaging::DetectOptions,
    calibration: Option<&GridCalibration>,
) -> Result<(imaging::Image16, Sidecar, imaging::detect::Survey)> {
    let (image, sidecar) = read_view(path).bad_input(format!("{}", path.display()))?;
    let (image, sidecar) = match calibration {
        Some(c) => corrected(path, image, sidecar, c)?,
        None => (image, sidecar),
    };
    let survey = match imaging::detect::survey(&image, &sidecar.geometry, options) {
        Ok(s) => s,
        Err(e @ imaging::ImagingError::SizeMismatch { .. }) => {
            return Err(Error::bad_input(format!("{}: {e}", path.display())));
        }
        Err(e) => return Err(Error::check_failed(format!("{}: {e}", path.display()))),
    };
    Ok((image, sidecar, survey))
}

/// Read and detect both views of a pair together (a view whose fragments overlap in projection
/// takes its fracture ends' rows from the other: `imaging::detect::both_views`), or exit 1
/// naming the first view and item that is missing or refused.
fn detect_pair_files(
    paths: [&Path; 2],
    options: &imaging::DetectOptions,
    calibration: Option<&GridCalibration>,
) -> Result<[(imaging::Image16, Sidecar, Detection); 2]> {
    let read = |path: &Path| -> Result<(imaging::Image16, Sidecar)> {
        let (image, sidecar) = read_view(path).bad_input(format!("{}", path.display()))?;
        match calibration {
            Some(c) => corrected(path, image, sidecar, c),
            None => Ok((image, sidecar)),
        }
    };
    let (a, b) = (read(paths[0])?, read(paths[1])?);
    let found =
        imaging::detect::detect_both([(&a.0, &a.1.geometry), (&b.0, &b.1.geometry)], options);
    let finish =
        |path: &Path,
         (image, sidecar): (imaging::Image16, Sidecar),
         detection: std::result::Result<Detection, imaging::ImagingError>| {
            detection.map(|d| (image, sidecar, d)).map_err(|e| match e {
                imaging::ImagingError::SizeMismatch { .. } => {
                    Error::bad_input(format!("{}: {e}", path.display()))
                }
                e => Error::check_failed(format!("{}: {e}", path.display())),
            })
        };
    let [da, db] = found;
    let (a, b) = (finish(paths[0], a, da)?, finish(paths[1], b, db)?);
    Ok([a, b])
}

fn write_json(path: &Path, value: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_vec_pretty(value).environment("cannot serialize")?;
    write_atomic(path, &text).environment("cannot write the JSON")
}

/// `xray detect`: the report of what the view shows (written and returned whatever was found)
/// and, when what `need` asks for is missing, the failed check naming the view and the item.
pub fn detect_command(
    image: &Path,
    overlay: Option<&Path>,
    json_out: Option<&Path>,
    options: &imaging::DetectOptions,
    need: Need,
    calibration: Option<&GridCalibration>,
) -> Result<(serde_json::Value, Option<Error>)> {
    let (img, _, survey) = survey_file(image, options, calibration)?;
    let value = survey_json(image, &survey);
    if let Some(path) = overlay {
        let picture = imaging::detect::overlay_survey(&img, &survey);
        let mut bytes = std::io::Cursor::new(Vec::new());
        picture
            .write_to(&mut bytes, image::ImageFormat::Png)
            .environment("cannot encode the overlay")?;
        write_atomic(path, bytes.get_ref()).environment("cannot write the overlay")?;
    }
    if let Some(path) = json_out {
        write_json(path, &value)?;
    }
    let (coin, fragments) = (
        matches!(need, Need::Coin | Need::All),
        matches!(need, Need::Fragments | Need::All),
    );
    let mut missing = [
        (coin, survey.marker.as_ref().err()),
        (fragments, survey.fragments.as_ref().err()),
    ]
    .into_iter()
    .filter_map(|(needed, e)| e.filter(|_| needed))
    .map(ToString::to_string)
    .collect::<Vec<_>>();
    if let (Need::Fragment(holder), Err(e)) = (need, &survey.fragments) {
        let alone = survey.lone_fragment.as_ref().map(|l| l.holder);
        if alone != Some(holder) {
            let name = holder.name();
            missing.push(match alone {
                Some(_) => format!("{e}; the fragment alone in the field is not the {name} one"),
                None => e.to_string(),
            });
        }
    }
    let unmet = (!missing.is_empty())
        .then(|| Error::check_failed(format!("{}: {}", image.display(), missing.join("; "))));
    Ok((value, unmet))
}

/// Triangulation of two detected views as JSON.
pub fn triangulation_json(
    t: &Triangulation,
    thetas: [f64; 2],
    pins: [Option<Vector3<f64>>; 2],
) -> serde_json::Value {
    let axis = |a: &imaging::ShaftAxis| {
        let p = a.point_in_marker.coords * 1e3;
        json!({ "point_mm": [p.x, p.y, p.z], "direction": [a.direction.x, a.direction.y, a.direction.z] })
    };
    // With both fragments' pins seen, their frames (the pins taken at the same angle in each)
    // give the axial rotation too; without, it is not measured.
    let (distal_from_proximal, measured) = match pins {
        [Some(p), Some(d)] => {
            let proximal = imaging::fragment_frame(&t.proximal, &p, 0.0);
            let distal = imaging::fragment_frame(&t.distal, &d, 0.0);
            (distal.inverse() * proximal, true)
        }
        _ => (t.proximal_from_distal().inverse(), false),
    };
    let distal_from_proximal = PoseRecord::from(&distal_from_proximal);
    json!({
        "method": t.method,
        "views_theta_deg": thetas,
        "proximal": axis(&t.proximal),
        "distal": axis(&t.distal),
        "distal_from_proximal": distal_from_proximal,
        "axial_rotation_measured": measured,
    })
}

/// `xray locate`: the axes by the edge method; with the fragments' meshes, each registered to
/// both views and the correction towards the default scenario's target.
pub fn locate_command(
    views: [&Path; 2],
    method: Method,
    json_out: Option<&Path>,
    options: &imaging::DetectOptions,
    calibration: Option<&GridCalibration>,
    meshes: Option<&crate::commands::xray_meshes::FragmentMeshes<'_>>,
) -> Result<serde_json::Value> {
    let [a, b] = detect_pair_files(views, options, calibration)?;
    if a.1.geometry.marker != b.1.geometry.marker {
        return Err(Error::bad_input(format!(
            "{} and {} disagree on the marker size: the two views must show the same coin",
            views[0].display(),
            views[1].display()
        )));
    }
    let pairs = [(&a.1.geometry, &a.2), (&b.1.geometry, &b.2)];
    // Views that cannot be triangulated (too close in angle) are degenerate input, as in `run`.
    let t = triangulate(pairs, method).bad_input("triangulation")?;
    let pins = imaging::pin_directions(pairs, &t);
    let mut value = triangulation_json(&t, [a.2.marker.theta_deg, b.2.marker.theta_deg], pins);
    value["uncertainty"] = crate::sinks::report::uncertainty_json(pairs, &t);
    if let Some(meshes) = meshes {
        // The target: the template's intact relation of the frames (the default scenario's
        // femur unless --template names one).
        let target = meshes.target()?;
        let edges = (
            t.proximal.marker_from_fragment(),
            t.distal.marker_from_fragment(),
        );
        let registered = crate::commands::xray_meshes::register_meshes(
            [(&a.1.geometry, &a.2, &a.0), (&b.1.geometry, &b.2, &b.0)],
            &edges,
            meshes,
            &target,
        )?;
        for key in ["registration", "target", "correction"] {
            value[key] = registered[key].clone();
        }
    }
    if let Some(path) = json_out {
        write_json(path, &value)?;
    }
    Ok(value)
}

/// `xray skeleton`: our Zhang-Suen thinning of an 8-bit mask.
pub fn skeleton_command(mask: &Path, out: &Path) -> Result<()> {
    let decoded = image::open(mask)
        .bad_input(format!("{}: not a readable image", mask.display()))?
        .to_luma8();
    let (w, h) = (decoded.width() as usize, decoded.height() as usize);
    let mut binary = imaging::image::Binary::new(w, h);
    for (x, y, p) in decoded.enumerate_pixels() {
        binary.pixels[y as usize * w + x as usize] = p[0] > 0;
    }
    imaging::image::thin(&mut binary);
    let skeleton = image::GrayImage::from_fn(w as u32, h as u32, |x, y| {
        image::Luma([if binary.pixels[y as usize * w + x as usize] {
            255
        } else {
            0
        }])
    });
    let mut bytes = std::io::Cursor::new(Vec::new());
    skeleton
        .write_to(&mut bytes, image::ImageFormat::Png)
        .environment("cannot encode")?;
    write_atomic(out, bytes.get_ref()).environment("cannot write")
}
