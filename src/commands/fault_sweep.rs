//! `robossis fault-sweep`: faults of every kind injected at random times over a scenario's
//! plan, each run through the twin with the safety monitor, to measure how often the monitor
//! stops the robot before an actuator reaches its rating or the bone force passes its limit,
//! how long the stop takes, how far the efforts overshoot after it, and why each miss is missed.
//! The cases are drawn from the seed before anything runs, so the sweep is the same whatever
//! the thread count.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::json;
use sim::twin::{ActuatorChoice, FaultEntry, FaultKindChoice, PushTarget};

use crate::error::{Error, Result, ResultExt};
use crate::pipeline;

/// A fault-sweep file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSweepFile {
    /// What the sweep asks (free text).
    #[serde(default)]
    pub description: String,
    /// Base scenario, relative to the sweep file (default: the built-in default scenario).
    pub base: Option<String>,
    /// How many faults to inject, one per case (1 to 1000).
    pub cases: usize,
    /// Seed of the draws (default 1).
    #[serde(default = "one")]
    pub seed: u64,
    /// The kinds to draw from, in turn (default: all seven).
    pub kinds: Option<Vec<FaultKindChoice>>,
}

fn one() -> u64 {
    1
}

/// How one injected fault ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The monitor stopped the robot, and held it, before any rating or the bone-force limit
    /// was reached.
    Caught,
    /// Nothing tripped and the reduction ended beyond the tolerance, but a check shot found it
    /// before the reduction was declared done (and a correction may have brought it back).
    Found,
    /// Nothing reached a rating or the bone-force limit, the monitor did not stop, and the
    /// reduction still ended within tolerance.
    Harmless,
    /// A push that overloaded the bone or a drive faster than any stop could end, a spasm whose
    /// pull passed the bone's limit with the robot stopped and held, or a power loss with no
    /// brakes to hold the robot: outside the robot's control, whatever its monitor does.
    BeyondControl,
    /// A rating or the bone-force limit was reached first, or the reduction ended beyond
    /// tolerance and no check shot found it.
    Missed,
}

impl Verdict {
    /// Every verdict, in table order.
    const ALL: [Verdict; 5] = [
        Verdict::Caught,
        Verdict::Found,
        Verdict::Harmless,
        Verdict::BeyondControl,
        Verdict::Missed,
    ];

    /// The name in the table and the JSON.
    fn name(self) -> &'static str {
        match self {
            Verdict::Caught => "caught",
            Verdict::Found => "found",
            Verdict::Harmless => "harmless",
            Verdict::BeyondControl => "beyond_control",
            Verdict::Missed => "missed",
        }
    }
}

/// One case: the fault and what came of it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultCase {
    /// Its number.
    pub index: usize,
    /// The fault, as a scenario entry.
    pub fault: FaultEntry,
    /// Caught, harmless or missed.
    pub verdict: Verdict,
    /// Why (for a miss), or what happened.
    pub why: String,
    /// What caught or found it: `monitor: <trigger>`, `check shot`, or `nothing`.
    pub caught_by: String,
    /// The check shots taken after the run (none when the run stopped or the base scenario
    /// takes none): each one's measured translation, mm (`None`: not read).
    pub check_shots_mm: Vec<Option<f64>>,
    /// The final translation error after the corrections, mm.
    pub after_corrections_mm: Option<f64>,
    /// When the monitor tripped, s.
    pub tripped_s: Option<f64>,
    /// From the fault to the end of the stop, s.
    pub fault_to_stop_s: Option<f64>,
    /// When an effort first reached its rating, s.
    pub at_rating_s: Option<f64>,
    /// When the bone force first passed the limit, s.
    pub over_bone_limit_s: Option<f64>,
    /// Largest |effort| / rating after the stop ended.
    pub overshoot_after_stop: Option<f64>,
    /// The robot's own share of the bone force when it first passed the limit (the muscles'
    /// pull its traction holds), N; the rest was a push's.
    pub robot_share_n: Option<f64>,
    /// The largest slip of an extend drive after the stop (a brake at its holding effort), mm.
    pub extend_slip_after_stop_mm: Option<f64>,
    /// The final translation error, mm (at the end of the simulation).
    pub final_translation_mm: Option<f64>,
}

