//! The pipeline of DESIGN §2 as typed stages: prepare (scenario -> models), acquire (synthetic
//! X-rays), estimate (detection and triangulation), plan (five steps, checked), simulate (the
//! twin), and the report. Each stage is a function from its input to its output.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use imaging::{Detection, Method, Triangulation};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use robot_model::RobotModel;
use serde_json::json;
use sim::scenario::{PlanTarget, RotationSource, Scenario, TriangulationChoice};
use sim::{
    ActuatorTrajectory, AlignmentError, Anatomy, CheckOptions, CheckReport, CheckWorkspace,
    PinCompliance, Plan, PlanInput, PlanOptions, TwinObserver, TwinOptions, TwinState,
};

pub use crate::acquisition::{Acquired, acquire};
use crate::error::{Error, Result, ResultExt};

/// The models a scenario describes.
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
            let full = crate::scenario_file::resolve(scenario_dir, path);
            RobotModel::from_urdf(&full).bad_input("robot.urdf")?
        }
    };
    let overrides = scenario.robot.overrides().map_err(Error::bad_input)?;
    let robot = urdf_robot
        .with_overrides(&overrides)
        .bad_input("robot overrides")?;
    let shape = crate::acquisition::load_femur_shape(&scenario, scenario_dir)?;
    let spec = scenario.anatomy_spec(shape);
    let anatomy = Anatomy::new(&spec).bad_input("the scenario's anatomy")?;
    let base_from_marker = scenario.base_from_marker(&anatomy.base_from_proximal);
    let p = &scenario.plan;
    let plan_options = PlanOptions {
        distraction_margin_m: p.distraction_margin_mm * 1e-3,
        compression_m: p.compression_mm * 1e-3,
        max_speed_m_per_s: p.max_speed_mm_per_s * 1e-3,
        max_rate_rad_per_s: p.max_rate_deg_per_s.to_radians(),
        sample_rate_hz: p.sample_rate_hz,
        max_samples: (crate::budget::MEMORY_BUDGET_BYTES / crate::budget::SAMPLE_BYTES) as usize,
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
    let proximal_from_distal_target = match p.target {
        PlanTarget::Coaxial => Isometry3::identity(),
        PlanTarget::Template => {
            let template =
                crate::acquisition::load_template_shape(&scenario, scenario_dir, &spec.shape)?;
            let f = &spec.femur;
            sim::FemurModel::template_relation(
                &sim::femur::FemurSpec {
                    shape: &spec.shape,
                    length_m: f.length_m,
                    outer_radius_m: f.outer_radius_m,
                    canal_radius_m: f.canal_radius_m,
                    level: spec.fracture.level,
                    obliquity_rad: spec.fracture.obliquity_rad,
                    axis_fit_length_m: f.axis_fit_length_m,
                },
                &sim::femur::TemplateSpec {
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
        substeps: s.substeps,
        pgs_iterations: s.pgs_iterations,
        pin_compliance: if scenario.pins.compliant {
            PinCompliance::of_pins(&anatomy.distal_pins)
        } else {
            None
        },
        ..TwinOptions::default()
    };
    Ok(Prepared {
        proximal_from_distal_target,
        check_options: CheckOptions {
            min_inverse_condition: p.min_inverse_condition,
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

/// Stage 3's output.
pub struct Estimated {
    /// The views as detection saw them (corrected for the intensifier's distortion).
    pub views: crate::intensifier::DetectorViews,
    /// Per view.
    pub detections: Vec<Detection>,
    /// Both axes.
    pub triangulation: Triangulation,
    /// The estimated fragment poses handed to the planner (marker frame).
    pub marker_from_proximal: Isometry3<f64>,
    /// The estimated fragment poses handed to the planner (marker frame).
    pub marker_from_distal: Isometry3<f64>,
}

/// Stage 3: detect in both views, triangulate, and complete the axial rotation as the scenario
/// says.
pub fn estimate(prep: &Prepared, acq: &Acquired) -> Result<Estimated> {
    let views = crate::intensifier::detector_views(prep, acq)?;
    let mut detections = Vec::new();
    for (k, (image, geometry)) in views.images.iter().zip(&views.geometries).enumerate() {
        detections.push(
            imaging::detect_with(
                image,
                geometry,
                &imaging::DetectOptions {
                    axis_fit_length_mm: prep.scenario.femur.axis_fit_length_mm,
                    ..imaging::DetectOptions::default()
                },
            )
            .check_failed(if acq.intensifier.is_some() && views.calibration.is_none() {
                format!(
                    "view {} (left uncorrected for the intensifier's distortion: carm.distortion_correction = \"uncorrected\")",
                    k + 1
                )
            } else {
                format!("view {}", k + 1)
            })?,
        );
    }
    let triangulation = imaging::triangulate(
        [
            (&views.geometries[0], &detections[0]),
            (&views.geometries[1], &detections[1]),
        ],
        prep.method,
    )
    // Views that cannot be triangulated (too close in angle) are degenerate input.
    .bad_input("triangulation")?;
    // Without the pins, each fragment's rotation about its axis is taken from the patient's
    // position: the proximal fragment is held by the fixed ring with its anterior side towards
    // the ring's open side (base +x), and so is the distal one before the clinical twist below.
    let anterior_in_marker = prep.base_from_marker.inverse().rotation * Vector3::x();
    let facing_anterior = |axis: &imaging::ShaftAxis| {
        let mut frame = axis.marker_from_fragment();
        let z = axis.direction.normalize();
        let x = (anterior_in_marker - z * z.dot(&anterior_in_marker)).normalize();
        frame.rotation =
            UnitQuaternion::from_matrix(&nalgebra::Matrix3::from_columns(&[x, z.cross(&x), z]));
        frame
    };
    let mut marker_from_proximal = facing_anterior(&triangulation.proximal);
    let mut marker_from_distal = facing_anterior(&triangulation.distal);
    if prep.scenario.plan.rotation_from == RotationSource::Pins {
        // Each fragment's frame from its axis and its pins' direction across it (the pins sit
        // at the same angle in each fragment's own frame).
        let pairs = [
            (&views.geometries[0], &detections[0]),
            (&views.geometries[1], &detections[1]),
        ];
        let [p, d] = imaging::pin_directions(pairs, &triangulation);
        let a = prep.scenario.pins.direction_deg.to_radians();
        for (frame, pin, axis, holder) in [
            (
                &mut marker_from_proximal,
                p,
                &triangulation.proximal,
                imaging::Holder::Proximal,
            ),
            (
                &mut marker_from_distal,
                d,
                &triangulation.distal,
                imaging::Holder::Distal,
            ),
        ] {
            let pin = pin.ok_or_else(|| {
                let seen = |k: usize| detections[k].pins.iter().filter(|q| q.holder == holder).count();
                let name = holder.name();
                Error::check_failed(format!(
                    "plan.rotation_from = \"pins\": no pin of the {name} fragment is seen in both views ({} and {} seen, none in the same place along the shaft)",
                    seen(0),
                    seen(1)
                ))
            })?;
            frame.rotation = imaging::fragment_frame(axis, &pin, a).rotation;
        }
    }
    if prep.scenario.plan.rotation_from == RotationSource::Clinical {
        // The images do not show the rotation about the shaft: take the true relative twist
        // (plus the stated measurement error) and give the distal estimate that twist relative
        // to the proximal estimate.
        let truth = acq.marker_from_proximal.inverse() * acq.marker_from_distal;
        let estimated = marker_from_proximal.inverse() * marker_from_distal;
        let wanted = sim::outcome::twist_about(&truth.rotation, &Vector3::z())
            + prep.scenario.plan.rotation_error_deg.to_radians();
        let have = sim::outcome::twist_about(&estimated.rotation, &Vector3::z());
        marker_from_distal.rotation *=
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), wanted - have);
    }
    Ok(Estimated {
        views,
        detections,
        triangulation,
        marker_from_proximal,
        marker_from_distal,
    })
}

/// Stage 4: the plan from fragment poses in the marker frame, and its checks.
pub fn plan(
    prep: &Prepared,
    marker_from_proximal: &Isometry3<f64>,
    marker_from_distal: &Isometry3<f64>,
) -> Result<(Plan, CheckReport)> {
    let input = PlanInput {
        marker_from_proximal: *marker_from_proximal,
        marker_from_distal: *marker_from_distal,
        base_from_marker: prep.base_from_marker,
        base_from_ring_start: prep.robot.base_from_ring_home,
        proximal_from_distal_target: prep.proximal_from_distal_target,
    };
    let plan = Plan::new(&prep.robot, &input, &prep.plan_options).bad_input("the plan")?;
    let report = sim::check_plan(
        &prep.robot,
        &prep.anatomy,
        &plan,
        &prep.check_options,
        &mut CheckWorkspace::default(),
    );
    Ok((plan, report))
}

/// Per-step peaks over every twin step.
pub struct Peaks {
    /// Step end times, s (the last covers the hold).
    bounds: Vec<f64>,
    /// Per step: |effort| peaks per actuator.
    pub efforts: Vec<[f64; 6]>,
    /// Per step: peak total muscle tension, N.
    pub muscle_n: Vec<f64>,
    progress: Option<indicatif::ProgressBar>,
    /// Every tenth state (20 ms at the default step), for the recording.
    pub states: Vec<TwinState>,
    /// Every state as CSV rows (when asked for): time, ring pose, setpoints, efforts, muscles.
    pub csv: Option<String>,
    /// Faults, safety crossings, stops and resumes, as they happened.
    pub events: Vec<sim::TwinEvent>,
    /// The last state seen (kept in `states` at the end of the run).
    last: Option<TwinState>,
}

impl Peaks {
    fn new(plan: &Plan, progress: Option<indicatif::ProgressBar>) -> Self {
        let mut bounds: Vec<f64> = plan.steps.iter().map(|s| s.end_s).collect();
        bounds.push(f64::INFINITY);
        let n = bounds.len();
        Self {
            bounds,
            efforts: vec![[0.0; 6]; n],
            muscle_n: vec![0.0; n],
            progress,
            states: Vec::new(),
            csv: None,
            events: Vec::new(),
            last: None,
        }
    }
}

impl TwinObserver for Peaks {
    fn on_state(&mut self, state: &TwinState) {
        let k = self
            .bounds
            .iter()
            .position(|&b| state.time_s <= b)
            .unwrap_or(self.bounds.len() - 1);
        for (p, e) in self.efforts[k].iter_mut().zip(&state.actuator_efforts) {
            *p = p.max(e.abs());
        }
        self.muscle_n[k] = self.muscle_n[k].max(state.total_muscle_tension_n());
        if state.step.is_multiple_of(10) {
            self.states.push(state.clone());
            self.last = None;
        } else {
            self.last = Some(state.clone());
        }
        if let Some(csv) = &mut self.csv {
            sim::series::twin_row(csv, state);
        }
    }

    fn on_event(&mut self, event: &sim::TwinEvent) {
        self.events.push(event.clone());
    }

    fn on_progress(&mut self, done: usize, total: usize) {
        if let Some(bar) = &self.progress {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        }
    }
}

/// Stage 5's output: where the run ended, its peaks and recorded states, the twin's summary
/// (faults and the safety record), and why it stopped early, if it did.
pub struct Simulated {
    /// Where the twin ended (at the stop, when it stopped).
    pub end: Ended,
    /// Peaks, recorded states, events, CSV.
    pub peaks: Peaks,
    /// The twin's summary.
    pub summary: sim::RunSummary,
    /// The twin stopped on a divergence or a joint limit (the run is complete up to there).
    pub failure: Option<Error>,
}

impl Simulated {
    /// Whether the safety monitor stopped the robot.
    pub fn safety_stopped(&self) -> bool {
        self.summary.safety.as_ref().is_some_and(|s| s.stopped)
    }
}

/// The faults and safety monitor of a scenario, compiled against its plan.
pub fn supervision(
    prep: &Prepared,
    plan: &Plan,
) -> Result<(sim::FaultSchedule, Option<sim::SafetyLimits>)> {
    let s = &prep.scenario;
    let faults = sim::FaultSchedule::compile(
        &s.faults,
        plan,
        plan.duration_s() + s.simulation.hold_s,
        prep.twin_options.pin_compliance.is_some(),
    )
    .map_err(|e| Error::bad_input(format!("scenario {}: {e}", e.field())))?;
    let safety = s.safety.enabled.then(|| sim::SafetyLimits::of(&s.safety));
    Ok((faults, safety))
}

/// Stage 5: drive the twin along the plan and hold, with the scenario's faults and safety
/// monitor. An error only when the twin cannot start; a run that stops part way is returned
/// with its failure, complete up to the stop.
pub fn simulate(prep: &Prepared, plan: &Plan, progress: bool, csv: bool) -> Result<Simulated> {
    let (faults, safety) = supervision(prep, plan)?;
    let model = sim::TwinModel::new(
        prep.robot.clone(),
        prep.anatomy.clone(),
        &prep.robot.base_from_ring_home,
        TwinOptions {
            record_every: 1,
            ..prep.twin_options
        },
    )
    .map_err(Error::bad_input)?
    .with_supervision(faults, safety);
    let mut twin = sim::Twin::new(Arc::new(model), &prep.robot.base_from_ring_home)
        // A twin that diverges while it settles is a simulation that stopped, with its
        // diagnosis.
        .map_err(|e| {
            Error::caused(
                crate::error::ErrorKind::Stopped,
                "the twin stopped while settling",
                e,
            )
        })?;
    let trajectory = ActuatorTrajectory::from_plan(plan).check_failed("the plan's setpoints")?;
    let bar = progress.then(|| {
        let bar = indicatif::ProgressBar::new(1);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "simulating {bar:40} {percent:>3}% {elapsed_precise} eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    });
    let mut peaks = Peaks::new(plan, bar);
    if csv {
        peaks.csv = Some(sim::series::twin_header(&prep.robot));
    }
    let duration = plan.duration_s() + prep.scenario.simulation.hold_s;
    let failure = twin
        .run(&trajectory, duration, &mut peaks)
        .err()
        .map(|e| Error::caused(crate::error::ErrorKind::Stopped, "the twin stopped", e));
    if let Some(bar) = &peaks.progress {
        bar.finish_and_clear();
    }
    if let Some(last) = peaks.last.take() {
        peaks.states.push(last);
    }
    let summary = twin.summary();
    let end = summary
        .final_state
        .as_ref()
        .map(|s| Ended {
            error: s.alignment,
            proximal_from_distal: prep.anatomy.base_from_proximal.inverse() * s.base_from_distal,
        })
        .ok_or_else(|| Error::stopped("the twin ran no step"))?;
    Ok(Simulated {
        end,
        peaks,
        summary,
        failure,
    })
}

/// Where a simulation ended.
#[derive(Debug, Clone, Copy)]
pub struct Ended {
    /// The alignment error against the intact bone.
    pub error: AlignmentError,
    /// The true distal fragment's pose in the true proximal frame.
    pub proximal_from_distal: Isometry3<f64>,
}

/// Where the plan would put the true distal fragment (in the true proximal frame) if the
/// robot tracked it exactly: its last ring pose carrying the fragment as it is held.
pub fn planned_end(prep: &Prepared, plan: &Plan) -> Isometry3<f64> {
    let a = &prep.anatomy;
    let ring_from_distal = prep.robot.base_from_ring_home.inverse()
        * a.base_from_proximal
        * a.proximal_from_distal_start;
    let ring = plan
        .samples
        .last()
        .map_or(prep.robot.base_from_ring_home, |s| s.base_from_ring);
    a.base_from_proximal.inverse() * ring * ring_from_distal
}

/// Alignment error in report units.
pub fn error_json(e: &AlignmentError) -> serde_json::Value {
    json!({
        "translation_mm": e.translation_m * 1e3,
        "angulation_deg": e.angulation_rad.to_degrees(),
        "rotation_deg": e.rotation_rad.to_degrees(),
        "length_mm": e.length_m * 1e3,
    })
}

/// Whether an alignment error is inside the scenario's tolerance.
pub fn within_tolerance(scenario: &Scenario, e: &AlignmentError) -> bool {
    let t = &scenario.tolerance;
    e.translation_m * 1e3 <= t.translation_mm
        && e.angulation_rad.to_degrees() <= t.angulation_deg
        && e.rotation_rad.to_degrees().abs() <= t.rotation_deg
        && (e.length_m * 1e3).abs() <= t.length_mm
}

/// Imaging estimates against the truth.
pub fn imaging_json(acq: &Acquired, est: &Estimated, prep: &Prepared) -> serde_json::Value {
    let views: Vec<_> = est
        .detections
        .iter()
        .zip(&prep.scenario.carm.view_angles_deg)
        .map(|(d, truth)| json!({ "theta_deg": d.marker.theta_deg, "theta_paper_deg": d.marker.theta_paper_deg, "theta_true_deg": truth }))
        .collect();
    let [proximal, distal] =
        axis_errors(acq, est).map(|(deg, mm)| json!({ "direction_deg": deg, "point_mm": mm }));
    json!({
        "method": est.triangulation.method,
        "views": views,
        "proximal_axis_error": proximal,
        "distal_axis_error": distal,
        "axis_uncertainty": uncertainty_json(
            [
                (&est.views.geometries[0], &est.detections[0]),
                (&est.views.geometries[1], &est.detections[1]),
            ],
            &est.triangulation,
        ),
        "intensifier": crate::intensifier::intensifier_json(prep, acq, &est.views),
        "rotation_from": prep.scenario.plan.rotation_from,
        "shaft_half_width_px": est.detections.iter().map(|d| [d.proximal.half_width_px, d.distal.half_width_px]).collect::<Vec<_>>(),
    })
}

/// The axes' standard uncertainties propagated from the fits' residuals, or why they could not
/// be (JSON `{"refused": reason}`).
pub fn uncertainty_json(
    views: [(&imaging::ViewGeometry, &imaging::Detection); 2],
    triangulation: &Triangulation,
) -> serde_json::Value {
    match imaging::uncertainty::propagate(views, triangulation.method, triangulation) {
        Ok(u) => json!(u),
        Err(e) => json!({ "refused": e.to_string() }),
    }
}

/// Each estimated shaft axis against the truth: (direction error deg, point distance from the
/// true fracture end mm), proximal then distal.
pub fn axis_errors(acq: &Acquired, est: &Estimated) -> [(f64, f64); 2] {
    let error = |axis: &imaging::ShaftAxis, truth: &Isometry3<f64>| {
        (
            axis.direction
                .angle(&(truth.rotation * Vector3::z()))
                .to_degrees(),
            (axis.point_in_marker.coords - truth.translation.vector).norm() * 1e3,
        )
    };
    [
        error(&est.triangulation.proximal, &acq.marker_from_proximal),
        error(&est.triangulation.distal, &acq.marker_from_distal),
    ]
}

/// Timings of the stages, s.
#[derive(Default)]
pub struct Timings(pub Vec<(&'static str, f64)>);

impl Timings {
    /// Time one stage.
    pub fn time<T>(&mut self, name: &'static str, f: impl FnOnce() -> T) -> T {
        let start = Instant::now();
        let out = f();
        self.0.push((name, start.elapsed().as_secs_f64()));
        out
    }
}
