//! Sweep files: a base scenario plus axes (lists, ranges, distributions), and the cases they
//! expand to. Grid axes form a Cartesian product; random axes are drawn (seeded) `samples` times
//! per grid point. Case parameters are fixed here, before anything runs, so that a sweep is the
//! same whatever the thread count or sharding.

use std::path::{Path, PathBuf};

use crate::error::{Context, Error, Result, ResultExt};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use serde_json::Value;
use sim::scenario::Scenario;

/// Which model computes a case's forces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Fidelity {
    /// The plan's poses through IK, muscles and statics (fast).
    QuasiStatic,
    /// The full physics twin.
    Dynamic,
    /// Both, side by side.
    #[default]
    Both,
}

impl Fidelity {
    /// Whether the quasi-static model runs.
    pub fn quasi_static(self) -> bool {
        matches!(self, Fidelity::QuasiStatic | Fidelity::Both)
    }
    /// Whether the twin runs.
    pub fn dynamic(self) -> bool {
        matches!(self, Fidelity::Dynamic | Fidelity::Both)
    }
}

/// Where the planner's fragment poses come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum EstimateFrom {
    /// The true poses (no imaging; the fastest).
    #[default]
    Truth,
    /// Synthetic X-rays, detection and triangulation, as `robossis run` does.
    Imaging,
}

/// `[random]`: seeded draws of the axes that have a distribution.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomSection {
    /// Draws per grid point (at least 1).
    pub samples: usize,
    /// Seed of the draws (default 1).
    #[serde(default = "one")]
    pub seed: u64,
}

fn one() -> u64 {
    1
}

/// A distribution of a random axis.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Distribution {
    /// Uniform on [min, max].
    Uniform {
        /// Lower end.
        min: f64,
        /// Upper end.
        max: f64,
    },
    /// Normal with mean and standard deviation.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (> 0).
        sd: f64,
    },
}

/// One `[[axis]]`: a scenario field and the values it takes. Exactly one of `values`,
/// `range` (with `count`) or `distribution`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSpec {
    /// Dotted path of a scenario field, with `[k]` for an array element:
    /// `muscles.tone_scale`, `fracture.translation_mm[1]`.
    pub field: String,
    /// An explicit list (numbers, or strings such as URDF files).
    pub values: Option<Vec<Value>>,
    /// Evenly spaced from the first to the second, ends included (needs `count`).
    pub range: Option<[f64; 2]>,
    /// Number of points of `range` (at least 2).
    pub count: Option<usize>,
    /// Random draws (needs a `[random]` section).
    pub distribution: Option<Distribution>,
}

/// A sweep file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// What the sweep asks (free text).
    #[serde(default)]
    pub description: String,
    /// Base scenario, relative to the sweep file (default: the built-in default scenario).
    pub base: Option<String>,
    /// `"quasi_static"`, `"dynamic"` or `"both"` (default).
    #[serde(default)]
    pub fidelity: Fidelity,
    /// `"truth"` (default) or `"imaging"`.
    #[serde(default)]
    pub estimate_from: EstimateFrom,
    /// Random sampling, if any axis has a distribution.
    pub random: Option<RandomSection>,
    /// The axes.
    #[serde(default, rename = "axis")]
    pub axes: Vec<AxisSpec>,
}

/// One step of a field path.
#[derive(Debug, Clone, PartialEq)]
enum Segment {
    Key(String),
    Index(usize),
}

/// A scenario field as a path into its JSON form.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldPath {
    /// As written.
    pub text: String,
    segments: Vec<Segment>,
}

impl FieldPath {
    fn parse(text: &str) -> Result<Self, String> {
        let mut segments = Vec::new();
        for part in text.split('.') {
            let (key, rest) = part.split_once('[').unwrap_or((part, ""));
            if key.is_empty() {
                return Err(format!("empty name in \"{text}\""));
            }
            segments.push(Segment::Key(key.to_string()));
            if !rest.is_empty() {
                let index = rest
                    .strip_suffix(']')
                    .and_then(|k| k.parse::<usize>().ok())
                    .ok_or_else(|| format!("bad index in \"{text}\": write it as name[k]"))?;
                segments.push(Segment::Index(index));
            }
        }
        Ok(Self {
            text: text.to_string(),
            segments,
        })
    }

