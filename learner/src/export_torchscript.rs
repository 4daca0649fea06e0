//! `thermoloco export --format torchscript`: a policy of any stage as a TorchScript module traced
//! through tch (`policy.pt`, what unitree_rl_gym's deploy scripts load with `torch.jit.load`), with
//! the ONNX export's `policy.json` and `check.json` beside it.
//!
//! A nominal or MTP module is `forward(history [N, H]) -> actions [N, 12]`, the training networks'
//! own forward pass traced once on a zero history; actions are the raw means, as in the ONNX export
//! (a TorchScript method returns one value, so the velocity estimate is the ONNX export's only). A
//! residual module is `forward(history, residual_observation [N, 73]) -> clip(nominal) +
//! clip(residual)`, the frozen nominal's latent filling eq. 5's latent block, as the ONNX graph.

use anyhow::{bail, Context};
use tch::nn::Module;
use tch::{CModule, Device, Kind, Tensor};
use thermoloco_actor::acting::{FROZEN_PREFIX, NET_PREFIX};
use thermoloco_envs::layout::LATENT_SIZE;
use thermoloco_train::networks::{NetworkSizes, NominalNetworks, ResidualNetworks, ResidualSizes};
use thermoloco_train::weights::initialise_networks;

/// The residual module: the frozen nominal (its `frozen.` tensors) and the residual actor.
fn residual_module(source: &thermoloco_core::checkpoint::Checkpoint) -> anyhow::Result<CModule> {
    let trained = &source.meta.config;
    let layout = trained.env.layout();
    let shape = thermoloco_core::trained::policy_shape(trained, &layout, true);
    let history_size = shape.history_size as i64;
    let sizes = NetworkSizes {
        policy: shape,
        critic_input: 1,
        critic_hidden: vec![1],
        target_input: layout.frame_size,
        prototypes: trained.him.prototypes,
    };
    let mut frozen = NominalNetworks::new(sizes, 1.0, Device::Cpu);
    let frozen_tensors = source
        .tensors
        .iter()
        .filter_map(|(name, tensor)| {
            name.strip_prefix(FROZEN_PREFIX).map(|short| (format!("{NET_PREFIX}{short}"), tensor.clone()))
        })
        .collect();
    initialise_networks(&frozen, &frozen_tensors)?;
    if !source.tensors.contains_key(&format!("{NET_PREFIX}residual.0.weight")) {
        bail!("the checkpoint has no residual actor (`{NET_PREFIX}residual.*`)");
    }
    let residual_sizes = ResidualSizes {
        input: layout.actor_size,
        actor_hidden: trained.residual.actor_hidden.clone(),
        critic_input: layout.critic_size,
        critic_hidden: trained.networks.critic_hidden.clone(),
    };
    let mut residual = ResidualNetworks::new(residual_sizes, 1.0, Device::Cpu);
    initialise_networks(&residual, &source.tensors)?;
    frozen.vs.freeze();
    residual.vs.freeze();
    let (offset, _) = layout.actor_block("latent").context("the residual layout has a latent block")?;
    let (offset, tail) = (offset as i64, (layout.actor_size - offset - LATENT_SIZE) as i64);
    let clip = f64::from(trained.env.control.clip_actions);
    let mut forward = |inputs: &[Tensor]| {
        let (history, observation) = (&inputs[0], &inputs[1]);
        let nominal = frozen.action_mean(history);
        let latent = frozen.encode(history).1;
        let filled = Tensor::cat(
            &[observation.narrow(1, 0, offset), latent, observation.narrow(1, offset + LATENT_SIZE as i64, tail)],
            1,
        );
        vec![nominal.clamp(-clip, clip) + residual.actor.forward(&filled).clamp(-clip, clip)]
    };
    let examples = [
        Tensor::zeros([1, history_size], (Kind::Float, Device::Cpu)),
        Tensor::zeros([1, layout.actor_size as i64], (Kind::Float, Device::Cpu)),
    ];
    Ok(tch::no_grad(|| CModule::create_by_tracing("ThermolocoResidualPolicy", "forward", &examples, &mut forward))?)
}

/// Writes `policy.pt` and `policy.json` of the checkpoint `source` (any stage) into `out`.
pub fn export(source: &thermoloco_core::checkpoint::Checkpoint, out: &std::path::Path) -> anyhow::Result<()> {
    let trained = &source.meta.config;
    if trained.env.stage == thermoloco_envs::Stage::Residual {
        let module = residual_module(source).context("cannot trace the residual policy")?;
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
        module.save(out.join("policy.pt")).context("cannot write policy.pt")?;
        return crate::export_onnx::write_metadata(
            source,
            out,
            "TorchScript: forward(history, residual_observation) -> actions",
        );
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
    crate::export_onnx::write_metadata(source, out, "TorchScript: forward(history) -> actions")
}
