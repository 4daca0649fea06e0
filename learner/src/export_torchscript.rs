//! `thermoloco export --format torchscript`: a nominal or MTP policy as a TorchScript module traced
//! through tch (`policy.pt`, what unitree_rl_gym's deploy scripts load with `torch.jit.load`), with
//! the ONNX export's `policy.json` and `check.json` beside it.
//!
//! The module's `forward(history [N, H]) -> actions [N, 12]` is the training networks' own forward
//! pass, traced once on a zero history; actions are the raw means, as in the ONNX export (a
//! TorchScript method returns one value, so the velocity estimate is the ONNX export's only).

use anyhow::{bail, Context};
use tch::{CModule, Device, Kind, Tensor};
use thermoloco_train::networks::NominalNetworks;

/// Writes `policy.pt` and `policy.json` of the nominal or MTP checkpoint `source` into `out`.
pub fn export(source: &thermoloco_core::checkpoint::Checkpoint, out: &std::path::Path) -> anyhow::Result<()> {
    let trained = &source.meta.config;
    if trained.env.stage == thermoloco_envs::Stage::Residual {
        bail!("a residual policy exports as ONNX (`--format onnx`), not as TorchScript");
    }
    let layout = trained.env.layout();
    let sizes = thermoloco_train::runner::network_sizes(trained, &layout);
    let mut networks = NominalNetworks::new(sizes.clone(), trained.ppo.initial_std, Device::Cpu);
    thermoloco_train::weights::initialise_networks(&networks, &source.tensors)?;
    // Traced weights become the module's constants, which must not require grad.
    networks.vs.freeze();
    let example = Tensor::zeros([1, sizes.policy.history_size as i64], (Kind::Float, Device::Cpu));
    let mut forward = |inputs: &[Tensor]| vec![networks.action_mean(&inputs[0])];
    let module = tch::no_grad(|| CModule::create_by_tracing("ThermolocoPolicy", "forward", &[example], &mut forward))
        .context("cannot trace the policy")?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    module.save(out.join("policy.pt")).context("cannot write policy.pt")?;
    let mut meta = crate::export_onnx::metadata(trained, &sizes.policy);
    meta["format"] = "thermoloco-policy-1 (TorchScript: forward(history) -> actions)".into();
    meta["outputs"] = serde_json::json!({"actions": meta["outputs"]["actions"].clone()});
    meta["iteration"] = source.meta.iteration.into();
    meta["samples"] = source.meta.samples.into();
    meta["weights_sha256"] = source.meta.weights_sha256.clone().into();
    std::fs::write(out.join("policy.json"), serde_json::to_vec_pretty(&meta)?).context("cannot write policy.json")?;
    Ok(())
}
