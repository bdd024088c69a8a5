//! The acquisition stage (DESIGN §2): the scenario's femur shape and template read from their
//! files, the phantom of the anatomy in the marker frame, the C-arm views' geometry, and the two
//! synthetic radiographs. `run` and `xray render` share it.

use imaging::{
    FragmentShape, MarkerSize, Phantom, Projection, ProximalSide, RenderOptions, ViewGeometry,
    ViewPose,
};
use nalgebra::{Isometry3, Point3, Vector3};
use sim::Anatomy;
use sim::scenario::{AngleReadout, ProjectionChoice, Scenario};

use crate::error::{Error, Result};
use crate::pipeline::prepare::Prepared;

/// The phantom of the anatomy in the marker frame, and the isocentre (the fracture).
pub fn phantom(
    scenario: &Scenario,
    anatomy: &Anatomy,
) -> (Phantom, Point3<f64>, Isometry3<f64>, Isometry3<f64>) {
    let base_from_marker = scenario.base_from_marker(&anatomy.base_from_proximal);
    let marker_from_proximal = base_from_marker.inverse() * anatomy.base_from_proximal;
    let marker_from_distal = marker_from_proximal * anatomy.proximal_from_distal_start;
    (
        phantom_at(
            scenario,
            anatomy,
            (&marker_from_proximal, &marker_from_distal),
        ),
        Point3::from(marker_from_proximal.translation.vector),
        marker_from_proximal,
        marker_from_distal,
    )
}

/// The phantom of the anatomy with its fragments at the given poses (marker frame, m): the
/// scenario's coin, thigh and pins with them.
pub fn phantom_at(
    scenario: &Scenario,
    anatomy: &Anatomy,
    (marker_from_proximal, marker_from_distal): (&Isometry3<f64>, &Isometry3<f64>),
) -> Phantom {
    let (marker_from_proximal, marker_from_distal) = (*marker_from_proximal, *marker_from_distal);
    let normal = anatomy.fracture.plane_normal();
    let z = |pose: &Isometry3<f64>| pose.rotation * Vector3::z();
    let origin = |pose: &Isometry3<f64>| Point3::from(pose.translation.vector);
    Phantom {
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
            tilt_deg: scenario.marker.coin_tilt_deg,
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
        // The same closed fragment meshes as every other stage (a mesh femur); the cylinder is
        // rendered exactly.
        mesh: anatomy.model.is_mesh.then(|| {
            let m = &anatomy.model;
            [
                (&m.proximal, marker_from_proximal),
                (&m.distal, marker_from_distal),
            ]
            .map(|(f, pose)| imaging::MeshFragment {
                bone: f.mesh.clone(),
                canal: f.canal.clone(),
                marker_from_fragment: pose,
            })
        }),
    }
}

/// The sidecar geometry of view `k` of a scenario.
pub fn view_geometry(scenario: &Scenario, k: usize) -> Result<ViewGeometry> {
    let c = &scenario.carm;
    let projection = match c.projection {
        ProjectionChoice::Perspective => Projection::Perspective,
        ProjectionChoice::Parallel => Projection::Parallel,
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
        reported_angle_deg: reported_angle_deg(c, k),
        reported_angle_sigma_deg: (c.angle_readout == AngleReadout::Reported)
            .then_some(c.reported_angle_sigma_deg),
        marker: MarkerSize {
            diameter_mm: scenario.marker.diameter_mm,
            thickness_mm: scenario.marker.thickness_mm,
            tilt_deg: scenario.marker.coin_tilt_deg,
        },
        proximal_side: ProximalSide::Top,
        intensity: "transmission".into(),
        pixel_center_convention: "i+0.5".into(),
    };
    g.validate()
        .map_err(|(field, problem)| Error::bad_input(format!("carm/marker: {field}: {problem}")))?;
    if c.angle_readout == AngleReadout::None
        && scenario.marker.coin_tilt_deg == 0.0
        && c.view_angles_deg[k].abs() < 1.0
    {
        return Err(Error::bad_input(format!(
            "carm.view_angles_deg[{k}] = {}: with carm.angle_readout = \"none\" and a coin face-on at 0 each view must be at least 1 degree from face-on (the coin's outline does not give the angle at 0); let the C-arm report its angle (carm.angle_readout = \"reported\"), tilt the coin (marker.coin_tilt_deg) or turn the C-arm further",
            c.view_angles_deg[k]
        )));
    }
    Ok(g)
}

/// The angle the C-arm reports for view `k`, deg: the true angle plus a Gaussian error of
/// `reported_angle_sigma_deg`, drawn from the scenario's seed on a stream of its own (the
/// images' noise keeps its draws); `None` when the C-arm reports none.
fn reported_angle_deg(c: &sim::scenario::CarmSection, k: usize) -> Option<f64> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    if c.angle_readout == AngleReadout::None {
        return None;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(c.seed);
    rng.set_stream(1 + k as u64);
    let z: f64 = StandardNormal.sample(&mut rng);
    Some(c.view_angles_deg[k] + c.reported_angle_sigma_deg * z)
}

/// View `k` of a scenario: its sidecar geometry and its true pose about `isocenter` (marker
/// frame, m).
pub fn view(
    scenario: &Scenario,
    isocenter: &Point3<f64>,
    k: usize,
) -> Result<(ViewGeometry, ViewPose)> {
    let geometry = view_geometry(scenario, k)?;
    let angle = scenario.carm.view_angles_deg[k].to_radians();
    let pose = ViewPose::from_angle(&geometry, isocenter, angle);
    Ok((geometry, pose))
}

