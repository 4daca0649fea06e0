//! The policies an evaluator can evaluate: the embedded ones, every checkpoint folder under its
//! policies folder (named by its path there), and `latest`, the newest checkpoint of the run being
//! trained there. A request can name only what the catalog lists, so no client reaches a path of
//! its choosing.

use std::path::{Path, PathBuf};

use serde::Serialize;
use thermoloco_actor::ActingPolicy;
use thermoloco_core::checkpoint::{self, CheckpointMeta};
use thermoloco_core::{policies, trained_of, TrainConfig};

use crate::error::{EvalError, Result};

/// The name of the newest checkpoint of a run being trained in the policies folder.
pub const LATEST: &str = "latest";

/// Deepest folder level searched for checkpoints under the policies folder.
const MAX_DEPTH: usize = 5;

/// Most checkpoints listed.
const MAX_ENTRIES: usize = 4096;

/// One policy the evaluator can evaluate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyEntry {
    /// The name requests give.
    pub name: String,
    /// Stage (`nominal`, `residual`, `mtp`).
    pub stage: String,
    /// Iterations of training.
    pub iteration: u64,
    /// Samples of training.
    pub samples: u64,
    /// Where it comes from.
    pub provenance: String,
    /// SHA-256 of its weights as its metadata records it, hex.
    pub weights_sha256: String,
    /// Embedded in the binary.
    pub embedded: bool,
    /// Its folder (`None` for an embedded policy).
    #[serde(skip)]
    pub path: Option<PathBuf>,
}

/// The evaluator's policies.
#[derive(Debug, Clone, Default)]
pub struct Catalog {
    /// The policies folder (`None`: the embedded policies only).
    root: Option<PathBuf>,
    /// Checkpoint folders named one by one (a local client's paths), by the name they are listed under.
    folders: Vec<(String, PathBuf)>,
}

fn read_meta(folder: &Path) -> Option<CheckpointMeta> {
    let bytes = std::fs::read(folder.join("meta.json")).ok()?;
    serde_json::from_slice(&bytes).ok()
}

fn first_line(text: &str) -> String {
    text.lines().map(|line| line.trim_start_matches('#').trim()).find(|line| !line.is_empty()).unwrap_or("").to_string()
}

fn entry(
    name: String,
    meta: &CheckpointMeta,
    provenance: String,
    embedded: bool,
    path: Option<PathBuf>,
) -> PolicyEntry {
    PolicyEntry {
        name,
        stage: meta.stage.clone(),
        iteration: meta.iteration as u64,
        samples: meta.samples,
        provenance,
        weights_sha256: meta.weights_sha256.clone(),
        embedded,
        path,
    }
}

impl Catalog {
    /// A catalog of the embedded policies and the checkpoints under `root`.
    pub fn new(root: Option<PathBuf>) -> Self {
        Self { root, folders: Vec::new() }
    }

    /// Also lists the checkpoint folder `path` under `name` (for a local user's own paths; a
    /// served catalog lists only its folder).
    pub fn with_folder(mut self, name: &str, path: &Path) -> Self {
        self.folders.push((name.to_string(), path.to_path_buf()));
        self
    }

