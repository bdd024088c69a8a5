//! The case table (`cases.csv`): one row per case with its parameters and results, written
//! from case results and read back for merging; the summary (`summary.json`) is computed from
//! the table alone, so that a merged sweep and a single run give the same summary.

use std::path::Path;

use crate::error::{Error, Result, ResultExt};
use robot_model::ACTUATOR_COUNT;
use serde_json::Value;

use super::case::{CaseResult, FinalFrom, StepPeaks};

/// Actuator column stems, with units: swing N·m, extend N.
pub const ACTUATORS: [&str; ACTUATOR_COUNT] = [
    "a1_swing_n_m",
    "a1_extend_n",
    "a2_swing_n_m",
    "a2_extend_n",
    "a3_swing_n_m",
    "a3_extend_n",
];

/// The plan's steps, then the twin's hold.
pub const STEPS: [&str; 6] = [
    "distract",
    "angulate",
    "translate",
    "rotate",
    "approach",
    "hold",
];

/// The two fidelities' column prefixes and names.
pub const FIDELITIES: [(&str, &str); 2] = [("qs", "quasi_static"), ("dyn", "dynamic")];

/// Whether an actuator column is a swing (torque) one.
pub fn is_swing(actuator: usize) -> bool {
    robot_model::ActuatorId::at(actuator)
        .is_some_and(|id| id.kind == robot_model::ActuatorKind::Swing)
}

/// A table of strings with named columns.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    /// Column names.
    pub header: Vec<String>,
    /// Rows, each as long as the header.
    pub rows: Vec<Vec<String>>,
}

fn header(fields: &[String]) -> Vec<String> {
    let mut h = vec!["case".to_string()];
    h.extend(fields.iter().cloned());
    h.extend(["passed", "reason"].map(String::from));
    h.extend(ACTUATORS.iter().map(|a| format!("rating_{a}")));
    for (prefix, _) in FIDELITIES {
        h.extend(ACTUATORS.iter().map(|a| format!("{prefix}_peak_{a}")));
        h.extend(ACTUATORS.iter().map(|a| format!("{prefix}_peak_step_{a}")));
        h.push(format!("{prefix}_muscle_peak_n"));
        let steps = if prefix == "qs" {
            &STEPS[..5]
        } else {
            &STEPS[..]
        };
        for step in steps {
            h.extend(ACTUATORS.iter().map(|a| format!("{prefix}_{step}_{a}")));
        }
    }
    h.extend(
        [
            "final_from",
            "final_translation_mm",
            "final_angulation_deg",
            "final_rotation_deg",
            "final_length_mm",
            "imaging_proximal_axis_deg",
            "imaging_proximal_point_mm",
            "imaging_distal_axis_deg",
            "imaging_distal_point_mm",
            "poses",
            "simulated_s",
            "check_corrections",
            "check_exposures",
            "check_confirmed",
            "before_checks_translation_mm",
            "before_checks_angulation_deg",
            "before_checks_rotation_deg",
        ]
        .map(String::from),
    );
    h
}

fn number(x: f64) -> String {
    // Shortest text that reads back to the same f64: deterministic and lossless.
    format!("{x}")
}

fn peaks_cells(p: Option<&StepPeaks>, steps: usize, out: &mut Vec<String>) {
    let blank = |n: usize, out: &mut Vec<String>| out.extend(std::iter::repeat_n(String::new(), n));
    let Some(p) = p else {
        blank(2 * ACTUATOR_COUNT + 1 + steps * ACTUATOR_COUNT, out);
        return;
    };
    let mut overall = [(0.0f64, 0usize); ACTUATOR_COUNT];
    for (step, efforts) in p.efforts.iter().enumerate() {
        for (o, &e) in overall.iter_mut().zip(efforts) {
            if e > o.0 {
                *o = (e, step);
            }
        }
    }
    out.extend(overall.iter().map(|o| number(o.0)));
    out.extend(
        overall
            .iter()
            .map(|o| STEPS.get(o.1).copied().unwrap_or("?").to_string()),
    );
    out.push(number(p.muscle_n.iter().copied().fold(0.0, f64::max)));
    for step in 0..steps {
        match p.efforts.get(step) {
            Some(e) => out.extend(e.iter().map(|&x| number(x))),
            None => blank(ACTUATOR_COUNT, out),
        }
    }
}

