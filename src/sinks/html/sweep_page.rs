//! The HTML report of a force-budget sweep (`report.html` in its folder, also after a merge):
//! the cases passed and failed, the failures by cause, the peaks per fidelity and actuator
//! against their ratings, the final error, every plot, the console summary and the sweep file.

use serde_json::Value;

use super::page::{Block, Page, Section, Table, Verdict};
use crate::error::Result;

/// What a sweep's page is made of.
pub struct SweepPage<'a> {
    /// The sweep's summary (`summary.json`).
    pub summary: &'a Value,
    /// The plots: each one's caption and SVG.
    pub plots: Vec<(String, String)>,
    /// The console summary.
    pub console: &'a str,
    /// The sweep file's text, or why it is not shown.
    pub sweep_text: String,
    /// The base scenario as resolved (every default filled in), as TOML.
    pub base_scenario: String,
}

fn number(v: &Value, digits: usize) -> String {
    v.as_f64()
        .filter(|x| x.is_finite())
        .map_or("-".to_string(), |x| format!("{x:.digits$}"))
}

/// The whole page.
pub fn page(p: &SweepPage<'_>) -> Result<Page> {
    let s = p.summary;
    let cases = s["cases"].as_u64().unwrap_or(0);
    let failed = s["failed"].as_u64().unwrap_or(0);
    let mut summary = Section::new("summary", "Summary").with(Block::Text {
        text: format!(
            "{cases} cases: {} passed, {failed} failed.",
            s["passed"].as_u64().unwrap_or(0)
        ),
    });
    for (name, fidelity) in s["fidelities"].as_object().into_iter().flatten() {
        let mut t = Table::new(&[
            "actuator",
            "median",
            "p95",
            "max",
            "rating",
            "unit",
            "cases over rating",
        ]);
        for (actuator, e) in fidelity["actuators"].as_object().into_iter().flatten() {
            let over = e["share_over_rating"].as_f64().unwrap_or(0.0);
            t.row(
                vec![
                    actuator.clone(),
                    number(&e["median"], 1),
                    number(&e["p95"], 1),
                    number(&e["max"], 1),
                    number(&e["rating_median"], 1),
                    e["unit"].as_str().unwrap_or("").to_string(),
                    format!("{:.1} %", 100.0 * over),
                ],
                over > 0.0,
            );
        }
        summary = summary
            .with(Block::Text {
                text: format!(
                    "Peak efforts over the cases, {} (red: some cases over the rating).",
                    name.replace('_', "-")
                ),
            })
            .with(Block::Table(t));
        let headlines: Vec<String> = ["largest_extend_force", "largest_swing_torque"]
            .iter()
            .filter_map(|k| {
                let h = &s["headline"][name][*k];
                h.is_object().then(|| {
                    format!(
                        "{}: {} {} ({}, step {}, case {} {})",
                        k.replace('_', " "),
                        number(&h["value"], 1),
                        h["unit"].as_str().unwrap_or(""),
                        h["actuator"].as_str().unwrap_or(""),
                        h["step"].as_str().unwrap_or(""),
                        h["case"].as_str().unwrap_or(""),
                        h["parameters"]
                    )
                })
            })
            .collect();
        if !headlines.is_empty() {
            summary = summary.with(Block::List { items: headlines });
        }
    }
    let e = &s["final_error"];
    if e.is_object() {
        let mut t = Table::new(&["final error", "median", "p95", "max", "cases"]);
        for (key, name) in [
            ("translation_mm", "translation, mm"),
            ("angulation_deg", "angulation, deg"),
            ("rotation_deg", "axial rotation, deg"),
            ("length_mm", "length, mm"),
        ] {
            t.row(
                vec![
                    name.to_string(),
                    number(&e[key]["median"], 3),
                    number(&e[key]["p95"], 3),
                    number(&e[key]["max"], 3),
                    e[key]["cases"].to_string(),
                ],
                false,
            );
        }
        summary = summary.with(Block::Table(t));
    }
    let causes = s["failures_by_cause"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    let mut refusals = Section::new("refusals", "Failures by cause");
    if causes.is_empty() {
        refusals = refusals.with(Block::Text {
            text: "No case failed.".into(),
        });
    } else {
        let mut t = Table::new(&["cause", "cases"]);
        for c in &causes {
            t.row(
                vec![
                    c["cause"].as_str().unwrap_or("").to_string(),
                    c["cases"].to_string(),
                ],
                true,
            );
        }
        refusals = refusals.with(Block::Table(t));
        let first: Vec<String> = s["failures_first_20"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|f| match (f["case"].as_str(), f["reason"].as_str()) {
                (Some(case), Some(reason)) => format!("case {case}: {reason}"),
                _ => f.to_string(),
            })
            .collect();
        if !first.is_empty() {
            refusals = refusals
                .with(Block::Text {
                    text: "The first failed cases:".into(),
                })
                .with(Block::List { items: first });
        }
    }
    let mut plots = Section::new("plots", "Plots");
    for (caption, svg) in &p.plots {
        plots = plots.with(Block::Figure {
            svg: svg.clone(),
            caption: caption.clone(),
        });
    }
    let description = s["sweep"]["description"].as_str().unwrap_or("").to_string();
    Ok(Page {
        title: format!(
            "Sweep {}",
            s["sweep"]["sweep_file"]
                .as_str()
                .and_then(|f| std::path::Path::new(f).file_stem()?.to_str())
                .unwrap_or("")
        ),
        subtitle: description,
        verdict: Verdict {
            passed: failed == 0,
            text: if failed == 0 {
                format!("All {cases} cases passed")
            } else {
                format!("{failed} of {cases} cases failed: see the failures by cause")
            },
        },
        sections: vec![
            summary,
            refusals,
            plots,
            Section::code("console", "Console summary", p.console.to_string()),
            Section::code("sweep", "Sweep file", p.sweep_text.clone()),
            Section::code("base", "Base scenario", p.base_scenario.clone()),
        ],
        built_by: super::BUILT_BY.to_string(),
    })
}