/// Draw the faults: kinds in turn, start uniform over the plan, parameters from each kind's
/// range of plausible severities.
pub fn draw_faults(file: &FaultSweepFile, plan_s: f64) -> Vec<FaultEntry> {
    let kinds = file
        .kinds
        .clone()
        .unwrap_or_else(|| FaultKindChoice::ALL.to_vec());
    let mut rng = ChaCha8Rng::seed_from_u64(file.seed);
    let actuators = robot_model::ActuatorId::ALL.map(ActuatorChoice::of);
    (0..file.cases)
        .map(|i| {
            let kind = kinds[i % kinds.len()];
            let mut e = FaultEntry::new(kind, rng.random_range(0.0..plan_s.max(0.01)));
            let actuator = actuators[rng.random_range(0..actuators.len())];
            match kind {
                FaultKindChoice::ActuatorStall => e.actuator = Some(actuator),
                FaultKindChoice::ActuatorWeak => {
                    e.actuator = Some(actuator);
                    e.fraction = Some(rng.random_range(0.05..0.5));
                }
                FaultKindChoice::EncoderOffset => {
                    e.actuator = Some(actuator);
                    let swing = actuator.id().kind == robot_model::ActuatorKind::Swing;
                    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                    // Half jumps, half slow drifts.
                    match (rng.random_bool(0.5), swing) {
                        (true, true) => e.offset_deg = Some(sign * rng.random_range(0.2..3.0)),
                        (true, false) => e.offset_mm = Some(sign * rng.random_range(0.5..5.0)),
                        (false, true) => {
                            e.drift_deg_per_s = Some(sign * rng.random_range(0.05..1.0));
                        }
                        (false, false) => {
                            e.drift_mm_per_s = Some(sign * rng.random_range(0.1..2.0));
                        }
                    }
                }
                FaultKindChoice::MuscleSpasm => {
                    e.factor = Some(rng.random_range(1.5..4.0));
                    e.ramp_s = Some(rng.random_range(0.1..1.0));
                }
                FaultKindChoice::PinLoosening => {
                    e.fraction = Some(rng.random_range(0.02..0.3));
                    e.ramp_s = Some(rng.random_range(0.1..1.0));
                }
                FaultKindChoice::ExternalPush => {
                    let magnitude = rng.random_range(100.0..500.0);
                    let direction = nalgebra::Vector3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    )
                    .try_normalize(1e-6)
                    .unwrap_or_else(nalgebra::Vector3::x);
                    let f = direction * magnitude;
                    e.force_n = Some([f.x, f.y, f.z]);
                    e.on = Some(if rng.random_bool(0.5) {
                        PushTarget::Ring
                    } else {
                        PushTarget::Fragment
                    });
                    e.duration_s = Some(rng.random_range(0.05..0.5));
                }
                FaultKindChoice::PowerLoss => e.brakes = Some(rng.random_bool(0.7)),
            }
            e
        })
        .collect()
}

/// How long the scenario's stop takes from a trip to its end, s.
fn safety_stop_s(scenario: &sim::scenario::Scenario) -> f64 {
    sim::SafetyLimits::of(&scenario.safety).stop_duration_s()
}

/// The force the bone must never carry, N (the monitor trips at its share of it).
fn bone_limit_n(scenario: &sim::scenario::Scenario) -> f64 {
    sim::SafetyLimits::of(&scenario.safety).bone_force_n
}

