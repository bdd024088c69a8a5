//! `robossis export`: the twin's model as MuJoCo MJCF with its controller sidecar, and the
//! planned actuator setpoints as CSV, for the independent cross-check in `tests/mujoco/`.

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

/// `robossis export mjcf [SCENARIO] --out OUT.xml`: OUT.xml and OUT.json.
pub fn mjcf(scenario: Option<&Path>, out: &Path) -> Result<String> {
    let (prep, name) = crate::run::load(scenario)?;
    let model = TwinModel::new(
        prep.robot.clone(),
        prep.anatomy.clone(),
        &prep.robot.base_from_ring_home,
        prep.twin_options,
    )
    .bad_input("the twin's model")?;
    let (xml, sidecar) = sim::mjcf::to_mjcf(&model).bad_input("export mjcf")?;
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
    let (prep, name) = crate::run::load(scenario)?;
    let acq = pipeline::acquire(&prep)?;
    let est = pipeline::estimate(&prep, &acq)?;
    let (plan, _) = pipeline::plan(&prep, &est.marker_from_proximal, &est.marker_from_distal)?;
    let trajectory = ActuatorTrajectory::from_plan(&plan).check_failed("the plan's setpoints")?;
    let dt = prep.twin_options.dt_s;
    let steps = ((plan.duration_s() + prep.scenario.simulation.hold_s) / dt).round() as usize;
    let csv = sim::series::trajectory_csv(&prep.robot, &trajectory, dt, steps);
    write(out, csv.as_bytes())?;
    Ok(format!(
        "scenario {name}: wrote {} ({} rows at {} ms, {:.1} s)",
        out.display(),
        steps + 1,
        dt * 1e3,
        steps as f64 * dt
    ))
}
