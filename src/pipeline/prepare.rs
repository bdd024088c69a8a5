//! Stage 1, prepare: the scenario (ranges checked) to the models it describes: the robot with
//! its overrides, the anatomy from the femur mesh or cylinder, the plan's target from the
//! template, and the settings of every later stage.

use std::path::Path;
use std::sync::Arc;

use imaging::Method;
use nalgebra::Isometry3;
use robot_model::RobotModel;
use sim::anatomy::FemurShape;
use sim::scenario::{
    FemurShapeChoice, ImagingMethod, PlanTarget, RotationReading, RotationSource, Scenario,
    TriangulationChoice,
};
use sim::{Anatomy, CheckOptions, PinCompliance, PlanOptions, TwinOptions};

use crate::error::{Error, Result, ResultExt};

/// The models a scenario describes.
#[derive(Clone)]
pub struct Prepared {
    /// The scenario as resolved.
    pub scenario: Scenario,
    /// The robot.
    pub robot: Arc<RobotModel>,
    /// The true anatomy.
    pub anatomy: Arc<Anatomy>,
    /// The marker's pose in the base frame.
    pub base_from_marker: Isometry3<f64>,
    /// Planner settings.
    pub plan_options: PlanOptions,
    /// Check settings.
    pub check_options: CheckOptions,
    /// Twin settings.
    pub twin_options: TwinOptions,
    /// Triangulation method.
    pub method: Method,
    /// Where the plan puts the distal fragment's estimated frame in the proximal one's: the
    /// identity (coaxial) or the template's intact relation.
    pub proximal_from_distal_target: Isometry3<f64>,
    /// The folder the scenario's relative paths start from (`None`: the working directory).
    pub scenario_dir: Option<std::path::PathBuf>,
    /// `acquisition.fragment_meshes` as read (proximal, distal; CT patient coordinates, m):
    /// the registration's meshes in place of the scenario's fragments.
    pub fragment_meshes: Option<[Arc<imaging::TriangleMesh>; 2]>,
}

