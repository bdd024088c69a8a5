//! Loading scenario files: TOML into `sim::scenario::Scenario`, with errors that name the file,
//! line and column, the field, and (for an unknown field) the closest known one.

use std::path::Path;

use crate::error::{Error, Result, ResultExt};
use sim::scenario::Scenario;

/// The default scenario, shipped in `scenarios/default.toml` and compiled in.
pub const DEFAULT_SCENARIO: &str = include_str!("../../scenarios/default.toml");

/// Levenshtein distance, for "did you mean".
fn distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != *cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

/// "unknown field `x`, expected one of `a`, `b`" -> a suggestion of the closest expected name.
fn suggestion(message: &str) -> Option<String> {
    let unknown = message.split("unknown field `").nth(1)?.split('`').next()?;
    let expected = message.split("expected").nth(1)?;
    let names: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
    let best = names.iter().min_by_key(|n| distance(unknown, n))?;
    (distance(unknown, best) <= best.len().max(3) / 2 + 1)
        .then(|| format!("did you mean `{best}`?"))
}

/// Parse scenario text and check every number's range; `origin` names it in errors, which give
/// the line of the field (when the file sets it) and the allowed range.
pub fn parse(text: &str, origin: &str) -> Result<Scenario> {
    let mut scenario: Scenario = parse_toml(text, origin)?;
    // The solver's defaults follow the arms' formulation; filled in here, so that a report's
    // scenario shows what ran.
    let compliant = scenario.pins.compliant;
    let s = &mut scenario.simulation;
    s.substeps = Some(s.substeps(compliant));
    s.transient_substeps = Some(s.transient_substeps(compliant));
    s.pgs_iterations = Some(s.pgs_iterations());
    if let Some(e) = scenario.out_of_range() {
        let at = line_of(text, &e.field).map_or_else(String::new, |line| format!(":{line}"));
        return Err(Error::bad_input(format!("{origin}{at}: {e}")));
    }
    for (index, fault) in scenario.faults.iter().enumerate() {
        if let Err(e) = fault.check(index) {
            let at = line_of(text, &e.field).map_or_else(String::new, |line| format!(":{line}"));
            return Err(Error::bad_input(format!("{origin}{at}: {e}")));
        }
    }
    Ok(scenario)
}

/// The JSON schema of scenario files, with every number's range (`minimum`, `maximum`) from
/// `sim::scenario::ranges`, for editors.
pub fn schema() -> serde_json::Value {
    let mut schema = serde_json::to_value(schemars::schema_for!(Scenario)).unwrap_or_default();
    for r in sim::scenario::RANGES {
        let Some((section, key)) = r.field.split_once('.') else {
            continue;
        };
        let section_schema = &schema["properties"][section];
        // A section (`$ref`, or `allOf` with a default), or an array of entries (`[[fault]]`).
        let reference = if section_schema["$ref"].is_string() {
            &section_schema["$ref"]
        } else if section_schema["items"]["$ref"].is_string() {
            &section_schema["items"]["$ref"]
        } else {
            &section_schema["allOf"][0]["$ref"]
        };
        let Some(def) = reference
            .as_str()
            .and_then(|d| d.rsplit('/').next())
            .map(str::to_string)
        else {
            continue;
        };
        let property = &mut schema["$defs"][def.as_str()]["properties"][key];
        let target = if property["items"].is_object() {
            &mut property["items"]
        } else {
            property
        };
        if let Some(object) = target.as_object_mut() {
            object.insert("minimum".into(), r.min.into());
            object.insert("maximum".into(), r.max.into());
        }
    }
    schema
}

/// The line (1-based) where `section.key` (or `section.key[k]`) is set in TOML `text`: the key
/// under its `[section]` header, or as a dotted key at the top.
pub fn line_of(text: &str, field: &str) -> Option<usize> {
    if let Some((table, rest)) = field.split_once('[')
        && let Some((index, key)) = rest.split_once("].")
        && let Ok(index) = index.parse::<usize>()
    {
        return line_in_entry(text, table, index, key.split('[').next()?);
    }
    let field = field.split('[').next()?;
    let (section, key) = field.split_once('.')?;
    let mut current = String::new();
    for (k, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if let Some(header) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            current = header.trim().to_string();
            continue;
        }
        let Some((lhs, _)) = line.split_once('=') else {
            continue;
        };
        let lhs = lhs.trim();
        if (current == section && lhs == key) || (current.is_empty() && lhs == field) {
            return Some(k + 1);
        }
    }
    None
}

