//! tch networks: the asymmetric actor-critic and the HIM estimator (HIMLoco's sizes: encoder
//! history -> 128 -> 64 -> 3 + 16, actor and critic 512 -> 256 -> 128, ELU; 32 prototypes).

use std::collections::BTreeMap;

use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};
use thermoloco_actor::{NamedTensors, PolicyShape, Tensor as PlainTensor};
use thermoloco_envs::layout::{ESTIMATE_SIZE, LATENT_SIZE, NUM_JOINTS};

/// An MLP with ELU between layers and a linear output; parameters named `{path}.{k}.weight|bias`.
#[derive(Debug)]
pub struct Mlp {
    layers: Vec<nn::Linear>,
}

impl Mlp {
    /// Layers of sizes `sizes` (input first) under `path`, initialised as torch's `nn.Linear`
    /// (weights and biases U(-1/sqrt(fan_in), 1/sqrt(fan_in)), i.e. kaiming_uniform with a = sqrt(5)),
    /// which rsl_rl relies on; tch's default (ReLU-gain Kaiming) is sqrt(6) times wider.
    pub fn new(path: nn::Path, sizes: &[usize]) -> Self {
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(index, pair)| {
                let bound = 1.0 / (pair[0] as f64).sqrt();
                let init = nn::Init::Uniform { lo: -bound, up: bound };
                let config = nn::LinearConfig { ws_init: init, bs_init: Some(init), bias: true };
                nn::linear(&path / index, pair[0] as i64, pair[1] as i64, config)
            })
            .collect();
        Self { layers }
    }

    /// The output layer (the residual policy starts it at zero).
    pub fn last_layer(&self) -> &nn::Linear {
        &self.layers[self.layers.len() - 1]
    }
}

impl Module for Mlp {
    fn forward(&self, input: &Tensor) -> Tensor {
        let mut current = input.shallow_clone();
        for (index, layer) in self.layers.iter().enumerate() {
            current = layer.forward(&current);
            if index + 1 < self.layers.len() {
                current = current.elu();
            }
        }
        current
    }
}

/// Sizes of every network of the nominal architecture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NetworkSizes {
    /// Actor and encoder sizes, shared with the pure-Rust forward pass.
    pub policy: PolicyShape,
    /// Critic input size.
    pub critic_input: usize,
    /// Critic hidden sizes.
    pub critic_hidden: Vec<usize>,
    /// Target encoder input (next privileged frame: frame without commands + base lin vel).
    pub target_input: usize,
    /// Number of prototypes (32).
    pub prototypes: usize,
}

/// The nominal stage's trainable networks.
pub struct NominalNetworks {
    /// All parameters.
    pub vs: nn::VarStore,
    /// Actor MLP.
    pub actor: Mlp,
    /// Critic MLP.
    pub critic: Mlp,
    /// State-independent action std, shape [12].
    pub std: Tensor,
    /// HIM encoder MLP (history -> v_hat 3 + latent 16).
    pub encoder: Mlp,
    /// HIM target encoder (next privileged frame -> latent 16).
    pub target: Mlp,
    /// Prototypes, shape [32, 16].
    pub prototypes: Tensor,
    /// The sizes.
    pub sizes: NetworkSizes,
}

/// Names of the parameters the PPO optimiser owns (the estimator's are the rest).
pub fn is_policy_parameter(name: &str) -> bool {
    name.starts_with("actor.") || name.starts_with("critic.") || name == "std"
}

impl NominalNetworks {
    /// Builds freshly initialised networks (torch's default Linear init) with std `initial_std`.
    pub fn new(sizes: NetworkSizes, initial_std: f64, device: Device) -> Self {
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let actor = Mlp::new(&root / "actor", &sizes.policy.actor_sizes());
        let mut critic_sizes = vec![sizes.critic_input];
        critic_sizes.extend(&sizes.critic_hidden);
        critic_sizes.push(1);
        let critic = Mlp::new(&root / "critic", &critic_sizes);
        let std = root.var("std", &[NUM_JOINTS as i64], nn::Init::Const(initial_std));
        let encoder = Mlp::new(&root / "encoder", &sizes.policy.encoder_sizes());
        let mut target_sizes = vec![sizes.target_input];
        target_sizes.extend(&sizes.policy.encoder_hidden);
        target_sizes.push(LATENT_SIZE);
        let target = Mlp::new(&root / "target", &target_sizes);
        let prototypes = root.var(
            "prototypes",
            &[sizes.prototypes as i64, LATENT_SIZE as i64],
            nn::Init::Randn { mean: 0.0, stdev: 1.0 },
        );
        Self { vs, actor, critic, std, encoder, target, prototypes, sizes }
    }

    /// Encoder outputs on histories [B, H]: (v_hat [B, 3], normalised latent [B, 16]).
    pub fn encode(&self, histories: &Tensor) -> (Tensor, Tensor) {
        let output = self.encoder.forward(histories);
        let velocity = output.narrow(1, 0, ESTIMATE_SIZE as i64);
        let latent = normalise(&output.narrow(1, ESTIMATE_SIZE as i64, LATENT_SIZE as i64));
        (velocity, latent)
    }

    /// Action means on histories [B, H] (newest frame first); the estimate enters detached (without
    /// an estimator the actor sees the newest frame only).
    pub fn action_mean(&self, histories: &Tensor) -> Tensor {
        let frame = histories.narrow(1, 0, self.sizes.policy.frame_size as i64);
        if !self.sizes.policy.estimator {
            return self.actor.forward(&frame);
        }
        let (velocity, latent) = self.encode(histories);
        let input = Tensor::cat(&[frame, velocity.detach(), latent.detach()], 1);
        self.actor.forward(&input)
    }