/// Stage 1: scenario -> models, every number checked.
pub fn prepare(scenario: Scenario, scenario_dir: Option<&Path>) -> Result<Prepared> {
    // Every number in range first (a sweep's cases come here without the file loader).
    if let Some(e) = scenario.out_of_range() {
        return Err(Error::bad_input(e));
    }
    for (index, fault) in scenario.faults.iter().enumerate() {
        fault.check(index).map_err(Error::bad_input)?;
    }
    let urdf_robot = match &scenario.robot.urdf {
        None => RobotModel::robossis().bad_input("the built-in URDF")?,
        Some(path) => {
            let full = crate::pipeline::scenario_file::resolve(scenario_dir, path);
            RobotModel::from_urdf(&full).bad_input("robot.urdf")?
        }
    };
    let overrides = scenario.robot.overrides().map_err(Error::bad_input)?;
    let robot = urdf_robot
        .with_overrides(&overrides)
        .bad_input("robot overrides")?;
    let shape = crate::pipeline::prepare::load_femur_shape(&scenario, scenario_dir)?;
    let spec = scenario.anatomy_spec(shape);
    let anatomy = Anatomy::new(&spec).bad_input("the scenario's anatomy")?;
    let base_from_marker = scenario.base_from_marker(&anatomy.base_from_proximal);
    let p = &scenario.plan;
    let plan_options = PlanOptions {
        distraction_margin_m: p.distraction_margin_mm * 1e-3,
        // The CT shows the fragments' faces: their plane and how far they reach across.
        faces: sim::Faces {
            normal_in_proximal: anatomy.fracture.plane_normal(),
            radius_m: anatomy.model.face_extent_m,
        },
        compression_m: p.compression_mm * 1e-3,
        max_speed_m_per_s: p.max_speed_mm_per_s * 1e-3,
        max_rate_rad_per_s: p.max_rate_deg_per_s.to_radians(),
        sample_rate_hz: p.sample_rate_hz,
        max_samples: (crate::pipeline::budget::MEMORY_BUDGET_BYTES
            / crate::pipeline::budget::SAMPLE_BYTES) as usize,
    };
    let method = match p.triangulation {
        TriangulationChoice::Perspective => Method::Perspective,
        TriangulationChoice::Paper => Method::Paper,
    };
    if p.rotation_from == RotationSource::Pins && !scenario.pins.in_view {
        return Err(Error::bad_input(
            "plan.rotation_from = \"pins\" needs the pins in the X-rays: set pins.in_view = true",
        ));
    }
    if p.rotation_from.reading(scenario.pins.in_view) == RotationReading::Bone
        && scenario.imaging.method == ImagingMethod::Edges
    {
        return Err(Error::bad_input(format!(
            "plan.rotation_from = {}{}: the edge method (imaging.method = \"edges\") sees only \
             the shaft's axis, not the bone's rotation about it: use imaging.method = \
             \"registration\", put the pins in view (pins.in_view = true), or take the rotation \
             from \"clinical\" or \"none\"",
            serde_json::json!(p.rotation_from),
            if p.rotation_from == RotationSource::Images {
                " with the pins out of view"
            } else {
                ""
            }
        )));
    }
    let proximal_from_distal_target = match p.target {
        PlanTarget::Coaxial => Isometry3::identity(),
        PlanTarget::Template => {
            let template = crate::pipeline::prepare::load_template_shape(
                &scenario,
                scenario_dir,
                &spec.shape,
            )?;
            let f = &spec.femur;
            sim::FemurModel::template_relation(
                &sim::anatomy::FemurSpec {
                    shape: &spec.shape,
                    length_m: f.length_m,
                    outer_radius_m: f.outer_radius_m,
                    canal_radius_m: f.canal_radius_m,
                    level: spec.fracture.level,
                    obliquity_rad: spec.fracture.obliquity_rad,
                    axis_fit_length_m: f.axis_fit_length_m,
                },
                &sim::anatomy::TemplateSpec {
                    shape: &template,
                    scale: p.template_scale,
                    extra_bow_rad: p.template_extra_bow_deg.to_radians(),
                },
            )
            .bad_input("plan.template_mesh: the template femur")?
        }
    };
    let s = &scenario.simulation;
    let twin_options = TwinOptions {
        dt_s: s.step_ms * 1e-3,
        arms: s.arms,
        substeps: s.substeps(scenario.pins.compliant),
        transient_substeps: s.transient_substeps(scenario.pins.compliant),
        pgs_iterations: s.pgs_iterations(),
        pin_compliance: if scenario.pins.compliant {
            PinCompliance::of_pins(&anatomy.distal_pins)
        } else {
            None
        },
        ..TwinOptions::default()
    };
    let a = &scenario.acquisition;
    match (a.source, a.views.len()) {
        (sim::scenario::ViewSource::Files, 2) | (sim::scenario::ViewSource::Render, 0) => {}
        (sim::scenario::ViewSource::Files, n) => {
            return Err(Error::bad_input(format!(
                "acquisition.views: {n} file(s) given; source = \"files\" needs exactly two, [VIEW1, VIEW2]"
            )));
        }
        (sim::scenario::ViewSource::Render, _) => {
            return Err(Error::bad_input(
                "acquisition.views is read only with acquisition.source = \"files\" (the views are rendered otherwise): set source = \"files\" or leave views out",
            ));
        }
    }
    let fragment_meshes = read_fragment_meshes(&scenario, scenario_dir)?;
    Ok(Prepared {
        fragment_meshes,
        scenario_dir: scenario_dir.map(Path::to_path_buf),
        proximal_from_distal_target,
        check_options: CheckOptions {
            min_inverse_condition: p.min_inverse_condition,
            bone_force_trip_n: scenario
                .safety
                .enabled
                .then_some(scenario.safety.bone_force_fraction * scenario.safety.bone_force_n),
            bone_force_margin_fraction: scenario.safety.preflight_margin_fraction,
            effort_trip_fraction: scenario
                .safety
                .enabled
                .then_some(scenario.safety.effort_fraction),
            // The imaging accepts an estimate whose error stays within the tolerance.
            pose_error_along_axis_m: scenario.tolerance.length_mm * 1e-3,
            ..CheckOptions::default()
        },
        scenario,
        robot: Arc::new(robot),
        anatomy: Arc::new(anatomy),
        base_from_marker,
        plan_options,
        twin_options,
        method,
    })
}

