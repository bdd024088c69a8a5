//! `robossis run` and `robossis check`: the whole pipeline on one scenario, a summary table, and
//! the JSON report (written atomically). Exit 1 when the plan is refused, the views are refused
//! by consequence (after the twin has rehearsed the plan), the twin diverges or the final error
//! is beyond the scenario's tolerance.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::json;

use crate::error::{Error, Result, ResultExt};
use crate::pipeline::{self, Timings};
use crate::sinks::report;

/// Where the recording goes besides its file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Viewer {
    /// Only the file.
    None,
    /// Open the file in a new rerun viewer (the `rerun` program on the PATH).
    Spawn,
    /// Also stream it to a viewer or server listening at this URL.
    Connect(String),
}

/// Where `run` writes, and whether to show progress.
pub struct RunArgs {
    /// Scenario file (`None`: the built-in default).
    pub scenario: Option<PathBuf>,
    /// Report path (default `<outputs.dir>/<scenario>.json`).
    pub report: Option<PathBuf>,
    /// Recording path (default `<outputs.dir>/<scenario>.rrd`).
    pub rrd: Option<PathBuf>,
    /// Also write the twin's time series (every step) as CSV here.
    pub csv: Option<PathBuf>,
    /// HTML report path (default `<outputs.dir>/<scenario>.html`).
    pub html: Option<PathBuf>,
    /// Show a progress bar.
    pub progress: bool,
    /// Open or stream the recording to a viewer.
    pub viewer: Viewer,
    /// Run past the time budget (never past the memory one).
    pub force: bool,
}

/// Load a scenario (the built-in default for `None`) and prepare its models.
pub fn load(path: Option<&Path>) -> Result<(pipeline::Prepared, String)> {
    let (scenario, name) = crate::pipeline::scenario_file::load(path)?;
    let dir = path.and_then(Path::parent);
    Ok((pipeline::prepare(scenario, dir)?, name))
}

/// The rerun version the recordings are written with.
pub const RERUN_VERSION: &str = "0.36.3";

/// Log the whole run into `rec`.
fn log_run(
    rec: &crate::sinks::recording::Recording,
    prep: &pipeline::Prepared,
    acq: &pipeline::Acquired,
    est: &pipeline::Estimated,
    plan: &sim::Plan,
    states: Timeline<'_>,
) -> Result<()> {
    let (states, events, checked) = states;
    rec.send_layout(
        &prep.robot,
        (acq.intensifier.is_some(), checked.is_some()),
        states,
    )?;
    rec.log_static(prep, acq, est, plan)?;
    let faulted = crate::sinks::recording::Faulted::from_events(events);
    for state in states {
        rec.log_state(prep, state)?;
        if !faulted.is_empty() {
            rec.log_faulted(prep, state, &faulted)?;
        }
    }
    rec.log_events(events)?;
    if let Some(checked) = checked {
        rec.log_check_shots(prep, checked)?;
    }
    Ok(())
}

/// The twin's recorded states, the run's events, and its check shots and corrections.
type Timeline<'a> = (
    &'a [sim::TwinState],
    &'a [sim::TwinEvent],
    Option<&'a pipeline::Checked>,
);

/// What a recording shows of a run: the models, the X-rays, the estimates and the plan.
type Logged<'a> = (
    &'a pipeline::Prepared,
    &'a pipeline::Acquired,
    &'a pipeline::Estimated,
    &'a sim::Plan,
);

