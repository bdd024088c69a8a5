//! The reduction's accuracy over a sweep: the final alignment error's distribution per
//! component (median, 95th percentile, largest; rotation and length as magnitudes) in
//! `summary.json` (its histograms are drawn in `plots`).

use serde_json::{Value, json};

use super::table::{Table, quantile, sorted};

/// The components: column, summary key, axis label, whether the magnitude is taken.
pub(super) const COMPONENTS: [(&str, &str, &str, bool); 4] = [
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
pub(super) const BINS: usize = 20;

pub(super) fn component(table: &Table, column: &str, magnitude: bool) -> Vec<f64> {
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
