//! The HTML report of a fault sweep (`report.html` in its output folder): per fault kind, the
//! verdicts as a table and a stacked bar chart, what caught each fault, the missed faults, the
//! console summary and the sweep file.

use serde_json::Value;

use super::page::{Block, Page, Section, Table, Verdict};
use super::plots;
use crate::error::Result;

/// What a fault sweep's page is made of.
pub struct FaultSweepPage<'a> {
    /// The sweep's name (its file stem).
    pub name: &'a str,
    /// Its description.
    pub description: &'a str,
    /// The summary (`per_kind` and `all`).
    pub summary: &'a Value,
    /// The verdicts' names in the summary, in table order ("caught", ..., "missed").
    pub verdicts: &'a [&'a str],
    /// What caught or found the faults, with counts.
    pub caught_by: Vec<(String, usize)>,
    /// One line per missed fault.
    pub missed: Vec<String>,
    /// The console summary.
    pub console: &'a str,
    /// The sweep file's text.
    pub sweep_text: &'a str,
    /// The base scenario as resolved (every default filled in), as TOML.
    pub base_scenario: String,
}

fn row(t: &mut Table, verdicts: &[&str], name: &str, v: &Value) {
    let n = |k: &str| v[k].as_u64().unwrap_or(0);
    let mut cells = vec![name.to_string(), n("cases").to_string()];
    cells.extend(verdicts.iter().map(|k| n(k).to_string()));
    cells.push(
        v["caught_share_of_threatening"]
            .as_f64()
            .map_or("-".to_string(), |x| format!("{:.0} %", 100.0 * x)),
    );
    cells.push(
        v["median_fault_to_stop_s"]
            .as_f64()
            .filter(|x| x.is_finite())
            .map_or("-".to_string(), |x| format!("{:.1} ms", x * 1e3)),
    );
    cells.push(
        v["max_overshoot_after_stop"]
            .as_f64()
            .map_or("-".to_string(), |x| format!("{:.1} %", x * 100.0)),
    );
    t.row(cells, n("missed") > 0);
}

/// A verdict's colour: the monitor's catches green, the check shots' finds blue, the harmless
/// grey, beyond control amber, the missed red.
fn verdict_colour(verdict: &str) -> [u8; 3] {
    match verdict {
        "caught" => [44, 160, 44],
        "found" => [31, 119, 180],
        "harmless" => [170, 170, 170],
        "beyond_control" => [255, 160, 20],
        _ => [214, 39, 40],
    }
}

/// The whole page.
pub fn page(p: &FaultSweepPage<'_>) -> Result<Page> {
    let names: Vec<String> = p.verdicts.iter().map(|v| v.replace('_', " ")).collect();
    let mut header = vec!["kind", "cases"];
    header.extend(names.iter().map(String::as_str));
    header.extend([
        "caught share",
        "fault to stop (median)",
        "overshoot after stop (max)",
    ]);
    let mut t = Table::new(&header);
    let per_kind = p.summary["per_kind"]
        .as_object()
        .cloned()
        .unwrap_or_default();
    for (kind, v) in &per_kind {
        row(&mut t, p.verdicts, kind, v);
    }
    row(&mut t, p.verdicts, "all", &p.summary["all"]);
    let bars: Vec<(String, Vec<u64>)> = per_kind
        .iter()
        .map(|(kind, v)| {
            (
                kind.replace('_', " "),
                p.verdicts
                    .iter()
                    .map(|k| v[*k].as_u64().unwrap_or(0))
                    .collect(),
            )
        })
        .collect();
    let parts: Vec<(&str, [u8; 3])> = p
        .verdicts
        .iter()
        .zip(&names)
        .map(|(v, name)| (name.as_str(), verdict_colour(v)))
        .collect();
    let chart = plots::stacked_bars("Verdicts per fault kind", &bars, &parts)?;
    let mut by = Table::new(&["what caught or found the fault", "cases"]);
    for (k, n) in &p.caught_by {
        by.row(vec![k.clone(), n.to_string()], false);
    }
    let missed = p.summary["all"]["missed"].as_u64().unwrap_or(0);
    let cases = p.summary["all"]["cases"].as_u64().unwrap_or(0);
    let mut refusals = Section::new("missed", "Missed faults");
    refusals = if p.missed.is_empty() {
        refusals.with(Block::Text {
            text: "No fault ended silently: each one the monitor had to catch, it caught.".into(),
        })
    } else {
        refusals.with(Block::List {
            items: p.missed.clone(),
        })
    };
    Ok(Page {
        title: format!("Fault sweep {}", p.name),
        subtitle: p.description.to_string(),
        verdict: Verdict {
            passed: missed == 0,
            text: if missed == 0 {
                format!("{cases} faults: none missed")
            } else {
                format!("{missed} of {cases} faults missed: see the missed faults")
            },
        },
        sections: vec![
            Section::new("summary", "Summary")
                .with(Block::Text {
                    text: "Per fault kind, the verdicts (red: some faults missed), the share \
                           caught of those that threatened a limit, and how fast the stops came."
                        .into(),
                })
                .with(Block::Table(t))
                .with(Block::Figure {
                    svg: chart,
                    caption: "The verdicts of each fault kind's cases.".into(),
                })
                .with(Block::Table(by)),
            refusals,
            Section::code("console", "Console summary", p.console.to_string()),
            Section::code("sweep", "Fault sweep file", p.sweep_text.to_string()),
            Section::code("base", "Base scenario", p.base_scenario.clone()),
        ],
        built_by: super::BUILT_BY.to_string(),
    })
}