    /// Critic values [B] on critic observations [B, C].
    pub fn value(&self, critic: &Tensor) -> Tensor {
        self.critic.forward(critic).squeeze_dim(1)
    }

    /// What actors need: encoder, actor and std as plain tensors.
    pub fn policy_tensors(&self) -> NamedTensors {
        let mut tensors = BTreeMap::new();
        for (name, tensor) in self.vs.variables() {
            let encoder = name.starts_with("encoder.") && self.sizes.policy.estimator;
            if name.starts_with("actor.") || encoder || name == "std" {
                tensors.insert(name, to_plain(&tensor));
            }
        }
        tensors
    }
}

/// torch.nn.functional.normalize along dim 1.
pub fn normalise(tensor: &Tensor) -> Tensor {
    let norm = tensor.norm_scalaropt_dim(2.0, [1i64].as_slice(), true).clamp_min(1e-12);
    tensor / norm
}

/// A tch tensor as a plain row-major f32 tensor.
pub fn to_plain(tensor: &Tensor) -> PlainTensor {
    let shape: Vec<usize> = tensor.size().iter().map(|value| *value as usize).collect();
    let flat = tensor.detach().to_kind(Kind::Float).to_device(Device::Cpu).contiguous().view([-1]);
    let values = Vec::<f32>::try_from(&flat).expect("a float tensor converts to Vec<f32>");
    PlainTensor { shape, values }
}

/// Sizes of the residual stage's networks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ResidualSizes {
    /// Residual observation size (73).
    pub input: usize,
    /// Residual actor hidden sizes.
    pub actor_hidden: Vec<usize>,
    /// Critic input size (266).
    pub critic_input: usize,
    /// Critic hidden sizes.
    pub critic_hidden: Vec<usize>,
}

/// Stage 2's trainable networks: residual actor, its critic and std (the nominal is frozen apart).
pub struct ResidualNetworks {
    /// All parameters.
    pub vs: nn::VarStore,
    /// Residual actor (output layer starts at zero: training starts from the nominal behaviour).
    pub actor: Mlp,
    /// Critic.
    pub critic: Mlp,
    /// Residual action std, shape [12].
    pub std: Tensor,
    /// Sizes.
    pub sizes: ResidualSizes,
}

impl ResidualNetworks {
    /// Fresh residual networks with a zero output layer and std `initial_std`.
    pub fn new(sizes: ResidualSizes, initial_std: f64, device: Device) -> Self {
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let mut actor_sizes = vec![sizes.input];
        actor_sizes.extend(&sizes.actor_hidden);
        actor_sizes.push(NUM_JOINTS);
        let actor = Mlp::new(&root / "residual", &actor_sizes);
        tch::no_grad(|| {
            let last = actor.last_layer();
            let _ = last.ws.shallow_clone().zero_();
            if let Some(bias) = &last.bs {
                let _ = bias.shallow_clone().zero_();
            }
        });
        let mut critic_sizes = vec![sizes.critic_input];
        critic_sizes.extend(&sizes.critic_hidden);
        critic_sizes.push(1);
        let critic = Mlp::new(&root / "residual_critic", &critic_sizes);
        let std = root.var("residual_std", &[NUM_JOINTS as i64], nn::Init::Const(initial_std));
        Self { vs, actor, critic, std, sizes }
    }

    /// Residual tensors actors need (actor and std).
    pub fn policy_tensors(&self) -> NamedTensors {
        self.vs
            .variables()
            .into_iter()
            .filter(|(name, _)| thermoloco_actor::acting::is_residual_acting_variable(name))
            .map(|(name, tensor)| (name, to_plain(&tensor)))
            .collect()
    }
}

/// What PPO needs of a set of networks.
pub trait ActorCritic {
    /// Action means [B, 12] from actor inputs [B, input].
    fn action_mean(&self, inputs: &Tensor) -> Tensor;
    /// Values [B] from critic inputs [B, C].
    fn value(&self, critic: &Tensor) -> Tensor;
    /// The action std parameter [12].
    fn std(&self) -> &Tensor;
    /// Every trainable variable by name.
    fn variables(&self) -> std::collections::HashMap<String, Tensor>;
    /// Whether a variable belongs to the PPO optimiser (the rest is the estimator's).
    fn is_policy_parameter(&self, name: &str) -> bool;
    /// The HIM estimator's networks, if these networks train one.
    fn estimator(&self) -> Option<&NominalNetworks>;
}

impl ActorCritic for NominalNetworks {
    fn action_mean(&self, inputs: &Tensor) -> Tensor {
        NominalNetworks::action_mean(self, inputs)
    }
    fn value(&self, critic: &Tensor) -> Tensor {
        NominalNetworks::value(self, critic)
    }
    fn std(&self) -> &Tensor {
        &self.std
    }
    fn variables(&self) -> std::collections::HashMap<String, Tensor> {
        self.vs.variables()
    }
    fn is_policy_parameter(&self, name: &str) -> bool {
        is_policy_parameter(name)
    }
    fn estimator(&self) -> Option<&NominalNetworks> {
        self.sizes.policy.estimator.then_some(self)
    }
}

impl ActorCritic for ResidualNetworks {
    fn action_mean(&self, inputs: &Tensor) -> Tensor {
        self.actor.forward(inputs)
    }
    fn value(&self, critic: &Tensor) -> Tensor {
        self.critic.forward(critic).squeeze_dim(1)
    }
    fn std(&self) -> &Tensor {
        &self.std
    }
    fn variables(&self) -> std::collections::HashMap<String, Tensor> {
        self.vs.variables()
    }
    fn is_policy_parameter(&self, _name: &str) -> bool {
        true
    }
    fn estimator(&self) -> Option<&NominalNetworks> {
        None
    }
}