impl Table {
    /// The table of `results` for a sweep over `fields`.
    pub fn of(fields: &[String], results: &[CaseResult]) -> Self {
        let mut rows = Vec::with_capacity(results.len());
        for r in results {
            let mut row = vec![r.case.index.to_string()];
            row.extend(r.case.values.iter().map(|v| match v {
                Value::String(s) => s.clone(),
                other => other.to_string(),
            }));
            row.push(r.passed.to_string());
            row.push(r.reason.clone());
            match r.ratings {
                Some(ratings) => row.extend(ratings.iter().map(|&x| number(x))),
                None => row.extend(std::iter::repeat_n(String::new(), ACTUATOR_COUNT)),
            }
            peaks_cells(r.quasi_static.as_ref(), 5, &mut row);
            peaks_cells(r.dynamic.as_ref(), 6, &mut row);
            match r.final_error {
                Some((e, from)) => {
                    row.push(match from {
                        FinalFrom::Twin => "twin".into(),
                        FinalFrom::Plan => "plan".into(),
                        FinalFrom::Checked => "checked".into(),
                    });
                    row.extend(
                        [
                            e.translation_m * 1e3,
                            e.angulation_rad.to_degrees(),
                            e.rotation_rad.to_degrees(),
                            e.length_m * 1e3,
                        ]
                        .map(number),
                    );
                }
                None => row.extend(std::iter::repeat_n(String::new(), 5)),
            }
            match r.imaging {
                Some(i) => row.extend(i.map(number)),
                None => row.extend(std::iter::repeat_n(String::new(), 4)),
            }
            row.push(r.poses.to_string());
            row.push(number(r.simulated_s));
            match r.checks {
                Some(c) => {
                    row.push(c.corrections.to_string());
                    row.push(c.exposures.to_string());
                    row.push(c.confirmed.to_string());
                    row.extend(
                        [
                            c.before.translation_m * 1e3,
                            c.before.angulation_rad.to_degrees(),
                            c.before.rotation_rad.to_degrees(),
                        ]
                        .map(number),
                    );
                }
                None => row.extend(std::iter::repeat_n(String::new(), 6)),
            }
            rows.push(row);
        }
        Self {
            header: header(fields),
            rows,
        }
    }

    /// The swept fields: the columns between `case` and `passed`.
    pub fn fields(&self) -> &[String] {
        let end = self.header.iter().position(|h| h == "passed").unwrap_or(1);
        &self.header[1.min(end)..end]
    }

    /// Index of a column.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// A column as numbers (`None` where blank or not a number).
    pub fn numbers(&self, name: &str) -> Vec<Option<f64>> {
        match self.column(name) {
            None => vec![None; self.rows.len()],
            Some(k) => self
                .rows
                .iter()
                .map(|r| r.get(k).and_then(|c| c.parse::<f64>().ok()))
                .collect(),
        }
    }

    /// The numbers of a column, blanks left out.
    pub fn values(&self, name: &str) -> std::iter::Flatten<std::vec::IntoIter<Option<f64>>> {
        self.numbers(name).into_iter().flatten()
    }

    /// A column as text.
    pub fn texts(&self, name: &str) -> Vec<&str> {
        match self.column(name) {
            None => vec![""; self.rows.len()],
            Some(k) => self
                .rows
                .iter()
                .map(|r| r.get(k).map_or("", String::as_str))
                .collect(),
        }
    }

    /// CSV bytes.
    pub fn to_csv(&self) -> Result<Vec<u8>> {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(&self.header)
            .environment("cannot write CSV")?;
        for row in &self.rows {
            w.write_record(row).environment("cannot write CSV")?;
        }
        w.into_inner()
            .map_err(|e| Error::environment(format!("cannot write CSV: {e}")))
    }

    /// Read `cases.csv`.
    pub fn read(path: &Path) -> Result<Self> {
        let mut r =
            csv::Reader::from_path(path).bad_input(format!("cannot read {}", path.display()))?;
        let header: Vec<String> = r
            .headers()
            .bad_input(format!("{}: no header", path.display()))?
            .iter()
            .map(String::from)
            .collect();
        if header.first().map(String::as_str) != Some("case") || !header.contains(&"passed".into())
        {
            return Err(Error::bad_input(format!(
                "{}: not a sweep's cases.csv (the header must start with `case` and have `passed`)",
                path.display()
            )));
        }
        let mut rows = Vec::new();
        for (k, record) in r.records().enumerate() {
            let record = record.bad_input(format!("{}: row {}", path.display(), k + 2))?;
            rows.push(record.iter().map(String::from).collect());
        }
        Ok(Self { header, rows })
    }
}

/// Linear-interpolation quantile of sorted values (q in [0, 1]).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let at = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (at - lo as f64)
}

pub(super) fn sorted(values: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v
}
