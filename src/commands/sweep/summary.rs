//! The sweep's summary (`summary.json`), computed from the case table: per fidelity and
//! actuator the distribution of peaks and the share of cases over the rating, the per-step
//! envelope, the headline, how the fidelities compare, and the final error's distribution.

use serde_json::{Value, json};

use super::accuracy;
use robot_model::ACTUATOR_COUNT;

use super::table::{ACTUATORS, FIDELITIES, STEPS, Table, is_swing, quantile, sorted};

fn stats(values: &[f64]) -> Value {
    json!({
        "cases": values.len(),
        "median": quantile(values, 0.5),
        "p95": quantile(values, 0.95),
        "max": values.last().copied().unwrap_or(f64::NAN),
    })
}

/// The summary of a table: per fidelity and actuator the distribution of peaks and the share of
/// cases over the rating; the per-step envelope; the headline; how the fidelities compare.
pub fn summary(table: &Table) -> Value {
    let passed = table
        .texts("passed")
        .iter()
        .filter(|p| **p == "true")
        .count();
    let failures: Vec<Value> = table
        .texts("reason")
        .iter()
        .zip(table.texts("case"))
        .filter(|(r, _)| !r.is_empty())
        .take(20)
        .map(|(r, c)| json!({ "case": c, "reason": r }))
        .collect();
    let mut fidelities = serde_json::Map::new();
    let mut headline = serde_json::Map::new();
    for (prefix, name) in FIDELITIES {
        let mut actuators = serde_json::Map::new();
        let mut any = false;
        for (k, a) in ACTUATORS.iter().enumerate() {
            let peaks = table.numbers(&format!("{prefix}_peak_{a}"));
            let ratings = table.numbers(&format!("rating_{a}"));
            let values = sorted(peaks.iter().flatten().copied());
            if values.is_empty() {
                continue;
            }
            any = true;
            let over = peaks
                .iter()
                .zip(&ratings)
                .filter(|(p, r)| matches!((p, r), (Some(p), Some(r)) if p > r))
                .count();
            let rating = sorted(ratings.iter().flatten().copied());
            let mut entry = stats(&values);
            entry["unit"] = json!(if is_swing(k) { "N m" } else { "N" });
            entry["rating_median"] = json!(quantile(&rating, 0.5));
            entry["share_over_rating"] = json!(over as f64 / values.len() as f64);
            let steps = if prefix == "qs" {
                &STEPS[..5]
            } else {
                &STEPS[..]
            };
            let envelope: serde_json::Map<String, Value> = steps
                .iter()
                .map(|s| {
                    let v = sorted(table.numbers(&format!("{prefix}_{s}_{a}")).into_iter().flatten());
                    ((*s).to_string(), json!({ "median": quantile(&v, 0.5), "max": v.last().copied().unwrap_or(f64::NAN) }))
                })
                .collect();
            entry["per_step"] = Value::Object(envelope);
            actuators.insert((*a).to_string(), entry);
        }
        if !any {
            continue;
        }
        for (kind, swing) in [
            ("largest_swing_torque", true),
            ("largest_extend_force", false),
        ] {
            let mut best: Option<(f64, usize, usize)> = None;
            for k in (0..ACTUATOR_COUNT).filter(|&k| is_swing(k) == swing) {
                for (row, v) in table
                    .numbers(&format!("{prefix}_peak_{}", ACTUATORS[k]))
                    .iter()
                    .enumerate()
                {
                    if let Some(v) = *v
                        && best.is_none_or(|b| v > b.0)
                    {
                        best = Some((v, k, row));
                    }
                }
            }
            if let Some((v, k, row)) = best {
                let step = table.texts(&format!("{prefix}_peak_step_{}", ACTUATORS[k]))[row];
                let case = table.texts("case")[row];
                let params: serde_json::Map<String, Value> = table
                    .fields()
                    .iter()
                    .map(|f| (f.clone(), json!(table.texts(f)[row])))
                    .collect();
                let entry = headline
                    .entry(name.to_string())
                    .or_insert_with(|| json!({}));
                entry[kind] = json!({
                    "value": v,
                    "unit": if swing { "N m" } else { "N" },
                    "actuator": ACTUATORS[k].trim_end_matches("_n_m").trim_end_matches("_n"),
                    "step": step,
                    "case": case,
                    "parameters": params,
                });
            }
        }
        let muscle = sorted(
            table
                .numbers(&format!("{prefix}_muscle_peak_n"))
                .into_iter()
                .flatten(),
        );
        fidelities.insert(
            name.to_string(),
            json!({ "actuators": actuators, "muscle_peak_n": stats(&muscle) }),
        );
    }
    json!({
        "cases": table.rows.len(),
        "passed": passed,
        "failed": table.rows.len() - passed,
        "failures_first_20": failures,
        "fidelities": fidelities,
        "headline": headline,
        "quasi_static_vs_dynamic": compare(table),
        "final_error": accuracy::summary(table),
    })
}

/// Quasi-static against dynamic overall peaks, over the cases with both: per actuator the
/// differences (quasi-static minus dynamic) in its unit, and as a share of the rating.
fn compare(table: &Table) -> Value {
    let mut out = serde_json::Map::new();
    for (k, a) in ACTUATORS.iter().enumerate() {
        let qs = table.numbers(&format!("qs_peak_{a}"));
        let dy = table.numbers(&format!("dyn_peak_{a}"));
        let rating = table.numbers(&format!("rating_{a}"));
        let diffs: Vec<(f64, f64)> = qs
            .iter()
            .zip(&dy)
            .zip(&rating)
            .filter_map(|((q, d), r)| Some((q.as_ref()? - d.as_ref()?, r.unwrap_or(f64::NAN))))
            .collect();
        if diffs.is_empty() {
            continue;
        }
        let abs = sorted(diffs.iter().map(|d| d.0.abs()));
        let share = sorted(diffs.iter().map(|d| (d.0 / d.1).abs()));
        let signed = sorted(diffs.iter().map(|d| d.0));
        out.insert(
            (*a).to_string(),
            json!({
                "unit": if is_swing(k) { "N m" } else { "N" },
                "cases": diffs.len(),
                "median_difference": quantile(&signed, 0.5),
                "max_abs_difference": abs.last(),
                "max_abs_share_of_rating": share.last(),
            }),
        );
    }
    Value::Object(out)
}