    /// Every policy, embedded ones first, then `latest` (when the folder holds a run), then the
    /// checkpoint folders in path order. Unreadable folders are left out.
    pub fn list(&self) -> Vec<PolicyEntry> {
        let mut entries = Vec::new();
        for name in policies::names() {
            if let Ok(found) = policies::load(Path::new(name)) {
                let provenance = first_line(policies::provenance(name).unwrap_or(""));
                entries.push(entry(name.to_string(), &found.meta, provenance, true, None));
            }
        }
        for (name, path) in &self.folders {
            if let Some(meta) = read_meta(path) {
                let provenance = format!("checkpoint {}", path.display());
                entries.push(entry(name.clone(), &meta, provenance, false, Some(path.clone())));
            }
        }
        let Some(root) = &self.root else { return entries };
        if let Some(newest) = checkpoint::list(&checkpoint::folder(root))
            .into_iter()
            .rev()
            .find_map(|path| read_meta(&path).map(|meta| (path, meta)))
        {
            let (path, meta) = newest;
            let provenance = format!("newest checkpoint of the run in the policies folder: {}", path.display());
            entries.push(entry(LATEST.to_string(), &meta, provenance, false, Some(path)));
        }
        let mut folders = Vec::new();
        collect_folders(root, 0, &mut folders);
        folders.sort();
        for folder in folders.into_iter().take(MAX_ENTRIES) {
            let Some(meta) = read_meta(&folder) else { continue };
            let relative = folder.strip_prefix(root).unwrap_or(&folder);
            let name =
                relative.components().map(|part| part.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/");
            let provenance = std::fs::read_to_string(folder.join("PROVENANCE.md"))
                .map(|text| first_line(&text))
                .unwrap_or_else(|_| format!("checkpoint {name} in the policies folder"));
            entries.push(entry(name, &meta, provenance, false, Some(folder)));
        }
        entries
    }

    /// The policy named `name` and the config it was trained under, its weights verified:
    /// [`EvalError::NotFound`] for a name the catalog does not list, a checkpoint error (checksum,
    /// format) for one that fails to load.
    pub fn load(&self, name: &str) -> Result<(ActingPolicy, TrainConfig, PolicyEntry)> {
        if let Some((_, path)) = self.folders.iter().find(|(listed, _)| listed == name) {
            let loaded = checkpoint::load(path)?;
            let found = entry(name.to_string(), &loaded.meta, format!("checkpoint {}", path.display()), false, None);
            let (policy, trained) = trained_of(&loaded)?;
            return Ok((policy, trained, found));
        }
        if let Some(provenance) = policies::provenance(name) {
            // A shipped name: load it once, without listing (and verifying) every policy first.
            let loaded = policies::load(Path::new(name))?;
            let found = entry(name.to_string(), &loaded.meta, first_line(provenance), true, None);
            let (policy, trained) = trained_of(&loaded)?;
            return Ok((policy, trained, found));
        }
        let Some(found) = self.list().into_iter().find(|entry| entry.name == name) else {
            return Err(EvalError::NotFound { what: "policy".to_string(), name: name.to_string() });
        };
        let Some(path) = &found.path else {
            return Err(EvalError::NotFound { what: "policy".to_string(), name: name.to_string() });
        };
        let loaded = checkpoint::load(path)?;
        let (policy, trained) = trained_of(&loaded)?;
        Ok((policy, trained, found))
    }
}

/// Folders holding a `meta.json` under `folder`, down to `MAX_DEPTH` levels; symbolic links are
/// not followed.
fn collect_folders(folder: &Path, depth: usize, found: &mut Vec<PathBuf>) {
    if depth > MAX_DEPTH || found.len() >= MAX_ENTRIES {
        return;
    }
    let Ok(entries) = std::fs::read_dir(folder) else { return };
    for entry in entries.flatten() {
        let Ok(kind) = entry.file_type() else { continue };
        if !kind.is_dir() {
            continue;
        }
        let path = entry.path();
        if path.join("meta.json").is_file() {
            found.push(path.clone());
        }
        collect_folders(&path, depth + 1, found);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_policies_are_listed_and_load() {
        let catalog = Catalog::new(None);
        let names: Vec<String> = catalog.list().into_iter().map(|entry| entry.name).collect();
        assert_eq!(names, ["default", "nlp", "ours", "mtp", "nlp-frictionless"]);
        let (_, trained, entry) = catalog.load("nlp").unwrap();
        assert_eq!(entry.stage, "nominal");
        assert!(entry.iteration > 0 && entry.embedded);
        assert_eq!(entry.weights_sha256.len(), 64);
        assert_eq!(trained.env.stage.name(), "nominal");
    }

    #[test]
    fn a_name_the_catalog_does_not_list_is_not_found_even_if_it_is_a_path() {
        let catalog = Catalog::new(None);
        for name in ["no-such-policy", "../learner/policies/nlp", "/etc"] {
            assert!(matches!(catalog.load(name), Err(EvalError::NotFound { .. })), "{name}");
        }
    }
}
