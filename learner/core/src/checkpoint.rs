//! Checkpoints: every weight and optimiser moment in one safetensors file, plus `meta.json` (config,
//! stage, iteration, curriculum, learning rate, optimiser step counts, SHA-256 of the weights), written
//! atomically (temporary folder, fsync, rename). The last K are kept; a truncated or corrupted one is
//! reported by path and the previous good one is used.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, TensorView};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use thermoloco_actor::acting;
use thermoloco_actor::Tensor as PlainTensor;
use thermoloco_envs::Stage;

use crate::config::TrainConfig;
use crate::curriculum::CurriculumState;
use crate::error::{CoreError, Result};
use crate::value_targets::ValueTargetStatistics;

/// Everything but the tensors.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CheckpointMeta {
    /// Format version (1).
    pub format: u32,
    /// Stage name.
    pub stage: String,
    /// Iterations completed.
    pub iteration: usize,
    /// Samples collected so far.
    pub samples: u64,
    /// Wall time spent training so far, s.
    pub wall_time_s: f64,
    /// The run's configuration.
    pub config: TrainConfig,
    /// Curricula state.
    pub curriculum: CurriculumState,
    /// PPO learning rate.
    pub learning_rate: f64,
    /// Policy Adam steps.
    pub policy_adam_steps: i64,
    /// Estimator Adam steps.
    pub estimator_adam_steps: i64,
    /// Running statistics of the value targets (stages whose critic learns normalised targets only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value_targets: Option<ValueTargetStatistics>,
    /// SHA-256 of `weights.safetensors`, hex.
    pub weights_sha256: String,
}

/// A loaded checkpoint.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// Its folder.
    pub path: PathBuf,
    /// Metadata.
    pub meta: CheckpointMeta,
    /// Named tensors (network parameters and optimiser moments).
    pub tensors: BTreeMap<String, PlainTensor>,
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> CoreError + '_ {
    move |source| CoreError::Io { path: path.to_path_buf(), source }
}

fn bad(path: &Path, reason: impl Into<String>) -> CoreError {
    CoreError::Checkpoint { path: path.to_path_buf(), reason: reason.into() }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|byte| format!("{byte:02x}")).collect()
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut file = fs::File::create(path).map_err(io_error(path))?;
    file.write_all(bytes).map_err(io_error(path))?;
    file.sync_all().map_err(io_error(path))
}

/// Serialises named tensors to safetensors bytes.
pub fn to_safetensors(tensors: &BTreeMap<String, PlainTensor>) -> Result<Vec<u8>> {
    let raw: Vec<(String, Vec<u8>, Vec<usize>)> = tensors
        .iter()
        .map(|(name, tensor)| {
            (name.clone(), tensor.values.iter().flat_map(|value| value.to_le_bytes()).collect(), tensor.shape.clone())
        })
        .collect();
    let views: Vec<(String, TensorView)> = raw
        .iter()
        .map(|(name, bytes, shape)| {
            (name.clone(), TensorView::new(Dtype::F32, shape.clone(), bytes).expect("consistent view"))
        })
        .collect();
    safetensors::serialize(views, &None).map_err(|error| bad(Path::new("<memory>"), error.to_string()))
}

/// Parses safetensors bytes into named f32 tensors.
pub fn from_safetensors(bytes: &[u8], path: &Path) -> Result<BTreeMap<String, PlainTensor>> {
    let parsed = safetensors::SafeTensors::deserialize(bytes)
        .map_err(|error| bad(path, format!("unreadable safetensors: {error}")))?;
    let mut tensors = BTreeMap::new();
    for (name, view) in parsed.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(bad(path, format!("tensor `{name}` is {:?}, expected F32", view.dtype())));
        }
        let values = view
            .data()
            .chunks_exact(4)
            .map(|chunk| f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]))
            .collect();
        tensors.insert(name, PlainTensor { shape: view.shape().to_vec(), values });
    }
    Ok(tensors)
}

/// The checkpoints folder of a run.
pub fn folder(run_dir: &Path) -> PathBuf {
    run_dir.join("checkpoints")
}

/// Writes a checkpoint atomically and prunes to the newest `keep`.
pub fn save(
    run_dir: &Path,
    mut meta: CheckpointMeta,
    tensors: &BTreeMap<String, PlainTensor>,
    keep: usize,
) -> Result<PathBuf> {
    let root = folder(run_dir);
    fs::create_dir_all(&root).map_err(io_error(&root))?;
    let name = format!("iter_{:07}", meta.iteration);
    let staging = root.join(format!(".tmp-{name}"));
    let final_path = root.join(&name);
    if staging.exists() {
        fs::remove_dir_all(&staging).map_err(io_error(&staging))?;
    }
    fs::create_dir_all(&staging).map_err(io_error(&staging))?;
    let weights = to_safetensors(tensors)?;
    meta.weights_sha256 = hex(&Sha256::digest(&weights));
    write_synced(&staging.join("weights.safetensors"), &weights)?;
    let text = serde_json::to_vec_pretty(&meta).map_err(|error| bad(&staging, error.to_string()))?;
    write_synced(&staging.join("meta.json"), &text)?;
    if final_path.exists() {
        fs::remove_dir_all(&final_path).map_err(io_error(&final_path))?;
    }
    fs::rename(&staging, &final_path).map_err(io_error(&final_path))?;
    fs::File::open(&root).and_then(|directory| directory.sync_all()).map_err(io_error(&root))?;
    prune(&root, keep)?;
    Ok(final_path)
}