    /// The value at this path in `root`, or why there is none.
    fn get_mut<'a>(&self, root: &'a mut Value) -> Result<&'a mut Value, String> {
        let mut node = root;
        let mut walked = String::new();
        for segment in &self.segments {
            node = match segment {
                Segment::Key(key) => {
                    let Value::Object(map) = node else {
                        return Err(format!("\"{walked}\" has no fields"));
                    };
                    let known: Vec<String> = map.keys().cloned().collect();
                    map.get_mut(key).ok_or_else(|| {
                        let place = if walked.is_empty() {
                            "a scenario".to_string()
                        } else {
                            format!("[{walked}]")
                        };
                        format!(
                            "no field \"{key}\" in {place}; it has: {}",
                            known.join(", ")
                        )
                    })?
                }
                Segment::Index(k) => {
                    let Value::Array(items) = node else {
                        return Err(format!("\"{walked}\" is not a list"));
                    };
                    let len = items.len();
                    items.get_mut(*k).ok_or_else(|| {
                        format!("\"{walked}\" has {len} elements (index 0 to {})", len - 1)
                    })?
                }
            };
            if let Segment::Key(key) = segment {
                if !walked.is_empty() {
                    walked.push('.');
                }
                walked.push_str(key);
            }
        }
        Ok(node)
    }
}

/// The values one axis takes.
#[derive(Debug, Clone, PartialEq)]
enum Values {
    Grid(Vec<Value>),
    Random(Distribution),
}

/// A loaded, validated sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file.
    pub path: PathBuf,
    /// As parsed.
    pub file: SweepFile,
    /// The base scenario.
    pub base: Scenario,
    /// The base scenario's folder (relative paths inside it resolve there).
    pub base_dir: Option<PathBuf>,
    /// The swept fields, in file order.
    pub fields: Vec<FieldPath>,
    values: Vec<Values>,
    /// The sweep file's text (for the fingerprint).
    text: String,
    /// The files the cases read: the base's, and any swept file name (for the fingerprint).
    files: Vec<PathBuf>,
}

impl Sweep {
    /// The sweep file's text, as read when the sweep was loaded.
    pub fn text(&self) -> &str {
        &self.text
    }
}

/// One case: its number and one value per axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    /// 0-based, in sweep order.
    pub index: usize,
    /// One per axis.
    pub values: Vec<Value>,
}

/// Largest number of cases a sweep may expand to.
pub const MAX_CASES: usize = 1_000_000;