/// Judge one simulated case, with the check shots that followed it (`None`: none taken).
fn judge(
    index: usize,
    fault: FaultEntry,
    scenario: &sim::scenario::Scenario,
    simulated: &pipeline::Simulated,
    checked: Option<&pipeline::Checked>,
) -> FaultCase {
    let summary = &simulated.summary;
    let safety = summary.safety.clone().unwrap_or_default();
    // The fault's start as drawn (the run's own record lists it only once it has started).
    let fault_s = summary
        .faults
        .first()
        .map(|f| f.time_s)
        .or(fault.at_s)
        .unwrap_or(0.0);
    let tripped_s = safety.events.first().map(|e| e.time_s);
    let stopped_s = safety.stop_completed_s;
    let held = safety.held_at_stop.unwrap_or(false);
    let exceeded = [
        summary
            .first_at_rating_s
            .map(|t| (t, "an actuator reached its rating")),
        summary
            .first_over_bone_limit_s
            .map(|t| (t, "the bone force passed its limit")),
    ]
    .into_iter()
    .flatten()
    .filter(|(t, _)| *t >= fault_s)
    .min_by(|a, b| a.0.total_cmp(&b.0));
    let (verdict, why) = match (tripped_s, stopped_s, exceeded) {
        (Some(trip), _, _) if trip < fault_s => (
            Verdict::Missed,
            format!(
                "a false trip: {} of {} tripped at {trip:.3} s, before the fault started at {fault_s:.3} s",
                safety.events[0].trigger.name(),
                safety.events[0].subject,
            ),
        ),
        // Nothing the robot has can act: it is a design's gap (fit brakes), not a miss of the
        // monitor's.
        (Some(_), Some(_), _) if !held => (
            Verdict::BeyondControl,
            "the monitor tripped, but with neither power nor brakes nothing could stop the robot: outside its control (fit holding brakes)"
                .to_string(),
        ),
        (Some(_), Some(stop), Some((t, what)))
            if t < stop && fault.kind == FaultKindChoice::ExternalPush
                && t - fault_s < safety_stop_s(scenario) =>
        {
            let share = summary
                .bone_force_at_overload
                .filter(|_| what.starts_with("the bone force"))
                .map_or_else(String::new, |p| {
                    format!(
                        "; of the {:.0} N on the bone the robot's own share (the muscles' pull its traction holds) was {:.0} N and the push's {:.0} N",
                        p.total_n, p.muscles_n, p.push_n
                    )
                });
            (
                Verdict::BeyondControl,
                format!(
                    "{what} {:.0} ms after the push, sooner than any stop can end ({:.0} ms from a trip): outside the robot's control{share}",
                    (t - fault_s) * 1e3,
                    safety_stop_s(scenario) * 1e3
                ),
            )
        }
        // A spasm whose own pull passes the limit also once the robot is stopped and held: no
        // stop keeps it under, since a held robot cannot lower the muscles' pull.
        (Some(_), Some(stop), Some((t, what)))
            if t < stop
                && held
                && fault.kind == FaultKindChoice::MuscleSpasm
                && what.starts_with("the bone force")
                && summary.peak_bone_force_after_stop_n > bone_limit_n(scenario) =>
        {
            (
                Verdict::BeyondControl,
                format!(
                    "{what} {:.0} ms after the spasm began, and its pull reached {:.0} N with the robot stopped and held (limit {:.0} N): no stop keeps it under; deeper relaxation would",
                    (t - fault_s) * 1e3,
                    summary.peak_bone_force_after_stop_n,
                    bone_limit_n(scenario)
                ),
            )
        }
        (Some(_), Some(stop), Some((t, what))) if t < stop => (
            Verdict::Missed,
            format!(
                "{what} {:.0} ms after the fault, before the stop ended ({:.0} ms): the overload came faster than the stop",
                (t - fault_s) * 1e3,
                (stop - fault_s) * 1e3
            ),
        ),
        (Some(trip), _, _) => (
            Verdict::Caught,
            format!(
                "{} of {} tripped {:.0} ms after the fault",
                safety.events[0].trigger.name(),
                safety.events[0].subject,
                (trip - fault_s) * 1e3
            ),
        ),
        (None, _, Some((t, what))) => (
            Verdict::Missed,
            format!(
                "{what} {:.0} ms after the fault with no monitored value over its limit",
                (t - fault_s) * 1e3
            ),
        ),
        (None, _, None) => match &simulated.failure {
            Some(e) => (
                Verdict::Missed,
                format!("the twin stopped: {}", e.chain().replace('\n', " ")),
            ),
            None => match summary.final_state.as_ref().map(|s| s.alignment) {
                Some(e) if !pipeline::within_tolerance(scenario, &e) => {
                    let ended = format!(
                        "nothing the robot senses crossed a limit, but the reduction ended {:.2} mm / {:.2} deg off (beyond the tolerance)",
                        e.translation_m * 1e3,
                        e.angulation_rad.to_degrees()
                    );
                    match checked {
                        Some(c) if !c.shots.first().is_some_and(|s| s.within_tolerance) => (
                            Verdict::Found,
                            format!(
                                "{ended}; check shot 1 did not confirm it ({}), and after {} correction(s) it ended {:.2} mm / {:.2} deg off",
                                c.shots.first().and_then(|s| s.measured).map_or_else(
                                    || "its views were not read".to_string(),
                                    |m| format!("it read {:.2} mm / {:.2} deg", m.translation_mm, m.angulation_deg)
                                ),
                                c.shots.iter().filter(|s| s.correction.is_some()).count(),
                                c.end.error.translation_m * 1e3,
                                c.end.error.angulation_rad.to_degrees()
                            ),
                        ),
                        Some(_) => (
                            Verdict::Missed,
                            format!("{ended}, and the check shot confirmed it within the tolerance"),
                        ),
                        None => (Verdict::Missed, format!("{ended}, and no check shot was taken")),
                    }
                }
                _ => (
                    Verdict::Harmless,
                    "no rating or bone-force limit reached, no limit crossed, and the reduction ended within tolerance".into(),
                ),
            },
        },
    };
    let caught_by = match verdict {
        Verdict::Caught => safety.events.first().map_or_else(
            || "monitor".to_string(),
            |e| format!("monitor: {}", e.trigger.name()),
        ),
        Verdict::Found => "check shot".to_string(),
        _ => "nothing".to_string(),
    };
    FaultCase {
        index,
        fault,
        verdict,
        why,
        caught_by,
        check_shots_mm: checked
            .map(|c| {
                c.shots
                    .iter()
                    .map(|s| s.measured.map(|m| m.translation_mm))
                    .collect()
            })
            .unwrap_or_default(),
        after_corrections_mm: checked.map(|c| c.end.error.translation_m * 1e3),
        tripped_s,
        fault_to_stop_s: stopped_s.map(|s| s - fault_s),
        at_rating_s: summary.first_at_rating_s,
        over_bone_limit_s: summary.first_over_bone_limit_s,
        overshoot_after_stop: stopped_s.map(|_| safety.peak_effort_ratio_after_stop),
        robot_share_n: summary.bone_force_at_overload.map(|p| p.muscles_n),
        extend_slip_after_stop_mm: stopped_s.map(|_| {
            robot_model::ActuatorId::ALL
                .iter()
                .zip(safety.slip_after_stop)
                .filter(|(id, _)| id.kind == robot_model::ActuatorKind::Extend)
                .map(|(_, slip)| slip * 1e3)
                .fold(0.0, f64::max)
        }),
        final_translation_mm: summary
            .final_state
            .as_ref()
            .map(|s| s.alignment.translation_m * 1e3),
    }
}

