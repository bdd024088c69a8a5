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

/// The cause of a case's failure, for counting: its reason without the view it names and cut
/// before its figures (`refused by consequence` keeps the component it names).
pub fn cause_of(reason: &str) -> String {
    let mut r = reason.trim();
    // "view 2: ..." names where, not what.
    if let Some(rest) = r.strip_prefix("view ")
        && let Some((number, after)) = rest.split_once(": ")
        && number.chars().all(|c| c.is_ascii_digit())
    {
        r = after;
    }
    if let Some(rest) = r.strip_prefix("refused by consequence: ") {
        let component = rest
            .split_once("bound of its ")
            .and_then(|(_, after)| after.split_whitespace().next())
            .unwrap_or("unbounded");
        return format!("refused by consequence ({component})");
    }
    if r.starts_with("safety stop") {
        return "safety stop".into();
    }
    r.split(':').next().unwrap_or(r).trim().to_string()
}

/// How many failed cases each cause has, most first (ties by name).
fn by_cause(reasons: &[&str]) -> Value {
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    for r in reasons.iter().filter(|r| !r.is_empty()) {
        *counts.entry(cause_of(r)).or_default() += 1;
    }
    let mut list: Vec<(String, usize)> = counts.into_iter().collect();
    list.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    Value::Array(
        list.into_iter()
            .map(|(cause, cases)| json!({ "cause": cause, "cases": cases }))
            .collect(),
    )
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
        "failures_by_cause": by_cause(&table.texts("reason")),
        "fidelities": fidelities,
        "headline": headline,
        "quasi_static_vs_dynamic": compare(table),
        "final_error": accuracy::summary(table),
        "check_shots": check_shots(table),
    })
}

/// Over the cases that took check shots: how many, how many confirmed, and the corrections
/// and exposures they took (median and largest).
fn check_shots(table: &Table) -> Value {
    let corrections = sorted(table.numbers("check_corrections").into_iter().flatten());
    if corrections.is_empty() {
        return Value::Null;
    }
    let exposures = sorted(table.numbers("check_exposures").into_iter().flatten());
    let confirmed = table
        .texts("check_confirmed")
        .iter()
        .filter(|t| **t == "true")
        .count();
    json!({
        "cases": corrections.len(),
        "confirmed": confirmed,
        "corrections": stats(&corrections),
        "exposures": stats(&exposures),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failures_are_counted_by_their_cause_not_their_figures() {
        let reasons = [
            "view 2: the distal fragment's fracture end was not found: the bone is one shape",
            "view 1: the distal fragment's fracture end was not found: the bone is one shape",
            "refused by consequence: the views do not fix the alignment within the tolerance: \
             the 95 % bound of its angulation from the images' uncertainty is 1.20 deg",
            "refused by consequence: the views do not bound the alignment, so nothing says it",
            "plan refused: step translate, t = 22.99 s: the fragments interpenetrate by 0.129 mm",
            "safety stop at 5.750 s: tracking_error of arm2_extend over its limit",
            "",
        ];
        assert_eq!(
            by_cause(&reasons),
            json!([
                { "cause": "the distal fragment's fracture end was not found", "cases": 2 },
                { "cause": "plan refused", "cases": 1 },
                { "cause": "refused by consequence (angulation)", "cases": 1 },
                { "cause": "refused by consequence (unbounded)", "cases": 1 },
                { "cause": "safety stop", "cases": 1 },
            ])
        );
    }
}
