//! `robossis sweep`: force-budget studies. A sweep file expands to cases (spec), each case runs
//! through the pipeline at one or both fidelities (case), in parallel over the cores; the
//! results are a case table, a summary and plots (table, plots). `--shard K/N` runs one slice of
//! the cases and `robossis sweep merge` joins slices.

pub mod accuracy;
pub mod case;
pub mod fingerprint;
pub mod plots;
pub mod spec;
pub mod summary;
pub mod table;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use serde_json::{Value, json};

use crate::error::{Context, Error, Result, ResultExt};
use spec::Sweep;
use table::{ACTUATORS, FIDELITIES, Table};

/// What `robossis sweep` was asked.
pub struct SweepArgs {
    /// The sweep file.
    pub sweep: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// `(K, N)`: run the cases with index % N == K - 1.
    pub shard: Option<(usize, usize)>,
    /// Worker threads (default: one per core).
    pub threads: Option<usize>,
    /// Show a progress bar.
    pub progress: bool,
    /// Run past the time budget (never past the memory one).
    pub force: bool,
}

/// The budget of a whole sweep, estimated from its base scenario planned from the true poses:
/// each case's twin time (when the twin runs) over the threads, and each thread's memory.
fn check_budget(sweep: &Sweep, cases: usize, threads: usize, force: bool) -> Result<()> {
    let prep = crate::pipeline::prepare::prepare(sweep.base.clone(), sweep.base_dir.as_deref())
        .context("the sweep's base scenario")?;
    let (proximal, distal) = crate::pipeline::prepare::true_poses(&prep);
    let (plan, _) = crate::pipeline::plan::plan(&prep, &proximal, &distal)?;
    let simulations = usize::from(sweep.file.fidelity.dynamic());
    let case = crate::pipeline::simulate::estimate_simulations(&prep, &plan, false, simulations);
    let per_thread = cases.div_ceil(threads.max(1)) as f64;
    crate::pipeline::budget::RunEstimate {
        plan_samples: case.plan_samples,
        twin_steps: case.twin_steps,
        solver_substeps: case.solver_substeps.saturating_mul(cases as u64),
        image_pixels: case.image_pixels,
        memory_bytes: case.memory_bytes.saturating_mul(threads as u64),
        seconds: case.seconds * per_thread,
    }
    .check(
        &format!("this sweep ({cases} cases on {threads} threads)"),
        force,
    )
}

const MANIFEST: &str = "sweep.json";
const CASES: &str = "cases.csv";
const SUMMARY: &str = "summary.json";
const REPORT: &str = "report.html";

fn write_json(path: &Path, value: &Value) -> Result<()> {
    let bytes = serde_json::to_vec_pretty(value).environment("cannot serialize")?;
    imaging::io::write_atomic(path, &bytes).environment(format!("cannot write {}", path.display()))
}

/// Write the table, the summary (with `timing` if given) and the plots into `out`.
fn write_outputs(
    out: &Path,
    manifest: &Value,
    table: &Table,
    timing: Option<Value>,
) -> Result<(Value, Vec<plots::Plot>)> {
    std::fs::create_dir_all(out).environment(format!("cannot create {}", out.display()))?;
    imaging::io::write_atomic(&out.join(CASES), &table.to_csv()?)
        .environment(format!("cannot write {}", out.join(CASES).display()))?;
    write_json(&out.join(MANIFEST), manifest)?;
    let mut summary = summary::summary(table);
    summary["sweep"] = manifest.clone();
    if let Some(t) = timing {
        summary["timing"] = t;
    }
    write_json(&out.join(SUMMARY), &summary)?;
    let plots = plots::write_all(out, table)?;
    write_report(out, &summary, &plots)?;
    Ok((summary, plots))
}