/// What `robossis fault-sweep` needs.
pub struct FaultSweepArgs {
    /// The sweep file.
    pub file: PathBuf,
    /// Output folder (default: the base scenario's `outputs.dir`).
    pub out: Option<PathBuf>,
    /// Worker threads (default one per core).
    pub threads: Option<usize>,
    /// Show a progress bar.
    pub progress: bool,
}

/// The median of `values` (NaN when empty).
fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    match values.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => values[n / 2],
        n => 0.5 * (values[n / 2 - 1] + values[n / 2]),
    }
}

/// Run the sweep and write `<out>/<name>.json` and `<out>/<name>.csv`; returns the summary.
pub fn run(args: &FaultSweepArgs) -> Result<String> {
    let text = std::fs::read_to_string(&args.file)
        .bad_input(format!("cannot read {}", args.file.display()))?;
    let origin = args.file.display().to_string();
    let file: FaultSweepFile = crate::pipeline::scenario_file::parse_toml(&text, &origin)?;
    if !(1..=1000).contains(&file.cases) {
        return Err(Error::bad_input(format!(
            "{origin}: cases = {}: allowed is 1 to 1000",
            file.cases
        )));
    }
    if file.kinds.as_ref().is_some_and(Vec::is_empty) {
        return Err(Error::bad_input(format!(
            "{origin}: kinds is empty; leave it out for all seven"
        )));
    }
    let dir = args.file.parent();
    let base_path = file
        .base
        .as_ref()
        .map(|b| crate::pipeline::scenario_file::resolve(dir, b));
    let (base, _) = crate::pipeline::scenario_file::load(base_path.as_deref())?;
    let base_dir = base_path
        .as_deref()
        .and_then(Path::parent)
        .map(Path::to_path_buf);
    let prep = pipeline::prepare(base.clone(), base_dir.as_deref())?;
    let (proximal, distal) = pipeline::true_poses(&prep);
    let (plan, _) = pipeline::plan(&prep, &proximal, &distal)?;
    let faults = draw_faults(&file, plan.duration_s());
    let name = args
        .file
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("fault_sweep")
        .to_string();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .environment("cannot start the worker threads")?;
    let bar = indicatif::ProgressBar::new(faults.len() as u64);
    if args.progress {
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} faults {elapsed_precise} eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
    } else {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let results: Vec<Result<FaultCase>> = pool.install(|| {
        faults
            .par_iter()
            .enumerate()
            .map(|(index, fault)| {
                let mut scenario = base.clone();
                scenario.faults = vec![fault.clone()];
                // Loosening needs pins that can give way.
                if fault.kind == FaultKindChoice::PinLoosening {
                    scenario.pins.compliant = true;
                }
                let prep = pipeline::prepare(scenario, base_dir.as_deref())?;
                let (plan, _) = pipeline::plan(&prep, &proximal, &distal)?;
                let simulated = pipeline::simulate(&prep, &plan, false, false)?;
                // The check shots the run would take, from the frames the plan was made from.
                let checked = pipeline::check(&prep, (&plan, &(proximal, distal)), &simulated)?;
                bar.inc(1);
                Ok(judge(
                    index,
                    fault.clone(),
                    &prep.scenario,
                    &simulated,
                    checked.as_ref(),
                ))
            })
            .collect()
    });
    bar.finish_and_clear();
    let cases: Vec<FaultCase> = results.into_iter().collect::<Result<_>>()?;
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(&prep.scenario.outputs.dir));
    std::fs::create_dir_all(&out_dir)
        .environment(format!("cannot create {}", out_dir.display()))?;
    let summary = summarize(&file, &cases);
    let json_path = out_dir.join(format!("{name}.json"));
    let report = json!({ "description": file.description, "seed": file.seed, "summary": summary, "cases": cases });
    let bytes = serde_json::to_vec_pretty(&report).environment("cannot serialize the sweep")?;
    imaging::io::write_atomic(&json_path, &bytes)
        .environment(format!("cannot write {}", json_path.display()))?;
    let csv_path = out_dir.join(format!("{name}.csv"));
    imaging::io::write_atomic(&csv_path, csv(&cases).as_bytes())
        .environment(format!("cannot write {}", csv_path.display()))?;
    let html_path = out_dir.join("report.html");
    let console = format!(
        "{}\n  results: {}, {} and {}",
        table(&file, &cases, &summary),
        json_path.display(),
        csv_path.display(),
        html_path.display()
    );
    let page = crate::sinks::html::fault_sweep_page::page(
        &crate::sinks::html::fault_sweep_page::FaultSweepPage {
            name: &name,
            description: &file.description,
            summary: &summary,
            verdicts: &Verdict::ALL.map(Verdict::name),
            caught_by: caught_by(&cases),
            missed: missed(&cases),
            console: &console,
            sweep_text: &text,
            base_scenario: crate::sinks::html::scenario_toml(&base),
        },
    )?;
    crate::sinks::html::write(&html_path, &crate::sinks::html::render(&page)?)?;
    Ok(console)
}

