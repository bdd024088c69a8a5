//! `robossis export`: the twin's model as MuJoCo MJCF with its controller sidecar, and the
//! planned actuator setpoints as CSV, for the independent cross-check in `tests/mujoco/`; the
//! X-ray scene as STL meshes with their attenuation and the views' rigs, for the one in
//! `tests/gvxr/`.

use std::path::Path;

use sim::{ActuatorTrajectory, TwinModel};

use crate::error::{Result, ResultExt};
use crate::pipeline;

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).environment(format!("cannot create {}", dir.display()))?;
    }
    imaging::io::write_atomic(path, bytes).environment(format!("cannot write {}", path.display()))
}

/// `robossis export mjcf [SCENARIO] --out OUT.xml [--substeps N]`: OUT.xml and OUT.json, MuJoCo
/// stepping `substeps` times per control step.
pub fn mjcf(scenario: Option<&Path>, out: &Path, substeps: usize) -> Result<String> {
    let (prep, name) = crate::commands::run::load(scenario)?;
    let model = TwinModel::new(
        prep.robot.clone(),
        prep.anatomy.clone(),
        &prep.robot.base_from_ring_home,
        prep.twin_options,
    )
    .bad_input("the twin's model")?;
    let (xml, sidecar) = sim::export::to_mjcf(&model, substeps).bad_input("export mjcf")?;
    let json = serde_json::to_vec_pretty(&sidecar).environment("cannot serialize the sidecar")?;
    let sidecar_path = out.with_extension("json");
    write(out, xml.as_bytes())?;
    write(&sidecar_path, &json)?;
    Ok(format!(
        "scenario {name}: wrote {} (MJCF) and {} (controller and muscles)",
        out.display(),
        sidecar_path.display()
    ))
}

/// `robossis export trajectory [SCENARIO] --out OUT.csv`: the setpoints and rates of every twin
/// step of the plan `robossis run` makes (from the synthetic X-rays), held to the end of the
/// hold. Row k is the target of the step that ends at its time.
pub fn trajectory(scenario: Option<&Path>, out: &Path) -> Result<String> {
    let (prep, name) = crate::commands::run::load(scenario)?;
    let acq = pipeline::acquire(&prep)?;
    let pipeline::Sized { prep, est, .. } = pipeline::estimate_sized(prep, acq)?;
    let (plan, _) = pipeline::plan(&prep, &est.marker_from_proximal, &est.marker_from_distal)?;
    let trajectory = ActuatorTrajectory::from_plan(&plan).check_failed("the plan's setpoints")?;
    let dt = prep.twin_options.dt_s;
    let steps = ((plan.duration_s() + prep.scenario.simulation.hold_s) / dt).round() as usize;
    let csv = sim::twin::trajectory_csv(&prep.robot, &trajectory, dt, steps);
    write(out, csv.as_bytes())?;
    Ok(format!(
        "scenario {name}: wrote {} ({} rows at {} ms, {:.1} s)",
        out.display(),
        steps + 1,
        dt * 1e3,
        steps as f64 * dt
    ))
}

/// Each fragment's CT bone surface posed at `marker_from_fragment` (its CT frame is its mesh
/// frame) written as an STL in `out`, with the registration's DRR path lengths of it in both
/// views as float32 files; their description for scene.json.
fn ct_drrs(
    prep: &crate::pipeline::Prepared,
    isocenter: &nalgebra::Point3<f64>,
    marker_from_fragment: [nalgebra::Isometry3<f64>; 2],
    out: &Path,
) -> Result<Vec<serde_json::Value>> {
    let ct = crate::pipeline::register::ct_fragments(prep)?;
    let mut described = Vec::new();
    for (k, name) in ["proximal", "distal"].iter().enumerate() {
        let bone = &ct.bodies[k].parts[0].0;
        let file = format!("ct_{name}.stl");
        let bytes = imaging::scene::stl_bytes_mm(&bone.transformed(&marker_from_fragment[k]))
            .environment("cannot write the STL")?;
        write(&out.join(&file), &bytes)?;
        let alone = imaging::register::RigidBody {
            parts: vec![(bone.clone(), 1.0)],
        };
        let mut drrs = Vec::new();
        for v in 0..2 {
            let (g, pose) = crate::pipeline::acquire::view(&prep.scenario, isocenter, v)?;
            let lengths = imaging::register::drr::drr(&alone, &marker_from_fragment[k], &g, &pose);
            let bytes: Vec<u8> = lengths
                .iter()
                .flat_map(|m| ((m * 1e3) as f32).to_le_bytes())
                .collect();
            let drr_file = format!("ct_{name}_view{}.f32", v + 1);
            write(&out.join(&drr_file), &bytes)?;
            drrs.push(drr_file);
        }
        described.push(serde_json::json!({
            "name": format!("{name} fragment (CT)"),
            "file": file,
            "drr_path_length_mm": drrs,
        }));
    }
    Ok(described)
}