impl Sweep {
    /// Read and validate a sweep file: its base scenario loads and every axis names a field of
    /// it with values of the right kind.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .bad_input(format!("cannot read sweep file {}", path.display()))?;
        let origin = path.display().to_string();
        let file: SweepFile = crate::pipeline::scenario_file::parse_toml(&text, &origin)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let (base, base_dir) = match &file.base {
            None => (crate::pipeline::scenario_file::load(None)?.0, None),
            Some(b) => {
                let p = dir.join(b);
                let (s, _) = crate::pipeline::scenario_file::load(Some(&p))
                    .with_context(|| format!("{origin}: base = \"{b}\""))?;
                (s, p.parent().map(Path::to_path_buf))
            }
        };
        let mut base_json = serde_json::to_value(&base).environment("cannot serialize the base")?;
        let mut fields = Vec::new();
        let mut values = Vec::new();
        for (k, axis) in file.axes.iter().enumerate() {
            let at = |problem: String| {
                Error::bad_input(format!(
                    "{origin}: axis {} ({}): {problem}",
                    k + 1,
                    axis.field
                ))
            };
            let field = FieldPath::parse(&axis.field).map_err(at)?;
            if fields.iter().any(|f: &FieldPath| f.text == field.text) {
                return Err(at("the field is swept twice".into()));
            }
            let v = match (&axis.values, axis.range, axis.count, &axis.distribution) {
                (Some(list), None, None, None) if !list.is_empty() => Values::Grid(list.clone()),
                (None, Some([a, b]), Some(n), None) if n >= 2 && a.is_finite() && b.is_finite() => {
                    Values::Grid(
                        (0..n)
                            .map(|i| Value::from(a + (b - a) * i as f64 / (n - 1) as f64))
                            .collect(),
                    )
                }
                (None, None, None, Some(d)) => {
                    let ok = match *d {
                        Distribution::Uniform { min, max } => {
                            min.is_finite() && max.is_finite() && min <= max
                        }
                        Distribution::Normal { mean, sd } => {
                            mean.is_finite() && sd.is_finite() && sd > 0.0
                        }
                    };
                    if !ok {
                        return Err(at(
                            "the distribution needs finite numbers, min <= max, sd > 0".into(),
                        ));
                    }
                    Values::Random(d.clone())
                }
                _ => {
                    return Err(at("give exactly one of: values = [..] (not empty), range = [from, to] with count >= 2, or distribution = { kind = \"uniform\", min, max } / { kind = \"normal\", mean, sd }".into()));
                }
            };
            // Every value must fit the field: set it into the base and read the scenario back.
            let samples: Vec<Value> = match &v {
                Values::Grid(list) => list.clone(),
                Values::Random(_) => vec![Value::from(0.0)],
            };
            for value in &samples {
                let slot = field.get_mut(&mut base_json).map_err(at)?;
                let kind_ok = matches!(
                    (&*slot, value),
                    (Value::Number(_), Value::Number(_))
                        | (Value::String(_), Value::String(_))
                        | (Value::Bool(_), Value::Bool(_))
                        | (Value::Null, Value::String(_) | Value::Number(_))
                );
                if !kind_ok {
                    return Err(at(format!(
                        "value {value} does not fit: the field holds {}",
                        slot
                    )));
                }
            }
            fields.push(field);
            values.push(v);
        }
        // The files the cases read: the base's, and any swept file name.
        let mut files = super::fingerprint::scenario_files(&base, base_dir.as_deref());
        for (field, v) in fields.iter().zip(&values) {
            if let Values::Grid(list) = v
                && super::fingerprint::FILE_FIELDS.contains(&field.text.as_str())
            {
                let names = list.iter().filter_map(Value::as_str);
                files.extend(
                    names.map(|n| crate::pipeline::scenario_file::resolve(base_dir.as_deref(), n)),
                );
            }
        }
        let random_axes = values.iter().any(|v| matches!(v, Values::Random(_)));
        match (&file.random, random_axes) {
            (None, true) => {
                return Err(Error::bad_input(format!(
                    "{origin}: an axis has a distribution but there is no [random] section with samples"
                )));
            }
            (Some(_), false) => {
                return Err(Error::bad_input(format!(
                    "{origin}: [random] is given but no axis has a distribution"
                )));
            }
            (Some(r), true) if r.samples == 0 => {
                return Err(Error::bad_input(format!(
                    "{origin}: random.samples = 0: must be at least 1"
                )));
            }
            _ => {}
        }
        let sweep = Self {
            path: path.to_path_buf(),
            file,
            base,
            base_dir,
            fields,
            values,
            text,
            files,
        };
        let n = sweep.case_count();
        if n > MAX_CASES {
            return Err(Error::bad_input(format!(
                "{origin}: the sweep expands to {n} cases; at most {MAX_CASES} are allowed"
            )));
        }
        Ok(sweep)
    }

    /// What must agree for shards to be joined: the sweep file, the resolved base, the files it
    /// reads, the binary (each read now).
    pub fn fingerprint(&self) -> super::fingerprint::Fingerprint {
        let base =
            serde_json::to_value(&self.base).map_or_else(|_| String::new(), |v| v.to_string());
        super::fingerprint::Fingerprint::new(&self.text, &base, &self.files)
    }

    /// Number of cases.
    pub fn case_count(&self) -> usize {
        let grid: usize = self
            .values
            .iter()
            .map(|v| match v {
                Values::Grid(list) => list.len(),
                Values::Random(_) => 1,
            })
            .fold(1usize, usize::saturating_mul);
        grid.saturating_mul(self.file.random.as_ref().map_or(1, |r| r.samples))
    }

    /// Every case, in order: grid points (last axis fastest), each with its random draws.
    pub fn cases(&self) -> Vec<Case> {
        let samples = self.file.random.as_ref().map_or(1, |r| r.samples);
        let seed = self.file.random.as_ref().map_or(1, |r| r.seed);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sizes: Vec<usize> = self
            .values
            .iter()
            .map(|v| match v {
                Values::Grid(list) => list.len(),
                Values::Random(_) => 1,
            })
            .collect();
        let grid_points: usize = sizes.iter().product();
        let mut cases = Vec::with_capacity(grid_points * samples);
        for point in 0..grid_points {
            let mut rest = point;
            let mut grid_index = vec![0; sizes.len()];
            for (slot, size) in grid_index.iter_mut().zip(&sizes).rev() {
                *slot = rest % size;
                rest /= size;
            }
            for _ in 0..samples {
                let values = self
                    .values
                    .iter()
                    .zip(&grid_index)
                    .map(|(v, &i)| match v {
                        Values::Grid(list) => list[i].clone(),
                        Values::Random(d) => Value::from(draw(d, &mut rng)),
                    })
                    .collect();
                cases.push(Case {
                    index: cases.len(),
                    values,
                });
            }
        }
        cases
    }

    /// The scenario of one case.
    pub fn scenario(&self, case: &Case) -> Result<Scenario, String> {
        let mut json = serde_json::to_value(&self.base).map_err(|e| e.to_string())?;
        for (field, value) in self.fields.iter().zip(&case.values) {
            *field.get_mut(&mut json)? = value.clone();
        }
        serde_json::from_value(json).map_err(|e| format!("scenario with the case's values: {e}"))
    }
}