/// The line (1-based) of `key` in the `index`-th `[[table]]` entry of TOML `text`, or of the
/// entry's header when the key is not set there.
fn line_in_entry(text: &str, table: &str, index: usize, key: &str) -> Option<usize> {
    let header = format!("[[{table}]]");
    let mut seen = 0;
    let mut start = None;
    for (k, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with('[') {
            if start.is_some() {
                break;
            }
            if line == header {
                if seen == index {
                    start = Some(k + 1);
                }
                seen += 1;
            }
            continue;
        }
        if start.is_some()
            && let Some((lhs, _)) = line.split_once('=')
            && lhs.trim() == key
        {
            return Some(k + 1);
        }
    }
    start
}

/// Parse any TOML file of this tool (scenario or sweep); errors give `origin:line:column`, the
/// problem and, for an unknown field, the closest known one.
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, origin: &str) -> Result<T> {
    toml::from_str::<T>(text).map_err(|e| {
        let (line, column) = e
            .span()
            .map(|span| {
                let before = &text[..span.start.min(text.len())];
                let line = before.matches('\n').count() + 1;
                let column = before.len() - before.rfind('\n').map_or(0, |k| k + 1) + 1;
                (line, column)
            })
            .unwrap_or((0, 0));
        let message = e.message().to_string();
        let hint = suggestion(&message)
            .map(|s| format!(" ({s})"))
            .unwrap_or_default();
        Error::bad_input(format!("{origin}:{line}:{column}: {message}{hint}"))
    })
}

/// A file named in a scenario (`robot.urdf`, `femur.mesh`, `plan.template_mesh`): relative to
/// the scenario's folder, or to the working directory for the built-in default.
pub fn resolve(scenario_dir: Option<&Path>, file: &str) -> std::path::PathBuf {
    scenario_dir.map_or_else(|| Path::new(file).to_path_buf(), |d| d.join(file))
}

/// Load a scenario file, or the built-in default when `path` is `None`.
pub fn load(path: Option<&Path>) -> Result<(Scenario, String)> {
    match path {
        None => Ok((
            parse(DEFAULT_SCENARIO, "scenarios/default.toml (built in)")?,
            "default".into(),
        )),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .bad_input(format!("cannot read scenario {}", p.display()))?;
            let name = p
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("scenario")
                .to_string();
            Ok((parse(&text, &p.display().to_string())?, name))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_out_of_range_number_is_refused_with_its_line_and_range() {
        let text = "description = \"x\"\n\n[plan]\nmax_speed_mm_per_s = 5\nsample_rate_hz = 1e7\n";
        let Err(e) = parse(text, "s.toml") else {
            panic!("a rate of 1e7 Hz was accepted");
        };
        assert_eq!(e.kind, crate::ErrorKind::BadInput);
        assert!(
            e.message
                .starts_with("s.toml:5: plan.sample_rate_hz = 10000000: allowed is 10 to 1000"),
            "{}",
            e.message
        );
    }

    #[test]
    fn lines_are_found_under_headers_and_as_dotted_keys() {
        let text = "simulation.hold_s = 2\n[carm]\nview_angles_deg = [-45, 45]\n";
        assert_eq!(line_of(text, "simulation.hold_s"), Some(1));
        assert_eq!(line_of(text, "carm.view_angles_deg[1]"), Some(3));
        assert_eq!(line_of(text, "carm.blur_px"), None);
        let text = "[[fault]]\nkind = \"muscle_spasm\"\n[[fault]]\nkind = \"power_loss\"\nat_s = 3\n[safety]\nat_s = 1\n";
        assert_eq!(line_of(text, "fault[1].at_s"), Some(5));
        assert_eq!(line_of(text, "fault[1].brakes"), Some(3));
        assert_eq!(line_of(text, "fault[0].kind"), Some(2));
        assert_eq!(line_of(text, "fault[2].kind"), None);
    }
}