/// An attenuator's materials and their signed shares, by name.
fn materials(attenuation: &imaging::Attenuator) -> serde_json::Value {
    attenuation
        .parts()
        .into_iter()
        .map(|(m, share)| (m.name().to_string(), serde_json::json!(share)))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// `robossis export xray-scene [SCENARIO] --out DIR`: every body the renderer traces as a closed
/// STL mesh in the marker frame (mm), and `DIR/scene.json` with each body's attenuation (net of
/// what it displaces, 1/m, at the reference energy, and as signed shares of materials), the
/// beam's energy bins with each material's attenuation at them, and each view's rig (source, detector centre, detector axes, pixels),
/// the same as `robossis xray render` uses. Beside them, for the DRR's cross-check, each
/// fragment's CT surface (as registration resamples it) posed at its true place, and the
/// registration's DRR of it in each view: its path length through the CT surface, mm.
pub fn xray_scene(scenario: Option<&Path>, out: &Path) -> Result<String> {
    let (prep, name) = crate::commands::run::load(scenario)?;
    let (phantom, isocenter, marker_from_proximal, marker_from_distal) =
        crate::pipeline::acquire::phantom(&prep.scenario, &prep.anatomy);
    let meshes = imaging::scene::scene_meshes(&phantom.scene()).bad_input("export xray-scene")?;
    let mut bodies = Vec::new();
    for (k, body) in meshes.iter().enumerate() {
        let file = format!("body{k:02}.stl");
        let bytes = imaging::scene::stl_bytes_mm(&body.mesh_in_marker)
            .environment("cannot write the STL")?;
        write(&out.join(&file), &bytes)?;
        bodies.push(serde_json::json!({
            "name": body.name, "file": file, "mu_per_m": body.attenuation.mu_per_m(),
            "materials": materials(&body.attenuation),
        }));
    }
    let mut views = Vec::new();
    for k in 0..2 {
        let (g, pose) = crate::pipeline::acquire::view(&prep.scenario, &isocenter, k)?;
        let source = pose.origin_in_marker.coords;
        let pitch = g.pitch_m();
        let centre = source
            + pose.w * g.sid_m()
            + pose.u * ((0.5 * f64::from(g.width_px) - g.principal_point_px[0]) * pitch)
            + pose.v * ((0.5 * f64::from(g.height_px) - g.principal_point_px[1]) * pitch);
        let mm = |v: nalgebra::Vector3<f64>| [v.x * 1e3, v.y * 1e3, v.z * 1e3];
        views.push(serde_json::json!({
            "image": format!("view{}.png", k + 1),
            "projection": g.projection,
            "source_mm": mm(source),
            "detector_centre_mm": mm(centre),
            "u": pose.u.as_slice(),
            "v": pose.v.as_slice(),
            "pixel_pitch_mm": g.pixel_pitch_mm,
            "size_px": [g.width_px, g.height_px],
            "field_of_view_diameter_mm": g.field_of_view_diameter_mm,
        }));
    }
    let ct_fragments = ct_drrs(
        &prep,
        &isocenter,
        [marker_from_proximal, marker_from_distal],
        out,
    )?;
    let bins = crate::pipeline::acquire::spectrum(&prep.scenario.carm).bins();
    let scene = serde_json::json!({
        "scenario": name,
        "frame": "marker (mm); u runs along image columns, v along rows (row 0 first)",
        "attenuation": "mu_per_m adds over what the body displaces; transmission = exp(-sum mu L)",
        "materials_note": "each body's materials and signed volume shares; a material's mu(E) \
                           is its reference_mu_per_m (60 keV) times its energy dependence",
        "reference_mu_per_m": imaging::Material::ALL
            .iter()
            .map(|m| (m.name().to_string(), serde_json::json!(m.reference_mu_per_m())))
            .collect::<serde_json::Map<_, _>>(),
        "spectrum": bins
            .iter()
            .map(|b| [f64::from(b.energy_kev), b.weight])
            .collect::<Vec<_>>(),
        "mu_per_m_at_bins": imaging::Material::ALL
            .iter()
            .map(|m| {
                let mu: Vec<f64> = bins.iter().map(|b| m.mu_per_m(b.energy_kev)).collect();
                (m.name().to_string(), serde_json::json!(mu))
            })
            .collect::<serde_json::Map<_, _>>(),
        "bodies": bodies,
        "views": views,
        "ct_fragments": ct_fragments,
        "ct_note": "each fragment's CT surface (imaging.ct_voxel_mm, resampled and segmented \
                    again) at its true pose, not rendered; drr_path_length_mm: the \
                    registration's DRR of it per view (the mean of 2 x 2 rays per pixel), \
                    float32 little-endian, rows x columns of size_px, mm",
    });
    let json = serde_json::to_vec_pretty(&scene).environment("cannot serialize the scene")?;
    write(&out.join("scene.json"), &json)?;
    Ok(format!(
        "scenario {name}: wrote {} meshes and {}",
        meshes.len(),
        out.join("scene.json").display()
    ))
}