/// Stage 2's output: the two radiographs and what is true about them.
pub struct Acquired {
    /// The images.
    pub images: Vec<imaging::Image16>,
    /// Their sidecar geometry.
    pub geometries: Vec<ViewGeometry>,
    /// The true view poses (marker frame).
    pub true_poses: Vec<ViewPose>,
    /// True fragment poses in the marker frame.
    pub marker_from_proximal: Isometry3<f64>,
    /// True fragment poses in the marker frame.
    pub marker_from_distal: Isometry3<f64>,
    /// With a distorting intensifier: its truth and the calibration-grid shot.
    pub intensifier: Option<Intensifier>,
}

/// A distorting intensifier as acquired.
pub struct Intensifier {
    /// Its true distortion (the renderer's).
    pub truth: imaging::Distortion,
    /// The calibration plate (the scenario's, checked).
    pub plate: imaging::calibrate::GridPlate,
    /// The plate alone in the beam, on view 1's detector.
    pub grid_shot: imaging::Image16,
}

/// The intensifier's distortion of a scenario's view geometry (`None`: a flat panel).
pub fn distortion(
    c: &sim::scenario::CarmSection,
    geometry: &ViewGeometry,
) -> Option<imaging::Distortion> {
    imaging::Distortion::of_intensifier(
        geometry,
        c.pincushion_percent,
        c.s_distortion_deg,
        c.distortion_centre_offset_mm,
    )
}

/// The calibration plate of a scenario's `[carm]`, checked.
pub fn grid_plate(c: &sim::scenario::CarmSection) -> Result<imaging::calibrate::GridPlate> {
    let plate = imaging::calibrate::GridPlate {
        pitch_mm: c.grid_pitch_mm,
        bead_diameter_mm: c.grid_bead_diameter_mm,
        offset_mm: [0.0, 0.0],
        rotation_rad: 0.0,
    };
    plate
        .validate()
        .map_err(|(field, problem)| Error::bad_input(format!("carm.grid_{field}: {problem}")))?;
    Ok(plate)
}

/// The beam of the scenario's `[carm]`.
pub fn spectrum(c: &sim::scenario::CarmSection) -> imaging::Spectrum {
    match c.spectrum {
        sim::scenario::SpectrumChoice::Monochromatic => imaging::Spectrum::Monochromatic,
        sim::scenario::SpectrumChoice::Tube => imaging::Spectrum::Tube {
            kvp: c.tube_voltage_kvp,
            filtration_mm_al: c.filtration_mm_al,
        },
    }
}

/// How view `k` is rendered: the scenario's photons, blur, scatter, spectrum and seed (an
/// undistorted intensifier).
pub fn render_options(c: &sim::scenario::CarmSection, k: usize) -> RenderOptions {
    RenderOptions {
        photons_per_pixel: c.photons_per_pixel,
        blur_sigma_px: c.blur_px,
        scatter_to_primary: c.scatter_to_primary,
        scatter_sigma_mm: c.scatter_sigma_mm,
        spectrum: spectrum(c),
        seed: c.seed.wrapping_add(k as u64),
        ..RenderOptions::default()
    }
}

/// Stage 2: render both views, or read them from the scenario's files.
pub fn acquire(prep: &Prepared) -> Result<Acquired> {
    let (phantom, isocenter, marker_from_proximal, marker_from_distal) =
        phantom(&prep.scenario, &prep.anatomy);
    let c = &prep.scenario.carm;
    let mut out = Acquired {
        images: Vec::new(),
        geometries: Vec::new(),
        true_poses: Vec::new(),
        marker_from_proximal,
        marker_from_distal,
        intensifier: None,
    };
    if prep.scenario.acquisition.source == sim::scenario::ViewSource::Files {
        for (k, file) in prep.scenario.acquisition.views.iter().enumerate() {
            let path = crate::pipeline::scenario_file::resolve(prep.scenario_dir.as_deref(), file);
            let (image, sidecar) = imaging::io::read_view(&path).map_err(|e| {
                Error::bad_input(format!(
                    "acquisition.views[{k}] = \"{file}\" ({}): {e}",
                    path.display()
                ))
            })?;
            // The truth (the scenario's view) is only for the report's comparisons.
            let (_, pose) = view(&prep.scenario, &isocenter, k)?;
            out.images.push(image);
            out.geometries.push(sidecar.geometry);
            out.true_poses.push(pose);
        }
        return Ok(out);
    }
    let scene = phantom.scene();
    for k in 0..2 {
        let (geometry, pose) = view(&prep.scenario, &isocenter, k)?;
        let options = RenderOptions {
            distortion: distortion(c, &geometry),
            ..render_options(c, k)
        };
        out.images
            .push(imaging::render(&scene, &geometry, &pose, &options));
        if k == 0
            && let Some(truth) = options.distortion
        {
            // The plate alone in the beam: no patient, so no scatter.
            let plate = grid_plate(c)?;
            let grid_shot = imaging::calibrate::render_grid(
                &plate,
                &geometry,
                &RenderOptions {
                    scatter_to_primary: 0.0,
                    seed: c.seed.wrapping_add(2),
                    ..options
                },
            );
            out.intensifier = Some(Intensifier {
                truth,
                plate,
                grid_shot,
            });
        }
        out.geometries.push(geometry);
        out.true_poses.push(pose);
    }
    Ok(out)
}