/// Per kind and overall: counts, the share caught of those that threatened a limit, the
/// median time from fault to stop and the largest overshoot after a stop.
fn summarize(file: &FaultSweepFile, cases: &[FaultCase]) -> serde_json::Value {
    let kinds = file
        .kinds
        .clone()
        .unwrap_or_else(|| FaultKindChoice::ALL.to_vec());
    let of = |pick: &dyn Fn(&FaultCase) -> bool| {
        let chosen: Vec<&FaultCase> = cases.iter().filter(|c| pick(c)).collect();
        let count = |v: Verdict| chosen.iter().filter(|c| c.verdict == v).count();
        let (caught, found, missed) = (
            count(Verdict::Caught),
            count(Verdict::Found),
            count(Verdict::Missed),
        );
        let mut out = json!({
            "cases": chosen.len(),
            "caught_share_of_threatening": if caught + missed > 0 { json!(caught as f64 / (caught + missed) as f64) } else { json!(null) },
            "ended_silently": missed,
            "found_or_caught": caught + found,
            "median_fault_to_stop_s": median(chosen.iter().filter_map(|c| c.fault_to_stop_s).collect()),
            "max_overshoot_after_stop": chosen.iter().filter_map(|c| c.overshoot_after_stop).fold(0.0, f64::max),
        });
        for v in Verdict::ALL {
            out[v.name()] = json!(count(v));
        }
        out
    };
    let per_kind: serde_json::Map<String, serde_json::Value> = kinds
        .iter()
        .map(|k| {
            (
                k.name().to_string(),
                of(&|c: &FaultCase| c.fault.kind == *k),
            )
        })
        .collect();
    json!({ "all": of(&|_| true), "per_kind": per_kind })
}

