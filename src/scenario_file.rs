//! Loading scenario files: TOML into `sim::scenario::Scenario`, with errors that name the file,
//! line and column, the field, and (for an unknown field) the closest known one.

use std::path::Path;

use anyhow::{Context, anyhow};
use sim::scenario::Scenario;

/// The default scenario, shipped in `scenarios/default.toml` and compiled in.
pub const DEFAULT_SCENARIO: &str = include_str!("../scenarios/default.toml");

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

/// Parse scenario text; `origin` names it in errors.
pub fn parse(text: &str, origin: &str) -> anyhow::Result<Scenario> {
    parse_toml(text, origin)
}

/// Parse any TOML file of this tool (scenario or sweep); errors give `origin:line:column`, the
/// problem and, for an unknown field, the closest known one.
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, origin: &str) -> anyhow::Result<T> {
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
        anyhow!("{origin}:{line}:{column}: {message}{hint}")
    })
}

/// Load a scenario file, or the built-in default when `path` is `None`.
pub fn load(path: Option<&Path>) -> anyhow::Result<(Scenario, String)> {
    match path {
        None => Ok((
            parse(DEFAULT_SCENARIO, "scenarios/default.toml (built in)")?,
            "default".into(),
        )),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read scenario {}", p.display()))?;
            let name = p
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("scenario")
                .to_string();
            Ok((parse(&text, &p.display().to_string())?, name))
        }
    }
}
