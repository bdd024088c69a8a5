//! `robossis xray render|detect|locate`: the acquisition stage (scenario -> phantom -> two
//! synthetic radiographs with sidecars) and the detection and triangulation stages on image files.

use std::path::{Path, PathBuf};

use anyhow::Context;
use imaging::io::{Sidecar, read_view, write_atomic, write_view};
use imaging::{
    Detection, FragmentShape, MarkerSize, Method, Phantom, Projection, ProximalSide, RenderOptions,
    Triangulation, ViewGeometry, ViewPose, detect, render, triangulate,
};
use nalgebra::{Isometry3, Point3, Vector3};
use serde_json::json;
use sim::scenario::Scenario;
use sim::{Anatomy, PoseRecord};

use crate::cli::Failure;

/// One rendered view.
pub struct RenderedView {
    /// Where the PNG was written.
    pub path: PathBuf,
}

/// A femur surface mesh and where the proximal fragment's frame sits in it.
#[derive(Debug, Clone)]
pub struct FemurMesh {
    /// The whole femur, metres.
    pub mesh: std::sync::Arc<imaging::TriangleMesh>,
    /// The proximal fragment frame (origin on the fitted shaft axis at the fracture, z
    /// distal along it, x anterior) in mesh coordinates, inverted.
    pub proximal_from_mesh: Isometry3<f64>,
}

/// Load `femur.mesh` of a scenario (relative to `scenario_dir`), and place the fracture on its
/// fitted shaft axis.
pub fn load_femur_mesh(
    scenario: &Scenario,
    scenario_dir: Option<&Path>,
) -> Result<Option<FemurMesh>, Failure> {
    let Some(file) = &scenario.femur.mesh else {
        return Ok(None);
    };
    let path = scenario_dir.map_or_else(|| Path::new(file).to_path_buf(), |d| d.join(file));
    let bad = |e: anyhow::Error| Failure::BadInput(e.context(format!("femur.mesh = \"{file}\"")));
    let bytes = std::fs::read(&path)
        .with_context(|| format!("cannot read {}", path.display()))
        .map_err(bad)?;
    let mesh = imaging::TriangleMesh::from_stl(&bytes, &path.display().to_string())
        .map_err(|e| bad(e.into()))?;
    // The femur bows (the gait2392 one by some 10 degrees over its proximal shaft): the axis
    // is fitted locally, over 15 % of the length either side of the fracture.
    let along = -Vector3::y();
    let level = scenario.fracture.level;
    let (point, axis) = mesh
        .shaft_axis(&along, (level - 0.15).max(0.0), (level + 0.15).min(1.0))
        .ok_or_else(|| {
            bad(anyhow::anyhow!(
                "no shaft axis: the mesh has no extent along y"
            ))
        })?;
    let (lo, hi) = mesh.extent_along(&along);
    let target = lo + level * (hi - lo);
    let s = (target - point.coords.dot(&along)) / axis.dot(&along);
    let fracture = point + axis * s;
    let x = (Vector3::x() - axis * axis.x).normalize();
    let y = axis.cross(&x);
    let rotation =
        nalgebra::UnitQuaternion::from_matrix(&nalgebra::Matrix3::from_columns(&[x, y, axis]));
    let mesh_from_proximal =
        Isometry3::from_parts(nalgebra::Translation3::from(fracture.coords), rotation);
    Ok(Some(FemurMesh {
        mesh: std::sync::Arc::new(mesh),
        proximal_from_mesh: mesh_from_proximal.inverse(),
    }))
}