fn table(file: &FaultSweepFile, cases: &[FaultCase], summary: &serde_json::Value) -> String {
    let mut s = format!(
        "fault sweep: {} ({} faults, seed {})\n\n  kind              cases  caught  found  harmless  beyond control  missed  caught share  fault to stop (median)  overshoot after stop (max)\n",
        file.description,
        cases.len(),
        file.seed
    );
    let row = |s: &mut String, name: &str, v: &serde_json::Value| {
        let share = v["caught_share_of_threatening"]
            .as_f64()
            .map_or_else(|| "-".to_string(), |x| format!("{:.0} %", 100.0 * x));
        let n = |k: &str| v[k].as_u64().unwrap_or(0);
        let _ = writeln!(
            s,
            "  {name:<16} {:>6} {:>7} {:>6} {:>9} {:>15} {:>7} {share:>13} {:>19.1} ms {:>24.1} %",
            n("cases"),
            n("caught"),
            n("found"),
            n("harmless"),
            n("beyond_control"),
            n("missed"),
            v["median_fault_to_stop_s"].as_f64().unwrap_or(f64::NAN) * 1e3,
            v["max_overshoot_after_stop"].as_f64().unwrap_or(f64::NAN) * 100.0
        );
    };
    if let Some(per) = summary["per_kind"].as_object() {
        for (k, v) in per {
            row(&mut s, k, v);
        }
    }
    row(&mut s, "all", &summary["all"]);
    let _ = writeln!(s, "\n  what caught or found each fault:");
    for (k, n) in caught_by(cases) {
        let _ = writeln!(s, "    {k:<34} {n:>4}");
    }
    let missed = missed(cases);
    if !missed.is_empty() {
        let _ = writeln!(s, "\n  missed:");
        for line in missed {
            let _ = writeln!(s, "    {line}");
        }
    }
    s
}

/// What caught or found the faults, each with its count, by name.
fn caught_by(cases: &[FaultCase]) -> Vec<(String, usize)> {
    let mut by: Vec<(String, usize)> = Vec::new();
    for c in cases {
        match by.iter_mut().find(|(k, _)| *k == c.caught_by) {
            Some((_, n)) => *n += 1,
            None => by.push((c.caught_by.clone(), 1)),
        }
    }
    by.sort();
    by
}

/// One line per fault that ended silently: its number, kind, time and why.
fn missed(cases: &[FaultCase]) -> Vec<String> {
    cases
        .iter()
        .filter(|c| c.verdict == Verdict::Missed)
        .map(|c| {
            format!(
                "#{} {} at {:.2} s: {}",
                c.index,
                c.fault.kind.name(),
                c.fault.at_s.unwrap_or(f64::NAN),
                c.why
            )
        })
        .collect()
}

fn csv(cases: &[FaultCase]) -> String {
    let mut out = String::from(
        "index,kind,at_s,verdict,caught_by,tripped_s,fault_to_stop_s,at_rating_s,over_bone_limit_s,overshoot_after_stop,robot_share_n,extend_slip_after_stop_mm,final_translation_mm,why\n",
    );
    let opt = |v: Option<f64>| v.map_or_else(String::new, |x| x.to_string());
    for c in cases {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},\"{}\"",
            c.index,
            c.fault.kind.name(),
            opt(c.fault.at_s),
            c.verdict.name(),
            c.caught_by,
            opt(c.tripped_s),
            opt(c.fault_to_stop_s),
            opt(c.at_rating_s),
            opt(c.over_bone_limit_s),
            opt(c.overshoot_after_stop),
            opt(c.robot_share_n),
            opt(c.extend_slip_after_stop_mm),
            opt(c.final_translation_mm),
            c.why.replace('"', "'")
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_draws_depend_only_on_the_seed_and_cover_every_kind_in_turn() {
        let file = FaultSweepFile {
            description: String::new(),
            base: None,
            cases: 14,
            seed: 7,
            kinds: None,
        };
        let a = draw_faults(&file, 40.0);
        assert_eq!(a, draw_faults(&file, 40.0));
        for (i, f) in a.iter().enumerate() {
            assert_eq!(f.kind, FaultKindChoice::ALL[i % 7]);
            f.check(i)
                .unwrap_or_else(|e| panic!("draw {i} is malformed: {e}"));
            assert!((0.0..40.0).contains(&f.at_s.unwrap_or(-1.0)));
        }
        let other = draw_faults(&FaultSweepFile { seed: 8, ..file }, 40.0);
        assert_ne!(a, other);
    }
}
