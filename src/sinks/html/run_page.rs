//! The HTML report of one `robossis run`: the verdict, the final error against the tolerance,
//! the per-step peaks, the twin's forces and alignment over time, the refusals by cause, the
//! X-ray views with their detections, the console summary and the scenario.

use serde_json::Value;
use sim::TwinState;

use super::page::{Block, Page, Section, Table, Verdict};
use super::plots::{self, Limit, Series};
use crate::error::Result;
use crate::pipeline::{Estimated, Prepared};

/// Longest side of a view on the page, px (the detector's full size is in the recording).
const VIEW_PX: u32 = 640;

/// What a run's page is made of.
pub struct RunPage<'a> {
    /// The scenario's name (its file stem).
    pub name: &'a str,
    /// The prepared models and the scenario.
    pub prep: &'a Prepared,
    /// The views, detections and estimates.
    pub est: &'a Estimated,
    /// The JSON report as written.
    pub report: &'a Value,
    /// The twin's recorded states (empty when the plan was refused before the twin ran).
    pub states: &'a [TwinState],
    /// The plan's failed checks, one line each.
    pub violations: Vec<String>,
    /// The console summary.
    pub summary: &'a str,
    /// Why the run failed (the error line), or `None` when it passed.
    pub failure: Option<String>,
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn fixed(v: &Value, digits: usize) -> String {
    let x = f(v);
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "-".to_string()
    }
}

/// The final error against the tolerance, component by component.
fn error_table(page: &RunPage<'_>) -> Table {
    let tol = &page.prep.scenario.tolerance;
    let mut t = Table::new(&[
        "component",
        "final error",
        "from the true poses",
        "tolerance",
    ]);
    let r = page.report;
    for (key, name, unit, tolerance) in [
        ("translation_mm", "translation", "mm", tol.translation_mm),
        ("angulation_deg", "angulation", "deg", tol.angulation_deg),
        ("rotation_deg", "axial rotation", "deg", tol.rotation_deg),
        ("length_mm", "length", "mm", tol.length_mm),
    ] {
        let value = f(&r["final_error"][key]);
        t.row(
            vec![
                name.to_string(),
                format!("{} {unit}", fixed(&r["final_error"][key], 3)),
                format!("{} {unit}", fixed(&r["final_error_from_truth"][key], 3)),
                format!("{tolerance} {unit}"),
            ],
            value.is_nan() || value.abs() > tolerance,
        );
    }
    t
}

/// Per step: its span, the largest force and torque with their actuator, the muscles' peak.
fn steps_table(report: &Value) -> Table {
    let mut t = Table::new(&[
        "step",
        "from, s",
        "to, s",
        "peak force, N",
        "peak torque, N m",
        "peak muscles, N",
    ]);
    for step in report["steps"].as_array().into_iter().flatten() {
        let best = |key: &str| {
            step["actuators"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|a| Some((a[key].as_f64()?, a["actuator"].as_str()?, f(&a["rating"]))))
                .fold(None, |b: Option<(f64, &str, f64)>, x| match b {
                    Some(b) if b.0 >= x.0 => Some(b),
                    _ => Some(x),
                })
        };
        let cell =
            |key: &str| best(key).map_or("-".to_string(), |(v, a, _)| format!("{v:.1} ({a})"));
        let over = ["peak_force_n", "peak_torque_nm"]
            .iter()
            .any(|k| best(k).is_some_and(|(v, _, rating)| v > rating));
        t.row(
            vec![
                step["name"].as_str().unwrap_or("").to_string(),
                fixed(&step["start_s"], 2),
                fixed(&step["end_s"], 2),
                cell("peak_force_n"),
                cell("peak_torque_nm"),
                fixed(&step["peak_muscle_total_n"], 1),
            ],
            over,
        );
    }
    t
}