/// One draw, rounded to 9 significant digits so that the CSV holds exactly the value used.
fn draw(d: &Distribution, rng: &mut ChaCha8Rng) -> f64 {
    let x = match *d {
        Distribution::Uniform { min, max } => min + (max - min) * rng.random::<f64>(),
        Distribution::Normal { mean, sd } => rand_distr::Normal::new(mean, sd)
            .map_or(mean, |normal| {
                rand_distr::Distribution::sample(&normal, rng)
            }),
    };
    format!("{x:.9e}").parse().unwrap_or(x)
}

/// `K/N` of `--shard`, 1 <= K <= N.
pub fn parse_shard(text: &str) -> Result<(usize, usize), String> {
    let bad = || format!("--shard {text}: write K/N with 1 <= K <= N (for example 3/8)");
    let (k, n) = text.split_once('/').ok_or_else(bad)?;
    let (k, n) = (
        k.trim().parse::<usize>().map_err(|_| bad())?,
        n.trim().parse::<usize>().map_err(|_| bad())?,
    );
    if k == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_paths_reach_nested_fields_and_array_elements() {
        let mut json = serde_json::to_value(Scenario::default()).unwrap_or_default();
        let p = FieldPath::parse("fracture.translation_mm[1]").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.get_mut(&mut json).ok().cloned(), Some(Value::from(28.0)));
        let bad = FieldPath::parse("fracture.translation_mm[2]").unwrap_or_else(|e| panic!("{e}"));
        assert!(
            bad.get_mut(&mut json)
                .is_err_and(|e| e.contains("2 elements"))
        );
        let unknown = FieldPath::parse("muscles.tone").unwrap_or_else(|e| panic!("{e}"));
        assert!(
            unknown
                .get_mut(&mut json)
                .is_err_and(|e| e.contains("tone_scale"))
        );
    }

    #[test]
    fn shards_parse_one_based() {
        assert_eq!(parse_shard("1/4"), Ok((1, 4)));
        assert!(parse_shard("0/4").is_err());
        assert!(parse_shard("5/4").is_err());
        assert!(parse_shard("x").is_err());
    }
}