/// The phantom of the anatomy in the marker frame, and the isocentre (the fracture).
pub fn phantom(
    scenario: &Scenario,
    anatomy: &Anatomy,
    femur_mesh: Option<&FemurMesh>,
) -> (Phantom, Point3<f64>, Isometry3<f64>, Isometry3<f64>) {
    let base_from_marker = scenario.base_from_marker(&anatomy.base_from_proximal);
    let marker_from_proximal = base_from_marker.inverse() * anatomy.base_from_proximal;
    let marker_from_distal = marker_from_proximal * anatomy.proximal_from_distal_start;
    let normal = anatomy.fracture.plane_normal();
    let z = |pose: &Isometry3<f64>| pose.rotation * Vector3::z();
    let origin = |pose: &Isometry3<f64>| Point3::from(pose.translation.vector);
    let phantom = Phantom {
        fragments: [
            FragmentShape {
                end_in_marker: origin(&marker_from_proximal),
                into_fragment: -z(&marker_from_proximal),
                length_m: anatomy.proximal.length_m,
                cut_normal: marker_from_proximal.rotation * normal,
            },
            FragmentShape {
                end_in_marker: origin(&marker_from_distal),
                into_fragment: z(&marker_from_distal),
                length_m: anatomy.distal.length_m,
                cut_normal: -(marker_from_distal.rotation * normal),
            },
        ],
        outer_radius_m: anatomy.femur.outer_radius_m,
        canal_radius_m: anatomy.femur.canal_radius_m,
        thigh_axis: (origin(&marker_from_proximal), z(&marker_from_proximal)),
        thigh_radius_m: 0.5e-3 * scenario.femur.thigh_diameter_mm,
        thigh_length_m: 0.6,
        marker: MarkerSize {
            diameter_mm: scenario.marker.diameter_mm,
            thickness_mm: scenario.marker.thickness_mm,
        },
        pins: if scenario.pins.in_view {
            let p = &scenario.pins;
            let across = p.direction_in_fragment() * (1e-3 * p.visible_length_mm);
            let radius = 0.5e-3 * p.diameter_mm;
            let place = |frame: &Isometry3<f64>, z: f64| {
                let base = Point3::new(0.0, 0.0, z);
                (frame * base, frame * (base + across), radius)
            };
            p.proximal_positions_mm
                .iter()
                .map(|d| place(&marker_from_proximal, -1e-3 * d))
                .chain(
                    p.distal_positions_mm
                        .iter()
                        .map(|d| place(&marker_from_distal, 1e-3 * d)),
                )
                .collect()
        } else {
            Vec::new()
        },
        mesh: femur_mesh.map(|m| imaging::MeshFragments {
            mesh: m.mesh.clone(),
            marker_from_mesh: [
                marker_from_proximal * m.proximal_from_mesh,
                marker_from_distal * m.proximal_from_mesh,
            ],
        }),
    };
    (
        phantom,
        origin(&marker_from_proximal),
        marker_from_proximal,
        marker_from_distal,
    )
}

/// The sidecar geometry of view `k` of a scenario.
pub fn view_geometry(scenario: &Scenario, k: usize) -> Result<ViewGeometry, Failure> {
    let c = &scenario.carm;
    let projection = match c.projection.as_str() {
        "perspective" => Projection::Perspective,
        "parallel" => Projection::Parallel,
        other => {
            return Err(Failure::BadInput(anyhow::anyhow!(
                "carm.projection = \"{other}\": allowed are \"perspective\" and \"parallel\""
            )));
        }
    };
    let g = ViewGeometry {
        projection,
        source_to_detector_mm: c.source_to_detector_mm,
        source_to_isocenter_mm: c.source_to_isocenter_mm,
        pixel_pitch_mm: c.pixel_pitch_mm,
        width_px: c.size_px[0],
        height_px: c.size_px[1],
        principal_point_px: [0.5 * f64::from(c.size_px[0]), 0.5 * f64::from(c.size_px[1])],
        field_of_view_diameter_mm: Some(c.field_of_view_diameter_mm),
        angle_sign: if c.view_angles_deg[k] < 0.0 { -1 } else { 1 },
        marker: MarkerSize {
            diameter_mm: scenario.marker.diameter_mm,
            thickness_mm: scenario.marker.thickness_mm,
        },
        proximal_side: ProximalSide::Top,
        intensity: "transmission".into(),
        pixel_center_convention: "i+0.5".into(),
    };
    g.validate().map_err(|(field, problem)| {
        Failure::BadInput(anyhow::anyhow!("carm/marker: {field}: {problem}"))
    })?;
    if !(1.0..=89.0).contains(&c.view_angles_deg[k].abs()) {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "carm.view_angles_deg[{k}] = {}: each view must be 1 to 89 degrees from face-on (the marker's angle is undefined at 0)",
            c.view_angles_deg[k]
        )));
    }
    Ok(g)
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
) -> Result<Vec<RenderedView>, Failure> {
    let anatomy = Anatomy::new(&scenario.anatomy_spec())
        .context("the scenario's anatomy")
        .map_err(Failure::BadInput)?;
    let femur_mesh = load_femur_mesh(scenario, scenario_dir)?;
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))
        .map_err(Failure::BadInput)?;
    let (phantom, isocenter, marker_from_proximal, marker_from_distal) =
        phantom(scenario, &anatomy, femur_mesh.as_ref());
    let scene = phantom.scene();
    let mut views = Vec::new();
    for k in 0..2 {
        let geometry = view_geometry(scenario, k)?;
        let theta = scenario.carm.view_angles_deg[k];
        let pose = ViewPose::from_angle(&geometry, &isocenter, theta.to_radians());
        let options = RenderOptions {
            photons_per_pixel: scenario.carm.photons_per_pixel,
            blur_sigma_px: scenario.carm.blur_px,
            seed: scenario.carm.seed.wrapping_add(k as u64),
            ..RenderOptions::default()
        };
        let image = render(&scene, &geometry, &pose, &options);
        let coin_centre = pose.project(&geometry, &Point3::origin());
        // The coin's mid-plane circle as projected: the ellipse a perfect detector would fit.
        let r = 0.5e-3 * scenario.marker.diameter_mm;
        let rim: Vec<[f64; 2]> = (0..72)
            .filter_map(|k| {
                let a = std::f64::consts::TAU * f64::from(k) / 72.0;
                pose.project(&geometry, &Point3::new(r * a.cos(), r * a.sin(), 0.0))
            })
            .collect();
        let ellipse = imaging::ellipse::fit_ellipse(&rim);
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
            &image,
            &Sidecar {
                geometry: geometry.clone(),
                truth: Some(truth),
            },
        )
        .context("cannot write the view")
        .map_err(Failure::CheckFailed)?;
        views.push(RenderedView { path });
    }
    Ok(views)
}

