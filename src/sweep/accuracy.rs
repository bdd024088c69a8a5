//! The reduction's accuracy over a sweep: the final alignment error's distribution per
//! component (median, 95th percentile, largest; rotation and length as magnitudes) in
//! `summary.json`, and its histograms.

use plotters::prelude::*;
use serde_json::{Value, json};

use crate::error::Result;

use super::plots::{Panel, PanelSpec, err, panel};
use super::table::{Table, quantile, sorted};

/// The components: column, summary key, axis label, whether the magnitude is taken.
const COMPONENTS: [(&str, &str, &str, bool); 4] = [
    (
        "final_translation_mm",
        "translation_mm",
        "translation, mm",
        false,
    ),
    (
        "final_angulation_deg",
        "angulation_deg",
        "angulation, deg",
        false,
    ),
    (
        "final_rotation_deg",
        "rotation_deg",
        "axial rotation (magnitude), deg",
        true,
    ),
    (
        "final_length_mm",
        "length_mm",
        "length (magnitude), mm",
        true,
    ),
];

/// Bins of each histogram.
const BINS: usize = 20;

fn component(table: &Table, column: &str, magnitude: bool) -> Vec<f64> {
    sorted(
        table
            .values(column)
            .map(|v| if magnitude { v.abs() } else { v }),
    )
}

/// Whether any case has a final error.
pub fn has_final_errors(table: &Table) -> bool {
    table.values("final_translation_mm").next().is_some()
}

/// `final_error.{translation_mm, angulation_deg, rotation_deg, length_mm}.{median, p95, max}`
/// over the cases that reached an end pose, and where the error came from (`plan`: the plan's
/// end pose tracked exactly; `twin`: the simulation's end).
pub fn summary(table: &Table) -> Value {
    if !has_final_errors(table) {
        return Value::Null;
    }
    let mut out = serde_json::Map::new();
    for (column, key, _, magnitude) in COMPONENTS {
        let v = component(table, column, magnitude);
        out.insert(
            key.to_string(),
            json!({
                "cases": v.len(),
                "median": quantile(&v, 0.5),
                "p95": quantile(&v, 0.95),
                "max": v.last().copied().unwrap_or(f64::NAN),
            }),
        );
    }
    let from: Vec<&str> = table
        .texts("final_from")
        .into_iter()
        .filter(|s| !s.is_empty())
        .collect();
    let twin = from.iter().filter(|s| **s == "twin").count();
    out.insert(
        "from".into(),
        json!({ "twin": twin, "plan": from.len() - twin }),
    );
    Value::Object(out)
}

/// One histogram per component, with the median and 95th percentile marked.
pub fn histograms<DB: DrawingBackend>(root: Panel<'_, DB>, table: &Table) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    for (area, (column, _, label, magnitude)) in root.split_evenly((1, 4)).iter().zip(COMPONENTS) {
        let v = component(table, column, magnitude);
        let lo = if magnitude {
            0.0
        } else {
            v.first().copied().unwrap_or(0.0).min(0.0)
        };
        // The axis ends at three times the 95th percentile: a gross failure would squeeze
        // the rest into one bin; cases beyond go to the last bin and are counted in the title.
        let largest = v.last().copied().unwrap_or(1.0);
        let hi = largest.min(3.0 * quantile(&v, 0.95)).max(lo + 1e-6) * 1.05;
        let beyond = v.iter().filter(|x| **x > hi).count();
        let width = (hi - lo) / BINS as f64;
        let mut counts = [0usize; BINS];
        for x in &v {
            let k = (((x - lo) / width).max(0.0) as usize).min(BINS - 1);
            counts[k] += 1;
        }
        let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.15;
        let title = if beyond > 0 {
            format!("{} cases ({beyond} beyond, up to {largest:.1})", v.len())
        } else {
            format!("{} cases", v.len())
        };
        let spec = PanelSpec {
            title,
            x_label: label,
            y_label: "cases",
            x: (lo, hi),
            y: (0.0, top),
            x_names: None,
            headroom: false,
        };
        let mut chart = panel(area, &spec)?;
        chart
            .draw_series(counts.iter().enumerate().map(|(k, &n)| {
                let x0 = lo + k as f64 * width;
                Rectangle::new([(x0, 0.0), (x0 + width, n as f64)], BLUE.mix(0.5).filled())
            }))
            .map_err(err)?;
        for (q, colour) in [(0.5, BLACK), (0.95, RED)] {
            let x = quantile(&v, q);
            chart
                .draw_series(DashedLineSeries::new(
                    [(x, 0.0), (x, top)],
                    6,
                    4,
                    colour.stroke_width(2),
                ))
                .map_err(err)?
                .label(if q < 0.9 {
                    format!("median {x:.2}")
                } else {
                    format!("p95 {x:.2}")
                })
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)
}