/// The twin's efforts, the load on the bone and the alignment over time.
fn twin_figures(page: &RunPage<'_>) -> Result<Vec<Block>> {
    let states = page.states;
    if states.is_empty() {
        return Ok(vec![Block::Text {
            text: "The twin did not run to the end: the plan was refused before it, or the twin \
                   failed while settling (see the refusals and the verdict)."
                .into(),
        }]);
    }
    let t: Vec<f64> = states.iter().map(|s| s.time_s).collect();
    let actuators = page.prep.robot.actuators();
    let mut blocks = Vec::new();
    for (kind, title, (label, unit)) in [
        (
            robot_model::ActuatorKind::Extend,
            "Extend forces",
            ("force, N", "N"),
        ),
        (
            robot_model::ActuatorKind::Swing,
            "Swing torques",
            ("torque, N m", "N m"),
        ),
    ] {
        let ids: Vec<_> = robot_model::ActuatorId::ALL
            .iter()
            .filter(|id| id.kind == kind)
            .collect();
        let values: Vec<Vec<f64>> = ids
            .iter()
            .map(|id| {
                states
                    .iter()
                    .map(|s| s.actuator_efforts[id.index()])
                    .collect()
            })
            .collect();
        let series: Vec<Series<'_>> = ids
            .iter()
            .zip(&values)
            .map(|(id, v)| Series {
                name: actuators[id.index()].name.clone(),
                values: v,
            })
            .collect();
        let mut ratings: Vec<f64> = ids
            .iter()
            .map(|id| actuators[id.index()].effort_rating)
            .collect();
        ratings.sort_by(f64::total_cmp);
        ratings.dedup();
        let limits: Vec<Limit> = ratings
            .iter()
            .flat_map(|&r| [r, -r])
            .map(|r| Limit {
                name: format!("rating {r:+.0} {unit}"),
                value: r,
            })
            .collect();
        let (svg, off) = plots::time_series(title, label, &t, &series, &limits)?;
        blocks.push(Block::Figure {
            svg,
            caption: caption(title, &off),
        });
    }
    let bone: Vec<f64> = states.iter().map(|s| s.bone_force_n).collect();
    let pull: Vec<f64> = states.iter().map(|s| s.muscle_pull_n).collect();
    let (svg, off) = plots::time_series(
        "Load on the distal pins",
        "force, N",
        &t,
        &[
            Series {
                name: "bone force".into(),
                values: &bone,
            },
            Series {
                name: "muscle pull".into(),
                values: &pull,
            },
        ],
        &[],
    )?;
    blocks.push(Block::Figure {
        svg,
        caption: caption(
            "The force the distal pins carry to the bone, and the muscles' part of it",
            &off,
        ),
    });
    let tol = &page.prep.scenario.tolerance;
    let of = |pick: fn(&sim::AlignmentError) -> f64| -> Vec<f64> {
        states.iter().map(|s| pick(&s.alignment)).collect()
    };
    let (translation, length) = (of(|a| a.translation_m * 1e3), of(|a| a.length_m * 1e3));
    blocks.push(alignment_figure(
        (&t, "Alignment error: distances", "mm"),
        "The fragments' misalignment against the intact bone over the reduction",
        ("translation", &translation, tol.translation_mm),
        ("length", &length, tol.length_mm),
    )?);
    let (angulation, rotation) = (
        of(|a| a.angulation_rad.to_degrees()),
        of(|a| a.rotation_rad.to_degrees()),
    );
    blocks.push(alignment_figure(
        (&t, "Alignment error: angles", "deg"),
        "Angulation and axial rotation against the intact bone",
        ("angulation", &angulation, tol.angulation_deg),
        ("axial rotation", &rotation, tol.rotation_deg),
    )?);
    Ok(blocks)
}

/// One alignment plot over time `(t_s, title, unit)`: a magnitude with its tolerance above zero
/// and a signed component with its tolerance either side, each `(name, values, tolerance)`.
fn alignment_figure(
    (t, title, unit): (&[f64], &str, &str),
    text: &str,
    magnitude: (&str, &[f64], f64),
    signed: (&str, &[f64], f64),
) -> Result<Block> {
    let series = [magnitude, signed].map(|(name, values, _)| Series {
        name: name.to_string(),
        values,
    });
    let limits = [
        (magnitude.0, magnitude.2, ""),
        (signed.0, signed.2, "+"),
        (signed.0, -signed.2, ""),
    ]
    .map(|(name, value, sign)| Limit {
        name: format!("{name} tolerance {sign}{value} {unit}"),
        value,
    });
    let (svg, off) = plots::time_series(title, unit, t, &series, &limits)?;
    Ok(Block::Figure {
        svg,
        caption: caption(text, &off),
    })
}