/// The sweep's self-contained HTML report, `report.html`: the summary, the plots inline, the
/// console summary, the sweep file and the base scenario.
fn write_report(out: &Path, summary: &Value, plots: &[plots::Plot]) -> Result<()> {
    let figures = plots
        .iter()
        .map(|p| (p.caption.clone(), p.svg.clone()))
        .collect();
    let text = |key: &str| {
        summary["sweep"][key]
            .as_str()
            .unwrap_or("(not recorded by the robossis that ran this sweep)")
            .to_string()
    };
    let console = describe(summary, out, plots);
    let page = crate::sinks::html::sweep_page::page(&crate::sinks::html::sweep_page::SweepPage {
        summary,
        plots: figures,
        console: &console,
        sweep_text: text("sweep_text"),
        base_scenario: text("base_scenario"),
    })?;
    crate::sinks::html::write(&out.join(REPORT), &crate::sinks::html::render(&page)?)
}

/// The human summary of a sweep's summary JSON.
fn describe(summary: &Value, out: &Path, plots: &[plots::Plot]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} cases: {} passed, {} failed",
        summary["cases"], summary["passed"], summary["failed"]
    );
    if let Some(causes) = summary["failures_by_cause"].as_array() {
        for c in causes {
            let _ = writeln!(
                s,
                "  {:>5}  {}",
                c["cases"].as_u64().unwrap_or(0),
                c["cause"].as_str().unwrap_or("")
            );
        }
    }
    let checks = &summary["check_shots"];
    if checks.is_object() {
        let _ = writeln!(
            s,
            "\ncheck shots: {} of {} cases confirmed; corrections median {}, max {}; exposures median {}",
            checks["confirmed"],
            checks["cases"],
            checks["corrections"]["median"],
            checks["corrections"]["max"],
            checks["exposures"]["median"]
        );
    }
    for (_, name) in FIDELITIES {
        let Some(actuators) = summary["fidelities"][name]["actuators"].as_object() else {
            continue;
        };
        let _ = writeln!(
            s,
            "\n{name} peaks     median      p95      max   rating  cases over rating"
        );
        for a in ACTUATORS {
            let Some(e) = actuators.get(a) else { continue };
            let f = |k: &str| e[k].as_f64().unwrap_or(f64::NAN);
            let _ = writeln!(
                s,
                "  {:<14} {:>8.1} {:>8.1} {:>8.1} {:>8.1}  {:>5.1} %",
                a,
                f("median"),
                f("p95"),
                f("max"),
                f("rating_median"),
                100.0 * f("share_over_rating")
            );
        }
        for kind in ["largest_extend_force", "largest_swing_torque"] {
            let h = &summary["headline"][name][kind];
            if h.is_object() {
                let _ = writeln!(
                    s,
                    "  {}: {:.1} {} ({}, step {}, case {} {})",
                    kind.replace('_', " "),
                    h["value"].as_f64().unwrap_or(f64::NAN),
                    h["unit"].as_str().unwrap_or(""),
                    h["actuator"].as_str().unwrap_or(""),
                    h["step"].as_str().unwrap_or(""),
                    h["case"].as_str().unwrap_or(""),
                    h["parameters"]
                );
            }
        }
    }
    if let Some(t) = summary.get("timing") {
        let _ = write!(
            s,
            "\n{:.1} s wall on {} threads: {:.2} cases/s",
            t["wall_s"].as_f64().unwrap_or(f64::NAN),
            t["threads"],
            t["cases_per_s"].as_f64().unwrap_or(f64::NAN),
        );
        if let Some(p) = t["quasi_static_poses_per_s_per_thread"].as_f64() {
            let _ = write!(s, "; quasi-static {p:.0} poses/s per thread");
        }
        if let Some(r) = t["dynamic_real_time_factor"].as_f64() {
            let _ = write!(s, "; twin {r:.1}x real time (all threads)");
        }
        s.push('\n');
    }
    let _ = write!(
        s,
        "outputs: {}/{{{CASES}, {SUMMARY}, {MANIFEST}, {REPORT}}} and {} plots (PNG and SVG): {}",
        out.display(),
        plots.len(),
        plots
            .iter()
            .map(|p| p.stem.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    s
}

/// The cases that are not valid scenarios (a distribution or a value outside a field's range),
/// each with its reason: they become rows with that reason when the sweep runs.
fn invalid_cases(sweep: &Sweep, cases: &[spec::Case]) -> Vec<String> {
    cases
        .iter()
        .filter_map(|case| {
            let why = match sweep.scenario(case) {
                Ok(scenario) => scenario.out_of_range()?.to_string(),
                Err(e) => e,
            };
            Some(format!("case {}: {why}", case.index))
        })
        .collect()
}

/// `robossis sweep SWEEP.toml --dry-run`: the cases a sweep expands to.
pub fn dry_run(path: &Path) -> Result<String> {
    let sweep = Sweep::load(path)?;
    let cases = sweep.cases();
    let mut s = format!(
        "sweep {}: {}
{} cases, fidelity {}, poses from {}; fields: {}
",
        path.display(),
        sweep.file.description,
        cases.len(),
        json!(sweep.file.fidelity),
        json!(sweep.file.estimate_from),
        sweep
            .fields
            .iter()
            .map(|f| f.text.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    for case in cases.iter().take(10) {
        let values: Vec<String> = case.values.iter().map(ToString::to_string).collect();
        let _ = writeln!(s, "  case {}: {}", case.index, values.join(", "));
    }
    if cases.len() > 10 {
        let _ = writeln!(s, "  ... and {} more", cases.len() - 10);
    }
    let invalid = invalid_cases(&sweep, &cases);
    if let Some(first) = invalid.first() {
        let _ = writeln!(
            s,
            "warning: {} of {} cases are not valid scenarios and will be rows with the reason \
             (first: {first}); narrow the distributions to the fields' ranges to run them",
            invalid.len(),
            cases.len()
        );
    }
    Ok(s.trim_end().to_string())
}

/// `robossis sweep SWEEP.toml --out DIR`.
pub fn run(args: &SweepArgs) -> Result<String> {
    let sweep = Sweep::load(&args.sweep)?;
    let total = sweep.case_count();
    let cases: Vec<spec::Case> = sweep
        .cases()
        .into_iter()
        .filter(|c| args.shard.is_none_or(|(k, n)| c.index % n == k - 1))
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .environment("cannot start the worker threads")?;
    let threads = pool.current_num_threads();
    check_budget(&sweep, cases.len(), threads, args.force)?;
    let bar = indicatif::ProgressBar::new(cases.len() as u64);
    if args.progress {
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} cases, {msg} {elapsed_precise} eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message("0 failed");
    } else {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let failed = AtomicUsize::new(0);
    let start = Instant::now();
    let timed: Vec<(case::CaseResult, f64)> = pool.install(|| {
        cases
            .par_iter()
            .map(|c| {
                let t = Instant::now();
                let r = case::evaluate(&sweep, c);
                if !r.passed {
                    let n = failed.fetch_add(1, Ordering::Relaxed) + 1;
                    bar.set_message(format!("{n} failed"));
                }
                bar.inc(1);
                (r, t.elapsed().as_secs_f64())
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let (results, seconds): (Vec<_>, Vec<f64>) = timed.into_iter().unzip();
    let poses: usize = results.iter().map(|r| r.poses).sum();
    let simulated: f64 = results.iter().map(|r| r.simulated_s).sum();
    let busy: f64 = seconds.iter().sum();
    let budget_s: f64 = results.iter().map(|r| r.budget_wall_s).sum();
    let timing = json!({
        "wall_s": wall,
        "threads": threads,
        "cases_per_s": results.len() as f64 / wall,
        "quasi_static_poses": poses,
        // Per thread: the poses through IK, muscles and statics over the time spent in the
        // quasi-static budget alone (planning, checks and the twin excluded).
        "quasi_static_poses_per_s_per_thread": if budget_s > 0.0 { json!(poses as f64 / budget_s) } else { Value::Null },
        "threads_busy_s": busy,
        "dynamic_simulated_s": simulated,
        "dynamic_real_time_factor": if simulated > 0.0 { json!(simulated / wall) } else { Value::Null },
    });
    let fields: Vec<String> = sweep.fields.iter().map(|f| f.text.clone()).collect();
    let table = Table::of(&fields, &results);
    let manifest = json!({
        "sweep_file": sweep.path.display().to_string(),
        "description": sweep.file.description,
        "fingerprint": sweep.fingerprint(),
        "cases_total": total,
        "shard": args.shard.map(|(k, n)| format!("{k}/{n}")),
        "fields": fields,
        "robossis_version": env!("CARGO_PKG_VERSION"),
        // For the HTML report, as they were run (a merge elsewhere has neither file).
        "sweep_text": sweep.text(),
        "base_scenario": crate::sinks::html::scenario_toml(&sweep.base),
    });
    let (summary, plots) = write_outputs(&args.out, &manifest, &table, Some(timing))?;
    let shard = args
        .shard
        .map(|(k, n)| format!(" (shard {k}/{n} of {total})"))
        .unwrap_or_default();
    Ok(format!(
        "sweep {}{shard}: {}\n{}",
        sweep.path.display(),
        sweep.file.description,
        describe(&summary, &args.out, &plots)
    ))
}

/// `robossis sweep merge DIR... --out DIR`: join the shards of one sweep.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<String> {
    let mut manifest: Option<Value> = None;
    let mut merged = Table::default();
    for dir in dirs {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).bad_input(format!(
            "cannot read {} (is {} a sweep's output?)",
            path.display(),
            dir.display()
        ))?;
        let m: Value =
            serde_json::from_str(&text).bad_input(format!("{}: not JSON", path.display()))?;
        let print = serde_json::from_value::<fingerprint::Fingerprint>(m["fingerprint"].clone())
            .bad_input(format!(
                "{}: no fingerprint this version of robossis reads",
                path.display()
            ))?;
        let table = Table::read(&dir.join(CASES))?;
        if let Some(first) = &manifest {
            let first_print: fingerprint::Fingerprint =
                serde_json::from_value(first["fingerprint"].clone())
                    .bad_input("the first shard's fingerprint")?;
            let differences = first_print.differences(&print);
            if !differences.is_empty() {
                return Err(Error::bad_input(format!(
                    "{} cannot be merged with {}: they differ in {}",
                    dir.display(),
                    dirs[0].display(),
                    differences.join(", ")
                )));
            }
            if first["cases_total"] != m["cases_total"] {
                return Err(Error::bad_input(format!(
                    "{} is from another sweep ({} cases, not {})",
                    dir.display(),
                    m["cases_total"],
                    first["cases_total"]
                )));
            }
            if table.header != merged.header {
                return Err(Error::bad_input(format!(
                    "{}: the columns differ from the first shard's",
                    dir.display()
                )));
            }
        } else {
            merged.header = table.header.clone();
            manifest = Some(m);
        }
        merged.rows.extend(table.rows);
    }
    let mut manifest =
        manifest.ok_or_else(|| Error::bad_input("give at least one shard folder"))?;
    let index = |row: &Vec<String>| row.first().and_then(|c| c.parse::<usize>().ok());
    if let Some(row) = merged.rows.iter().find(|r| index(r).is_none()) {
        return Err(Error::bad_input(format!(
            "a row has no case number: {}",
            row.join(",")
        )));
    }
    merged.rows.sort_by_key(|r| index(r));
    let total = manifest["cases_total"].as_u64().unwrap_or(0) as usize;
    let have: Vec<usize> = merged.rows.iter().filter_map(index).collect();
    if let Some(w) = have.windows(2).find(|w| w[0] == w[1]) {
        return Err(Error::bad_input(format!(
            "case {} appears in two shards",
            w[0]
        )));
    }
    let missing: Vec<usize> = (0..total)
        .filter(|k| have.binary_search(k).is_err())
        .collect();
    if !missing.is_empty() {
        let first: Vec<String> = missing.iter().take(10).map(ToString::to_string).collect();
        return Err(Error::bad_input(format!(
            "{} of {total} cases are missing (first: {}); merge every shard",
            missing.len(),
            first.join(", ")
        )));
    }
    manifest["shard"] = Value::Null;
    let (summary, plots) = write_outputs(out, &manifest, &merged, None)?;
    Ok(format!(
        "merged {} shards\n{}",
        dirs.len(),
        describe(&summary, out, &plots)
    ))
}
