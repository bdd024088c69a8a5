//! The fingerprint of a sweep: what must be the same for two shards' cases to belong to one
//! sweep (the sweep file, the resolved base scenario, the files it reads, the binary).

use std::path::Path;

use serde::{Deserialize, Serialize};

/// FNV-1a of bytes: a stable digest that tells runs apart (not a security measure). Written here
/// because the fingerprint needs only equality of files between shards, and a cryptographic
/// crate for that would be one more dependency for no gain.
fn digest(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Each part is a digest; a merge compares them part by part and names the ones that differ.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fingerprint {
    /// The sweep file's text.
    pub sweep_file: String,
    /// The base scenario as resolved (every default filled in), as JSON.
    pub base_scenario: String,
    /// The contents of the files the base scenario and the swept values read (URDF, meshes),
    /// or `built-in` for none; one digest over all of them, in order. Their paths are left
    /// out, so that shards run from checkouts in different folders still merge.
    pub input_files: String,
    /// The program's version and a digest of its executable.
    pub binary: String,
}

impl Fingerprint {
    /// The fingerprint of a sweep: `text` of the sweep file, `base_json` of the resolved base,
    /// `files` the paths it reads (each read now; a missing one is part of the digest as such).
    /// It reads every file and the executable, so it is made once, when a sweep writes its
    /// outputs.
    pub fn new(text: &str, base_json: &str, files: &[std::path::PathBuf]) -> Self {
        let mut all = Vec::new();
        for path in files {
            match std::fs::read(path) {
                Ok(bytes) => all.extend_from_slice(digest(&bytes).as_bytes()),
                Err(_) => all.extend_from_slice(b"(unreadable)"),
            }
        }
        let executable = std::env::current_exe()
            .ok()
            .and_then(|p| std::fs::read(p).ok())
            .map_or_else(|| "unknown".to_string(), |b| digest(&b));
        Fingerprint {
            sweep_file: digest(text.as_bytes()),
            base_scenario: digest(base_json.as_bytes()),
            input_files: if files.is_empty() {
                "built-in".into()
            } else {
                digest(&all)
            },
            binary: format!("{} {executable}", env!("CARGO_PKG_VERSION")),
        }
    }

    /// The parts that differ from `other`, named as a user would (empty when they agree).
    pub fn differences(&self, other: &Fingerprint) -> Vec<&'static str> {
        [
            (self.sweep_file != other.sweep_file, "the sweep file"),
            (
                self.base_scenario != other.base_scenario,
                "the base scenario",
            ),
            (
                self.input_files != other.input_files,
                "the URDF or mesh files",
            ),
            (self.binary != other.binary, "the robossis binary"),
        ]
        .into_iter()
        .filter_map(|(differs, name)| differs.then_some(name))
        .collect()
    }
}

/// The scenario fields that name a file.
pub const FILE_FIELDS: [&str; 3] = ["robot.urdf", "femur.mesh", "plan.template_mesh"];

/// The files a scenario reads (its [`FILE_FIELDS`]), resolved against the scenario's folder.
pub fn scenario_files(
    scenario: &sim::scenario::Scenario,
    dir: Option<&Path>,
) -> Vec<std::path::PathBuf> {
    [
        scenario.robot.urdf.as_ref(),
        scenario.femur.mesh.as_ref(),
        scenario.plan.template_mesh.as_ref(),
    ]
    .into_iter()
    .flatten()
    .map(|f| crate::pipeline::scenario_file::resolve(dir, f))
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_changed_part_is_named_and_only_it() {
        let a = Fingerprint::new("axes", "{\"tone\":1}", &[]);
        let b = Fingerprint::new("axes", "{\"tone\":2}", &[]);
        assert_eq!(a.differences(&a), Vec::<&str>::new());
        assert_eq!(a.differences(&b), vec!["the base scenario"]);
    }

    #[test]
    fn file_contents_enter_the_digest() {
        let dir = std::env::temp_dir().join(format!("fp-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_default();
        let file = dir.join("robot.urdf");
        std::fs::write(&file, "<robot a/>").unwrap_or_default();
        let a = Fingerprint::new("x", "{}", std::slice::from_ref(&file));
        std::fs::write(&file, "<robot b/>").unwrap_or_default();
        let b = Fingerprint::new("x", "{}", std::slice::from_ref(&file));
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(a.differences(&b), vec!["the URDF or mesh files"]);
    }
}