/// A caption, naming the limits the data's scale leaves out.
fn caption(text: &str, off_scale: &[String]) -> String {
    if off_scale.is_empty() {
        format!("{text}.")
    } else {
        format!("{text}. Off the scale: {}.", off_scale.join(", "))
    }
}

/// What was refused, under its cause.
fn refusals(page: &RunPage<'_>) -> Vec<Block> {
    let r = page.report;
    let mut causes: Vec<(&str, Vec<String>)> = Vec::new();
    if !page.violations.is_empty() {
        causes.push(("The plan's pre-flight checks", page.violations.clone()));
    }
    if let Some(why) = r["refused_by_consequence"].as_str() {
        causes.push((
            "The views' uncertainty (refused by consequence)",
            vec![why.to_string()],
        ));
    }
    if let Some(why) = r["simulation_error"].as_str() {
        causes.push(("The twin or its safety monitor", vec![why.to_string()]));
    }
    if let Some(why) = r["simulation_from_truth_error"].as_str() {
        causes.push(("The twin from the true poses", vec![why.to_string()]));
    }
    let unconfirmed: Vec<String> = r["check_shots"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|s| s["problem"].as_str().map(String::from))
        .collect();
    if !unconfirmed.is_empty() {
        causes.push(("The check shots", unconfirmed));
    }
    if causes.is_empty() {
        return vec![Block::Text {
            text: "Nothing was refused: the plan passed its pre-flight checks, and the views' \
                   uncertainty keeps the alignment within the tolerance."
                .into(),
        }];
    }
    causes
        .into_iter()
        .flat_map(|(cause, items)| {
            [
                Block::Text {
                    text: format!("{cause}:"),
                },
                Block::List { items },
            ]
        })
        .collect()
}

/// Each view as the detection saw it, with the coin, the shafts and the pins drawn on it.
fn views(page: &RunPage<'_>) -> Result<Vec<Block>> {
    let mut blocks = Vec::new();
    let truth = &page.prep.scenario.carm.view_angles_deg;
    for (k, (image, detection)) in page
        .est
        .views
        .images
        .iter()
        .zip(&page.est.detections)
        .enumerate()
    {
        let overlay = imaging::detect::overlay::overlay(image, detection);
        let true_angle = truth
            .get(k)
            .map_or(String::new(), |a| format!(" (true {a:.2} deg)"));
        blocks.push(Block::Image {
            src: super::rgb_data_url(&overlay, VIEW_PX)?,
            caption: format!(
                "View {}: the coin gives theta {:.2} deg{true_angle}; {} x {} px",
                k + 1,
                detection.marker.theta_deg,
                image.width(),
                image.height()
            ),
        });
    }
    Ok(blocks)
}

/// The whole page.
pub fn page(page: &RunPage<'_>) -> Result<Page> {
    let scenario = super::scenario_toml(&page.prep.scenario);
    let mut summary = Section::new("summary", "Summary")
        .with(Block::Text {
            text: "The final error of the reduction against the intact bone, and the run from \
                   the true poses (the twin's own share)."
                .into(),
        })
        .with(Block::Table(error_table(page)))
        .with(Block::Text {
            text: "Per step, the largest actuator efforts and the muscles' total (red: over a \
                   rating)."
                .into(),
        })
        .with(Block::Table(steps_table(page.report)));
    let safety = crate::sinks::safety_report::summary_lines(page.report);
    if !safety.is_empty() {
        summary = summary.with(Block::List { items: safety });
    }
    let mut twin = Section::new("twin", "Forces and alignment");
    twin.blocks = twin_figures(page)?;
    let mut refused = Section::new("refusals", "Refusals by cause");
    refused.blocks = refusals(page);
    let mut xray = Section::new("views", "X-ray views");
    xray.blocks = views(page)?;
    Ok(Page {
        title: format!("Scenario {}", page.name),
        subtitle: page.prep.scenario.description.clone(),
        verdict: match &page.failure {
            None => Verdict {
                passed: true,
                text: "Passed: the reduction ends within the scenario's tolerance".into(),
            },
            Some(why) => Verdict {
                passed: false,
                text: format!("Failed: {why}"),
            },
        },
        sections: vec![
            summary,
            twin,
            refused,
            xray,
            Section::code("console", "Console summary", page.summary.to_string()),
            Section::code("scenario", "Scenario", scenario),
        ],
        built_by: super::BUILT_BY.to_string(),
    })
}