/// Write the recording through a temporary file and a rename.
fn write_recording(path: &Path, name: &str, run: Logged<'_>, states: Timeline<'_>) -> Result<()> {
    let (prep, acq, est, plan) = run;
    let tmp = path.with_extension(format!("rrd.tmp{}", std::process::id()));
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).environment(format!("cannot create {}", dir.display()))?;
    }
    let result = (|| -> Result<()> {
        let rec = crate::sinks::recording::Recording::save(&tmp, name)?;
        log_run(&rec, prep, acq, est, plan, states)?;
        rec.finish()?;
        std::fs::rename(&tmp, path)
            .environment(format!("cannot move the recording to {}", path.display()))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// `host:port` of a viewer URL (`rerun+http://HOST:PORT/proxy`).
fn viewer_address(url: &str) -> Option<String> {
    let rest = url.split_once("://")?.1;
    let authority = rest.split('/').next()?;
    authority.contains(':').then(|| authority.to_string())
}

/// Hand the finished recording to a viewer: spawn one on the file, or stream to one listening.
/// Refuses quickly, with what to do, when there is no viewer (never waits on an absent one).
fn hand_to_viewer(
    viewer: &Viewer,
    path: &Path,
    name: &str,
    run: Logged<'_>,
    states: Timeline<'_>,
) -> Result<Option<String>> {
    match viewer {
        Viewer::None => Ok(None),
        Viewer::Spawn => {
            let viewer = std::env::var_os("ROBOSSIS_RERUN").unwrap_or_else(|| "rerun".into());
            std::process::Command::new(&viewer)
                .arg(path)
                .stdin(std::process::Stdio::null())
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .map_err(|e| {
                    Error::environment(format!(
                        "--spawn: cannot start the rerun viewer `{}` ({e}); install it with `pip install rerun-sdk=={RERUN_VERSION}` or `cargo install rerun-cli --version {RERUN_VERSION}`; the recording is at {}",
                        viewer.to_string_lossy(),
                        path.display()
                    ))
                })?;
            Ok(Some(format!("viewer started on {}", path.display())))
        }
        Viewer::Connect(url) => {
            let address = viewer_address(url).ok_or_else(|| {
                Error::bad_input(format!(
                    "--connect {url}: write the viewer URL as rerun+http://HOST:PORT/proxy"
                ))
            })?;
            let listening = std::net::ToSocketAddrs::to_socket_addrs(&address)
                .ok()
                .into_iter()
                .flatten()
                .any(|a| {
                    std::net::TcpStream::connect_timeout(&a, std::time::Duration::from_secs(2))
                        .is_ok()
                });
            if !listening {
                return Err(Error::environment(format!(
                    "--connect {url}: nothing listens at {address} (start a viewer with `rerun`, or a server with `rerun --serve-grpc`); the recording is at {}",
                    path.display()
                )));
            }
            let (prep, acq, est, plan) = run;
            let sent = (|| -> Result<()> {
                let rec = crate::sinks::recording::Recording::connect(url, name)?;
                log_run(&rec, prep, acq, est, plan, states)?;
                rec.finish_within(std::time::Duration::from_secs(30))
            })();
            sent?;
            Ok(Some(format!("recording streamed to {url}")))
        }
    }
}

/// What a run's HTML page shows besides the twin's states and the summary.
struct Html<'a> {
    name: &'a str,
    prep: &'a pipeline::Prepared,
    est: &'a pipeline::Estimated,
}

/// Where the JSON report goes: `--report`, or `<outputs.dir>/<scenario>.json`.
fn report_path(args: &RunArgs, prep: &pipeline::Prepared, name: &str) -> PathBuf {
    args.report
        .clone()
        .unwrap_or_else(|| Path::new(&prep.scenario.outputs.dir).join(format!("{name}.json")))
}

/// Where the HTML report goes: `--html`, or beside the JSON report with its extension `.html`.
fn html_path(args: &RunArgs, prep: &pipeline::Prepared, name: &str) -> PathBuf {
    args.html
        .clone()
        .unwrap_or_else(|| report_path(args, prep, name).with_extension("html"))
}

/// Write the run's HTML report: the JSON report with the plan's failed checks, the twin's states
/// with the summary, and the failure that ends the run (if any) as its verdict.
fn write_html(
    args: &RunArgs,
    page: &Html<'_>,
    (report, violations): (&serde_json::Value, Vec<String>),
    (states, summary): (&[sim::TwinState], &str),
    failure: Option<&Error>,
) -> Result<()> {
    let path = html_path(args, page.prep, page.name);
    let built = crate::sinks::html::run_page::page(&crate::sinks::html::run_page::RunPage {
        name: page.name,
        prep: page.prep,
        est: page.est,
        report,
        states,
        violations,
        summary,
        failure: failure.map(Error::chain),
    })?;
    crate::sinks::html::write(&path, &crate::sinks::html::render(&built)?)
}

/// `robossis check SCENARIO`: every stage up to the checked plan.
pub fn check(path: Option<&Path>) -> Result<String> {
    let (prep, name) = load(path)?;
    let acq = pipeline::acquire(&prep)?;
    let pipeline::Sized { prep, est, .. } = pipeline::estimate_sized(prep, acq)?;
    let (plan, report) = pipeline::plan(&prep, &est.marker_from_proximal, &est.marker_from_distal)?;
    if let Some(refusal) = est.alignment_uncertainty.refusal() {
        return Err(Error::check_failed(format!(
            "refused by consequence: {refusal}"
        )));
    }
    let mut out = format!(
        "scenario {name}: {}\n\nplan ({:.1} s):\n{}",
        prep.scenario.description,
        plan.duration_s(),
        plan.table()
    );
    if report.passed() {
        let _ = writeln!(out, "\nchecks passed ({} samples)", report.samples_checked);
        Ok(out)
    } else {
        let list: Vec<String> = report.violations.iter().map(ToString::to_string).collect();
        Err(Error::check_failed(format!(
            "{out}\nplan refused:\n  {}",
            list.join("\n  ")
        )))
    }
}

/// One line on the check shots: each one's measured residual, the corrections, the exposures.
fn check_line(c: &pipeline::Checked) -> String {
    let shots: Vec<String> = c
        .shots
        .iter()
        .map(|shot| match &shot.measured {
            Some(m) => format!(
                "{} {:.2} mm / {:.2} deg / {:.2} deg (true {:.2} / {:.2} / {:.2}){}",
                shot.shot,
                m.translation_mm,
                m.angulation_deg,
                m.rotation_deg,
                shot.truth.translation_mm,
                shot.truth.angulation_deg,
                shot.truth.rotation_deg,
                if shot.correction.is_some() {
                    ", corrected"
                } else {
                    ""
                }
            ),
            None => format!("{} not read", shot.shot),
        })
        .collect();
    format!(
        "check shots: {}; {}; {} exposures",
        shots.join("; "),
        if c.confirmed {
            "the reduction confirmed within the tolerance"
        } else {
            "the reduction NOT confirmed"
        },
        c.exposures
    )
}

/// `robossis run`.
pub fn run(args: &RunArgs) -> Result<String> {
    if let Viewer::Connect(url) = &args.viewer
        && viewer_address(url).is_none()
    {
        return Err(Error::bad_input(format!(
            "--connect {url}: write the viewer URL as rerun+http://HOST:PORT/proxy"
        )));
    }
    let mut t = Timings::default();
    let (prep, name) = t.time("prepare", || load(args.scenario.as_deref()))?;
    let acq = t.time("acquisition", || pipeline::acquire(&prep))?;
    let est = t.time("detection and triangulation", || {
        pipeline::estimate(&prep, &acq)
    })?;
    // With femur.size_from = "views": the femur scaled to the views, and estimated again.
    let pipeline::Sized {
        prep,
        acq,
        est,
        sizing,
    } = if prep.scenario.femur.size_from == sim::scenario::FemurSize::Views {
        t.time("sizing the femur to the views", || {
            pipeline::size(prep, acq, est)
        })?
    } else {
        pipeline::size(prep, acq, est)?
    };
    let (plan, checks) = t.time("planning and checks", || {
        pipeline::plan(&prep, &est.marker_from_proximal, &est.marker_from_distal)
    })?;
    // Two simulations: from the images and from the true poses.
    pipeline::estimate_simulations(&prep, &plan, args.csv.is_some(), 2)
        .check("this run", args.force)?;
    let report_path = report_path(args, &prep, &name);
    let page = Html {
        name: &name,
        prep: &prep,
        est: &est,
    };
    let mut report = json!({
        "scenario_name": name,
        "scenario": prep.scenario,
        "imaging": report::imaging_json(&acq, &est, &prep),
        "sizing": sizing,
        "plan": plan.record().steps,
        "checks": report::checks_json(&checks),
        "refused_by_consequence": est.alignment_uncertainty.refusal(),
    });
    let write = |report: &serde_json::Value| -> Result<()> {
        if let Some(dir) = report_path.parent() {
            std::fs::create_dir_all(dir).environment(format!("cannot create {}", dir.display()))?;
        }
        let text = serde_json::to_vec_pretty(report).environment("cannot serialize the report")?;
        imaging::io::write_atomic(&report_path, &text).environment("cannot write the report")
    };
    if !checks.passed() {
        // Where the refused plan would have put the fragment (the images' and the plan's share
        // of the error, with a perfect robot): a refusal is the robot's, not the imaging's.
        report["final_error_parts"] = json!({
            "plan_end_against_intact": report::error_json(
                &prep.anatomy.alignment_error(&pipeline::planned_end(&prep, &plan))
            ),
        });
        write(&report)?;
        let list: Vec<String> = checks.violations.iter().map(ToString::to_string).collect();
        let failure = Error::check_failed(format!(
            "plan refused (report: {}):\n  {}",
            report_path.display(),
            list.join("\n  ")
        ));
        write_html(args, &page, (&report, list), (&[], ""), Some(&failure))?;
        return Err(failure);
    }
    // The same plan from the true poses (the twin's own share of the error) runs on the other
    // core at the same time.
    let (truth_plan, _) =
        pipeline::plan(&prep, &acq.marker_from_proximal, &acq.marker_from_distal)?;
    let (simulated, truth) = std::thread::scope(|scope| {
        let truth = scope.spawn(|| {
            let start = std::time::Instant::now();
            let out = pipeline::simulate(&prep, &truth_plan, false, false);
            (out, start.elapsed().as_secs_f64())
        });
        let start = std::time::Instant::now();
        let main = pipeline::simulate(&prep, &plan, args.progress, args.csv.is_some());
        ((main, start.elapsed().as_secs_f64()), truth.join())
    });
    let (simulated, main_s) = simulated;
    t.0.push(("simulation", main_s));
    let simulated = match simulated {
        Ok(v) => v,
        Err(e) => {
            report["simulation_error"] = json!(e.chain());
            write(&report)?;
            write_html(args, &page, (&report, Vec::new()), (&[], ""), Some(&e))?;
            return Err(e);
        }
    };
    // A run the twin or the safety monitor stopped is still reported and recorded in full up to
    // the end of its simulation; it exits 1 after the files are written.
    if let Some(e) = &simulated.failure {
        report["simulation_error"] = json!(e.chain());
    }
    report["faults"] = json!(simulated.summary.faults);
    // How the twin stepped: the steps a transient took at its finer substeps.
    report["twin_steps"] = json!({
        "steps": simulated.summary.steps,
        "transient_steps": simulated.summary.transient_steps,
    });
    report["safety"] = crate::sinks::safety_report::safety_json(&prep, &simulated);
    let stop = crate::sinks::safety_report::stop_failure(&simulated);
    // The check views, and corrections while they show the reduction beyond the tolerance; not
    // for a plan the robot would not run (refused by its consequence).
    let checked = if est.alignment_uncertainty.refusal().is_none() {
        t.time("check shots and corrections", || {
            pipeline::check(
                &prep,
                (&plan, &(est.marker_from_proximal, est.marker_from_distal)),
                &simulated,
            )
        })?
    } else {
        None
    };
    let pipeline::Simulated {
        end,
        peaks,
        failure,
        ..
    } = simulated;
    // The run from the true poses is a diagnostic: when it fails, the report and the recording
    // are still written, with its failure in them, and the run then exits with that failure.
    let (truth, truth_s) = truth.unwrap_or_else(|_| {
        (
            Err(Error::stopped(
                "the simulation from the true poses stopped unexpectedly (its thread panicked)",
            )),
            0.0,
        )
    });
    t.0.push(("simulation from truth (alongside)", truth_s));
    let truth = truth.and_then(|t| match t.failure {
        Some(e) => Err(e),
        None => Ok(t.end),
    });
    let (end_truth, truth_failure) = match truth {
        Ok(ended) => (Some(ended.error), None),
        Err(e) => {
            report["simulation_from_truth_error"] = json!(e.chain());
            (None, Some(e))
        }
    };
    let actuators = prep.robot.actuators();
    let mut names: Vec<String> = plan
        .steps
        .iter()
        .map(|s| s.kind.name().to_string())
        .collect();
    names.push("hold".into());
    let steps: Vec<_> = names
        .iter()
        .enumerate()
        .map(|(k, step)| {
            let peaks_json: Vec<_> = actuators
                .iter()
                .enumerate()
                .map(|(a, j)| {
                    let key = match robot_model::ActuatorId::ALL[a].kind {
                        robot_model::ActuatorKind::Swing => "peak_torque_nm",
                        robot_model::ActuatorKind::Extend => "peak_force_n",
                    };
                    json!({ "actuator": j.name, key: peaks.efforts[k][a], "rating": j.effort_rating })
                })
                .collect();
            let (start, end) = plan.steps.get(k).map_or((plan.duration_s(), plan.duration_s() + prep.scenario.simulation.hold_s), |s| (s.start_s, s.end_s));
            json!({ "name": step, "start_s": start, "end_s": end, "actuators": peaks_json, "peak_muscle_total_n": peaks.muscle_n[k] })
        })
        .collect();
    report["steps"] = json!(steps);
    // The error against the intact bone, and its parts: the twin's own (against the plan's
    // end), the plan's (imaging and template, if tracked exactly), the template's target.
    let anatomy = &prep.anatomy;
    let planned = pipeline::planned_end(&prep, &plan);
    report["final_error"] = report::error_json(&end.error);
    report["final_error_parts"] = json!({
        "twin_against_plan_end": report::error_json(&sim::AlignmentError::against(&end.proximal_from_distal, &planned)),
        "plan_end_against_intact": report::error_json(&anatomy.alignment_error(&planned)),
        "template_target_against_intact": report::error_json(&anatomy.alignment_error(&prep.proximal_from_distal_target)),
    });
    report["final_error_from_truth"] = end_truth
        .as_ref()
        .map_or(serde_json::Value::Null, report::error_json);
    report["target"] = json!(prep.scenario.plan.target);
    if let Some(why) = pipeline::check::skipped_because(&prep) {
        report["check_shots_skipped"] = json!(why);
    }
    if let Some(c) = &checked {
        report["final_error_before_corrections"] = report::error_json(&end.error);
        report["final_error"] = report::error_json(&c.end.error);
        report["check_shots"] = json!(c.shots);
        report["exposures"] = json!(c.exposures);
        report["reduction_confirmed"] = json!(c.confirmed);
    }
    let end = checked.as_ref().map_or(end, |c| c.end).error;
    let ok = pipeline::within_tolerance(&prep.scenario, &end);
    report["within_tolerance"] = json!(ok);
    report["timings_s"] = json!(
        t.0.iter()
            .map(|(k, v)| (k.to_string(), json!(v)))
            .collect::<serde_json::Map<_, _>>()
    );
    write(&report)?;
    if let (Some(path), Some(csv)) = (&args.csv, &peaks.csv) {
        imaging::io::write_atomic(path, csv.as_bytes())
            .environment(format!("cannot write {}", path.display()))?;
    }
    let rrd_path = args
        .rrd
        .clone()
        .unwrap_or_else(|| Path::new(&prep.scenario.outputs.dir).join(format!("{name}.rrd")));
    let logged = (&prep, &acq, &est, &plan);
    t.time("recording", || {
        write_recording(
            &rrd_path,
            &name,
            logged,
            (&peaks.states, &peaks.events, checked.as_ref()),
        )
    })?;

    // The summary table.
    let mut s = String::new();
    let _ = writeln!(s, "scenario {name}: {}", prep.scenario.description);
    let _ = writeln!(
        s,
        "\n  step         duration   peak force (actuator)        peak torque (actuator)      peak muscles"
    );
    for (k, step) in names.iter().enumerate() {
        let (start, stop) = plan.steps.get(k).map_or(
            (
                plan.duration_s(),
                plan.duration_s() + prep.scenario.simulation.hold_s,
            ),
            |s| (s.start_s, s.end_s),
        );
        let best = |kind: robot_model::ActuatorKind| {
            robot_model::ActuatorId::ALL
                .iter()
                .filter(|id| id.kind == kind)
                .map(|id| {
                    (
                        peaks.efforts[k][id.index()],
                        actuators[id.index()].name.as_str(),
                    )
                })
                .fold((0.0, ""), |b, x| if x.0 > b.0 { x } else { b })
        };
        let (force, fa) = best(robot_model::ActuatorKind::Extend);
        let (torque, ta) = best(robot_model::ActuatorKind::Swing);
        let _ = writeln!(
            s,
            "  {step:<11} {:>7.1} s   {force:>7.1} N ({fa:<12})    {torque:>6.1} N m ({ta:<12})   {:>6.1} N",
            stop - start,
            peaks.muscle_n[k]
        );
    }
    let error_line = |e: &sim::AlignmentError| {
        format!(
            "translation {:.3} mm, angulation {:.3} deg, rotation {:.3} deg, length {:.3} mm",
            e.translation_m * 1e3,
            e.angulation_rad.to_degrees(),
            e.rotation_rad.to_degrees(),
            e.length_m * 1e3
        )
    };
    for line in crate::sinks::safety_report::summary_lines(&report) {
        let _ = writeln!(s, "  {line}");
    }
    let _ = writeln!(s, "\n  final error:            {}", error_line(&end));
    let from_truth = end_truth.as_ref().map_or_else(
        || "the simulation stopped (see the report)".to_string(),
        error_line,
    );
    let _ = writeln!(s, "  from the true poses:    {from_truth}");
    if let Some(c) = &checked {
        let _ = writeln!(s, "  {}", check_line(c));
    }
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let refined = est
        .registration
        .as_ref()
        .map_or(&[][..], |r| &r.refined_views[..]);
    for (k, d) in est.detections.iter().enumerate() {
        let with_bone = refined.get(k).map_or(String::new(), |v| {
            format!("; refined with the bone {:.2}", v.angle_deg)
        });
        let _ = writeln!(
            s,
            "  view {}: theta {:.2} deg (true {:.2}; the paper's formula {:.2}){with_bone}",
            k + 1,
            d.marker.theta_deg,
            prep.scenario.carm.view_angles_deg[k],
            d.marker.theta_paper_deg
        );
    }
    if let Some(z) = &sizing {
        let _ = writeln!(
            s,
            "  femur sized from the views: {:.3} ± {:.3} times the scenario's {:.1} mm, so {:.1} mm ({} pass{}{})",
            z.scale,
            z.scale_sigma,
            z.template_length_mm,
            z.length_mm,
            z.passes,
            if z.passes == 1 { "" } else { "es" },
            if z.converged {
                ""
            } else {
                "; NOT converged within the shaft widths' spread"
            }
        );
    }
    let img = &report["imaging"];
    let _ = writeln!(
        s,
        "  axes ({}): proximal {:.2} deg / {:.2} mm, distal {:.2} deg / {:.2} mm off the truth; rotation from: {}",
        json!(prep.scenario.imaging.method),
        f(&img["proximal_axis_error"], "direction_deg"),
        f(&img["proximal_axis_error"], "point_mm"),
        f(&img["distal_axis_error"], "direction_deg"),
        f(&img["distal_axis_error"], "point_mm"),
        json!(prep.scenario.plan.rotation_from)
    );
    let _ = writeln!(
        s,
        "  {}",
        report::consequence_line(&est.alignment_uncertainty)
    );
    let _ = writeln!(
        s,
        "  checks passed ({} samples); report: {}",
        checks.samples_checked,
        report_path.display()
    );
    let _ = writeln!(
        s,
        "  html report: {}",
        html_path(args, &prep, &name).display()
    );
    let _ = writeln!(
        s,
        "  recording: {} (open it with the rerun viewer {RERUN_VERSION}: `pip install rerun-sdk=={RERUN_VERSION}`, then `rerun {}`)",
        rrd_path.display(),
        rrd_path.display()
    );
    let timing: Vec<String> = t.0.iter().map(|(k, v)| format!("{k} {v:.2} s")).collect();
    let _ = writeln!(s, "  timings: {}", timing.join(", "));
    // Last, so that a missing viewer loses nothing: the files are written and the summary shown.
    let outcome = (|| -> Result<()> {
        match hand_to_viewer(
            &args.viewer,
            &rrd_path,
            &name,
            logged,
            (&peaks.states, &peaks.events, checked.as_ref()),
        ) {
            Ok(Some(line)) => {
                let _ = writeln!(s, "  {line}");
            }
            Ok(None) => {}
            Err(e) => return Err(e),
        }
        if let Some(e) = failure {
            return Err(e);
        }
        if let Some(e) = stop {
            return Err(e);
        }
        if let Some(e) = truth_failure {
            return Err(e);
        }
        if let Some(refusal) = est.alignment_uncertainty.refusal() {
            // The twin rehearsed the plan to show what it would do; the robot would not run it.
            let outcome = if ok {
                "the rehearsal ended within the tolerance all the same"
            } else {
                "the rehearsal ended beyond the tolerance"
            };
            return Err(Error::check_failed(format!(
                "refused by consequence: {refusal} ({outcome})"
            )));
        }
        if let Some(c) = checked.as_ref().filter(|c| !c.confirmed) {
            return Err(Error::check_failed(format!(
                "the check shots do not confirm the reduction within the scenario's tolerance ({})",
                c.shots
                    .last()
                    .and_then(|shot| shot.problem.clone())
                    .unwrap_or_else(|| format!(
                        "after {} correction(s), plan.max_corrections = {}",
                        c.shots.len() - 1,
                        prep.scenario.plan.max_corrections
                    ))
            )));
        }
        if ok {
            Ok(())
        } else {
            Err(Error::check_failed(format!(
                "the final error is beyond the scenario's tolerance ({} mm, {} deg, {} deg rotation, {} mm length)",
                prep.scenario.tolerance.translation_mm,
                prep.scenario.tolerance.angulation_deg,
                prep.scenario.tolerance.rotation_deg,
                prep.scenario.tolerance.length_mm
            )))
        }
    })();
    // The summary shows whatever fails: the run, or the HTML report after the other files.
    let html = write_html(
        args,
        &page,
        (&report, Vec::new()),
        (&peaks.states, &s),
        outcome.as_ref().err(),
    );
    match (outcome, html) {
        (Ok(()), Ok(())) => Ok(s),
        (Ok(()), Err(e)) | (Err(e), Ok(())) => Err(e.with_output(s)),
        (Err(e), Err(html)) => {
            let line = format!("  html report not written: {}\n", html.chain());
            Err(e.with_output(s + &line))
        }
    }
}