fn bad(e: imaging::ImagingError) -> Failure {
    Failure::BadInput(anyhow::Error::new(e))
}

/// The detection of one view file as JSON.
pub fn detection_json(path: &Path, d: &Detection) -> serde_json::Value {
    let m = &d.marker;
    let line = |c: &imaging::Centreline| json!({ "end_px": c.end_px, "far_px": c.far_px, "rms_px": c.rms_px, "samples": c.samples });
    json!({
        "image": path.display().to_string(),
        "field": { "centre_px": d.field.centre_px, "radius_px": d.field.radius_px },
        "marker": {
            "centre_px": m.ellipse.centre_px,
            "major_px": m.ellipse.major_px,
            "minor_px": m.ellipse.minor_px,
            "angle_deg": m.ellipse.angle_rad.to_degrees(),
            "fit_rms_px": m.fit_rms_px,
            "outline_px": m.outline_px,
        },
        "theta_paper_deg": m.theta_paper_deg,
        "theta_deg": m.theta_deg,
        "scale_mm_per_px": m.scale_mm_per_px,
        "fragments": { "proximal": line(&d.proximal), "distal": line(&d.distal) },
        "pins": d.pins,
    })
}

/// Read and detect one view.
pub fn detect_file(path: &Path) -> Result<(imaging::Image16, Sidecar, Detection), Failure> {
    let (image, sidecar) = read_view(path).map_err(bad)?;
    let detection = detect(&image, &sidecar.geometry).map_err(|e| {
        Failure::BadInput(anyhow::Error::new(e).context(format!("{}", path.display())))
    })?;
    Ok((image, sidecar, detection))
}

fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), Failure> {
    let text = serde_json::to_vec_pretty(value)
        .context("cannot serialize")
        .map_err(Failure::CheckFailed)?;
    write_atomic(path, &text)
        .context("cannot write the JSON")
        .map_err(Failure::CheckFailed)
}

/// `xray detect`.
pub fn detect_command(
    image: &Path,
    overlay: Option<&Path>,
    json_out: Option<&Path>,
) -> Result<serde_json::Value, Failure> {
    let (img, _, d) = detect_file(image)?;
    let value = detection_json(image, &d);
    if let Some(path) = overlay {
        let picture = imaging::overlay::overlay(&img, &d);
        let mut bytes = std::io::Cursor::new(Vec::new());
        picture
            .write_to(&mut bytes, image::ImageFormat::Png)
            .context("cannot encode the overlay")
            .map_err(Failure::CheckFailed)?;
        write_atomic(path, bytes.get_ref())
            .context("cannot write the overlay")
            .map_err(Failure::CheckFailed)?;
    }
    if let Some(path) = json_out {
        write_json(path, &value)?;
    }
    Ok(value)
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

/// `xray locate`.
pub fn locate_command(
    views: [&Path; 2],
    method: Method,
    json_out: Option<&Path>,
) -> Result<serde_json::Value, Failure> {
    let a = detect_file(views[0])?;
    let b = detect_file(views[1])?;
    if a.1.geometry.marker != b.1.geometry.marker {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "{} and {} disagree on the marker size: the two views must show the same coin",
            views[0].display(),
            views[1].display()
        )));
    }
    let pairs = [(&a.1.geometry, &a.2), (&b.1.geometry, &b.2)];
    let t = triangulate(pairs, method).map_err(bad)?;
    let pins = imaging::pin_directions(pairs, &t);
    let value = triangulation_json(&t, [a.2.marker.theta_deg, b.2.marker.theta_deg], pins);
    if let Some(path) = json_out {
        write_json(path, &value)?;
    }
    Ok(value)
}

/// `xray skeleton`: our Zhang-Suen thinning of an 8-bit mask.
pub fn skeleton_command(mask: &Path, out: &Path) -> Result<(), Failure> {
    let decoded = image::open(mask)
        .with_context(|| format!("{}: not a readable image", mask.display()))
        .map_err(Failure::BadInput)?
        .to_luma8();
    let (w, h) = (decoded.width() as usize, decoded.height() as usize);
    let mut binary = imaging::thinning::Binary::new(w, h);
    for (x, y, p) in decoded.enumerate_pixels() {
        binary.pixels[y as usize * w + x as usize] = p[0] > 0;
    }
    imaging::thinning::thin(&mut binary);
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
        .context("cannot encode")
        .map_err(Failure::CheckFailed)?;
    write_atomic(out, bytes.get_ref())
        .context("cannot write")
        .map_err(Failure::CheckFailed)
}