/// The true fragment poses in the marker frame (what a perfect imaging stage would give).
pub fn true_poses(prep: &Prepared) -> (Isometry3<f64>, Isometry3<f64>) {
    let marker_from_proximal = prep.base_from_marker.inverse() * prep.anatomy.base_from_proximal;
    (
        marker_from_proximal,
        marker_from_proximal * prep.anatomy.proximal_from_distal_start,
    )
}

/// `acquisition.fragment_meshes`: none, or two closed STL surfaces in mm for the registration.
fn read_fragment_meshes(
    scenario: &Scenario,
    scenario_dir: Option<&Path>,
) -> Result<Option<[Arc<imaging::TriangleMesh>; 2]>> {
    let files = &scenario.acquisition.fragment_meshes;
    if files.is_empty() {
        return Ok(None);
    }
    if files.len() != 2 {
        return Err(Error::bad_input(format!(
            "acquisition.fragment_meshes: {} file(s) given; give two, [PROXIMAL, DISTAL], or leave it out",
            files.len()
        )));
    }
    if scenario.imaging.method != ImagingMethod::Registration {
        return Err(Error::bad_input(
            "acquisition.fragment_meshes is read by the registration: set imaging.method = \"registration\" or leave fragment_meshes out",
        ));
    }
    let mut meshes = Vec::new();
    for (k, file) in files.iter().enumerate() {
        let field = format!("acquisition.fragment_meshes[{k}]");
        let path = crate::pipeline::scenario_file::resolve(scenario_dir, file);
        let bytes = std::fs::read(&path).bad_input(format!(
            "{field} = \"{file}\": cannot read {}",
            path.display()
        ))?;
        let mesh = imaging::TriangleMesh::from_stl_closed(&bytes, &path.display().to_string())
            .bad_input(format!("{field} = \"{file}\""))?;
        meshes.push(Arc::new(mesh.scaled(1e-3)));
    }
    Ok(Some([meshes[0].clone(), meshes[1].clone()]))
}

/// Read a closed STL mesh named by scenario field `field` (relative to `scenario_dir`).
fn read_mesh(
    field: &str,
    file: &str,
    scenario_dir: Option<&Path>,
) -> Result<(imaging::TriangleMesh, String)> {
    let path = crate::pipeline::scenario_file::resolve(scenario_dir, file);
    let bytes = std::fs::read(&path).bad_input(format!(
        "{field} = \"{file}\": cannot read {}",
        path.display()
    ))?;
    let origin = path.display().to_string();
    let mesh = imaging::TriangleMesh::from_stl(&bytes, &origin)
        .bad_input(format!("{field} = \"{file}\""))?;
    Ok((mesh, origin))
}

/// The femur shape of a scenario: the cylinder, the built-in gait2392 femur, or `femur.mesh`.
pub fn load_femur_shape(scenario: &Scenario, scenario_dir: Option<&Path>) -> Result<FemurShape> {
    match (scenario.femur.shape, &scenario.femur.mesh) {
        (FemurShapeChoice::Cylinder, None) => Ok(FemurShape::Cylinder),
        (FemurShapeChoice::Cylinder, Some(_)) => Err(Error::bad_input(
            "femur.mesh is given but femur.shape = \"cylinder\": set femur.shape = \"mesh\" or leave femur.mesh out",
        )),
        (FemurShapeChoice::Mesh, None) => {
            FemurShape::gait2392().bad_input("the built-in gait2392 femur")
        }
        (FemurShapeChoice::Mesh, Some(file)) => {
            let (mesh, origin) = read_mesh("femur.mesh", file, scenario_dir)?;
            Ok(FemurShape::Mesh {
                mesh: Arc::new(mesh),
                origin,
            })
        }
    }
}

/// The template femur of `plan.target = "template"`: `plan.template_mesh` (a contralateral
/// femur, mirrored into the patient's side), or the patient's own femur (the contralateral side
/// mirrored back).
pub fn load_template_shape(
    scenario: &Scenario,
    scenario_dir: Option<&Path>,
    own: &FemurShape,
) -> Result<FemurShape> {
    match &scenario.plan.template_mesh {
        None => Ok(own.clone()),
        Some(file) => {
            let (mesh, origin) = read_mesh("plan.template_mesh", file, scenario_dir)?;
            Ok(FemurShape::Mesh {
                mesh: Arc::new(mesh.mirrored_z()),
                origin,
            })
        }
    }
}