/// Checkpoint folders under `folder`, oldest first.
pub fn list(root: &Path) -> Vec<PathBuf> {
    let mut paths: Vec<PathBuf> = fs::read_dir(root)
        .map(|entries| {
            entries
                .filter_map(|entry| entry.ok().map(|entry| entry.path()))
                .filter(|path| {
                    path.file_name().and_then(|name| name.to_str()).is_some_and(|name| name.starts_with("iter_"))
                })
                .collect()
        })
        .unwrap_or_default();
    paths.sort();
    paths
}

fn prune(root: &Path, keep: usize) -> Result<()> {
    let paths = list(root);
    for path in paths.iter().take(paths.len().saturating_sub(keep)) {
        fs::remove_dir_all(path).map_err(io_error(path))?;
    }
    Ok(())
}

/// Loads and verifies one checkpoint folder.
pub fn load(path: &Path) -> Result<Checkpoint> {
    let meta_path = path.join("meta.json");
    let meta_bytes = fs::read(&meta_path).map_err(io_error(&meta_path))?;
    let weights_path = path.join("weights.safetensors");
    let weights = fs::read(&weights_path).map_err(io_error(&weights_path))?;
    from_parts(path, &meta_bytes, &weights)
}

/// Parses and verifies a checkpoint from the bytes of its `meta.json` and `weights.safetensors`
/// (`path` names it in errors).
pub fn from_parts(path: &Path, meta_bytes: &[u8], weights: &[u8]) -> Result<Checkpoint> {
    let meta_path = path.join("meta.json");
    let meta: CheckpointMeta =
        serde_json::from_slice(meta_bytes).map_err(|error| bad(&meta_path, format!("bad metadata: {error}")))?;
    if let Some(statistics) = &meta.value_targets {
        statistics.validate().map_err(|reason| bad(&meta_path, format!("bad `value_targets`: {reason}")))?;
    }
    let weights_path = path.join("weights.safetensors");
    let digest = hex(&Sha256::digest(weights));
    if digest != meta.weights_sha256 {
        return Err(bad(
            &weights_path,
            format!("checksum mismatch (truncated or corrupted): {digest} != {}", meta.weights_sha256),
        ));
    }
    let tensors = from_safetensors(weights, &weights_path)?;
    Ok(Checkpoint { path: path.to_path_buf(), meta, tensors })
}

/// Writes the acting part of a checkpoint of any stage to `out` as a checkpoint folder that `load`
/// reads: what is shipped as a policy. A nominal or MTP checkpoint keeps its actor, encoder and std; a
/// residual one its frozen nominal and the residual actor and std. Critics, estimator training heads
/// and optimiser moments are dropped.
pub fn export_policy(source: &Checkpoint, out: &Path) -> Result<PathBuf> {
    let stage = source.meta.config.env.stage;
    let tensors: BTreeMap<String, PlainTensor> = source
        .tensors
        .iter()
        .filter(|(name, _)| acting::is_acting_tensor(stage, name))
        .map(|(name, tensor)| (name.clone(), tensor.clone()))
        .collect();
    let actor_prefix = match stage {
        Stage::Residual => "net.residual.",
        Stage::Nominal | Stage::Mtp => "net.actor.",
    };
    if !tensors.keys().any(|name| name.starts_with(actor_prefix)) {
        return Err(bad(&source.path, format!("no {actor_prefix} tensors: not a {} checkpoint", stage.name())));
    }
    fs::create_dir_all(out).map_err(io_error(out))?;
    let weights = to_safetensors(&tensors)?;
    let mut meta = source.meta.clone();
    meta.weights_sha256 = hex(&Sha256::digest(&weights));
    write_synced(&out.join("weights.safetensors"), &weights)?;
    let text = serde_json::to_vec_pretty(&meta).map_err(|error| bad(out, error.to_string()))?;
    write_synced(&out.join("meta.json"), &text)?;
    Ok(out.to_path_buf())
}

/// The newest good checkpoint of a run (bad ones are reported with their path and skipped).
pub fn latest(run_dir: &Path) -> Option<Checkpoint> {
    for path in list(&folder(run_dir)).into_iter().rev() {
        match load(&path) {
            Ok(checkpoint) => return Some(checkpoint),
            Err(error) => tracing::warn!(path = %path.display(), %error, "skipping unusable checkpoint"),
        }
    }
    None
}
