//! The nominal policy as actors run it: HIM encoder and actor MLP from broadcast weights.
//!
//! Tensor names: `encoder.{k}.weight|bias` (history -> 128 -> 64 -> 3 + 16), `actor.{k}.weight|bias`
//! (frame + v_hat + latent -> 512 -> 256 -> 128 -> 12) and `std` [12], as the learner names them.

use crate::error::Result;
use crate::mlp::{fetch, Mlp, NamedTensors};
use thermoloco_envs::layout::{ESTIMATE_SIZE, LATENT_SIZE, NUM_JOINTS};

/// Sizes of the nominal networks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PolicyShape {
    /// Frame size (45, or 57 for MTP).
    pub frame_size: usize,
    /// Encoder input size (6 frames).
    pub history_size: usize,
    /// Encoder hidden sizes (HIMLoco: [128, 64]).
    pub encoder_hidden: Vec<usize>,
    /// Actor hidden sizes ([512, 256, 128]).
    pub actor_hidden: Vec<usize>,
    /// Whether the actor's input carries the encoder's estimate and latent (false: the frame only,
    /// legged_gym's flat recipe, and there is no encoder).
    pub estimator: bool,
}

impl PolicyShape {
    /// Encoder layer sizes, input to output.
    pub fn encoder_sizes(&self) -> Vec<usize> {
        let mut sizes = vec![self.history_size];
        sizes.extend(&self.encoder_hidden);
        sizes.push(ESTIMATE_SIZE + LATENT_SIZE);
        sizes
    }

    /// Actor input size: frame, plus estimate and latent with the estimator.
    pub fn actor_input_size(&self) -> usize {
        if self.estimator {
            self.frame_size + ESTIMATE_SIZE + LATENT_SIZE
        } else {
            self.frame_size
        }
    }

    /// Actor layer sizes, input to output.
    pub fn actor_sizes(&self) -> Vec<usize> {
        let mut sizes = vec![self.actor_input_size()];
        sizes.extend(&self.actor_hidden);
        sizes.push(NUM_JOINTS);
        sizes
    }
}

/// The nominal policy's forward pass.
#[derive(Debug, Clone)]
pub struct NominalPolicy {
    /// Network sizes.
    pub shape: PolicyShape,
    encoder: Option<Mlp>,
    actor: Mlp,
    /// Action standard deviation, shape [12].
    pub std: Vec<f32>,
}

/// Encoder outputs and actor means for a batch.
#[derive(Debug, Clone)]
pub struct PolicyOutput {
    /// Velocity estimates, shape [N, 3] (empty without an estimator).
    pub velocity: Vec<f32>,
    /// L2-normalised latents, shape [N, 16] (empty without an estimator).
    pub latent: Vec<f32>,
    /// Action means, shape [N, 12].
    pub mean: Vec<f32>,
}

impl NominalPolicy {
    /// Builds the policy from named tensors, checking every shape.
    pub fn from_tensors(shape: PolicyShape, tensors: &NamedTensors) -> Result<Self> {
        let encoder = match shape.estimator {
            true => Some(Mlp::from_tensors(tensors, "encoder", &shape.encoder_sizes())?),
            false => None,
        };
        let actor = Mlp::from_tensors(tensors, "actor", &shape.actor_sizes())?;
        let std = fetch(tensors, "std", &[NUM_JOINTS])?;
        Ok(Self { shape, encoder, actor, std })
    }

    /// Encoder on histories [N, history]: velocity [N, 3] and normalised latent [N, 16] (both empty
    /// without an estimator).
    pub fn encode(&self, histories: &[f32], batch: usize) -> (Vec<f32>, Vec<f32>) {
        let Some(encoder) = &self.encoder else {
            return (Vec::new(), Vec::new());
        };
        let raw = encoder.forward(histories, batch);
        let width = ESTIMATE_SIZE + LATENT_SIZE;
        let mut velocity = Vec::with_capacity(batch * ESTIMATE_SIZE);
        let mut latent = Vec::with_capacity(batch * LATENT_SIZE);
        for row in raw.chunks_exact(width) {
            velocity.extend_from_slice(&row[..ESTIMATE_SIZE]);
            let z = &row[ESTIMATE_SIZE..];
            // torch.nn.functional.normalize: x / max(||x||, 1e-12)
            let norm = z.iter().map(|value| value * value).sum::<f32>().sqrt().max(1e-12);
            latent.extend(z.iter().map(|value| value / norm));
        }
        (velocity, latent)
    }

    /// Full forward pass: histories [N, history] (newest frame first) -> means [N, 12].
    pub fn forward(&self, histories: &[f32], batch: usize) -> PolicyOutput {
        let (velocity, latent) = self.encode(histories, batch);
        let frame = self.shape.frame_size;
        let history = self.shape.history_size;
        let mut input = Vec::with_capacity(batch * self.shape.actor_input_size());
        for index in 0..batch {
            input.extend_from_slice(&histories[index * history..index * history + frame]);
            if self.shape.estimator {
                input.extend_from_slice(&velocity[index * ESTIMATE_SIZE..(index + 1) * ESTIMATE_SIZE]);
                input.extend_from_slice(&latent[index * LATENT_SIZE..(index + 1) * LATENT_SIZE]);
            }
        }
        let mean = self.actor.forward(&input, batch);
        PolicyOutput { velocity, latent, mean }
    }
}

/// Log-density of `action` under a diagonal Gaussian (mean, std), summed over dimensions.
pub fn gaussian_log_prob(action: &[f32], mean: &[f32], std: &[f32]) -> f32 {
    let half_log_two_pi = 0.5 * (2.0 * std::f32::consts::PI).ln();
    action
        .iter()
        .zip(mean)
        .zip(std)
        .map(|((a, m), s)| -((a - m) * (a - m)) / (2.0 * s * s) - s.ln() - half_log_two_pi)
        .sum()
}

/// Stage 2: the frozen nominal policy acting with its mean, plus the residual policy on eq. 5's
/// observation (whose latent block the frozen encoder fills). Tensor names: `residual.{k}.weight|bias`
/// (73 -> hidden -> 12) and `residual_std` [12].
#[derive(Debug, Clone)]
pub struct ResidualPolicy {
    /// The frozen nominal policy.
    pub nominal: NominalPolicy,
    actor: Mlp,
    /// Residual action std, shape [12].
    pub std: Vec<f32>,
    /// Offset of the latent block in the residual observation (45).
    pub latent_offset: usize,
}

/// Outputs of the residual forward pass for a batch.
#[derive(Debug, Clone)]
pub struct ResidualOutput {
    /// Nominal actions (the frozen policy's means), shape [N, 12].
    pub nominal: Vec<f32>,
    /// The frozen encoder's latent z of the histories, shape [N, 16].
    pub latent: Vec<f32>,
    /// Residual observations with the latent filled in, shape [N, 73].
    pub inputs: Vec<f32>,
    /// Residual action means, shape [N, 12].
    pub mean: Vec<f32>,
}

impl ResidualPolicy {
    /// Builds the residual policy on top of `nominal` from named tensors.
    pub fn from_tensors(
        nominal: NominalPolicy,
        input_size: usize,
        latent_offset: usize,
        hidden: &[usize],
        tensors: &NamedTensors,
    ) -> Result<Self> {
        let mut sizes = vec![input_size];
        sizes.extend(hidden);
        sizes.push(NUM_JOINTS);
        let actor = Mlp::from_tensors(tensors, "residual", &sizes)?;
        let std = fetch(tensors, "residual_std", &[NUM_JOINTS])?;
        Ok(Self { nominal, actor, std, latent_offset })
    }

    /// Fills the latent block of `observations` [N, 73] (in place) from `latent` [N, 16].
    pub fn fill_latent(&self, observations: &mut [f32], latent: &[f32], width: usize) {
        for (row, z) in observations.chunks_exact_mut(width).zip(latent.chunks_exact(LATENT_SIZE)) {
            row[self.latent_offset..self.latent_offset + LATENT_SIZE].copy_from_slice(z);
        }
    }

    /// Nominal means from the histories, then the residual means on the completed observations.
    pub fn forward(&self, histories: &[f32], observations: &[f32], batch: usize) -> ResidualOutput {
        let nominal = self.nominal.forward(histories, batch);
        let width = self.actor.inputs();
        let mut inputs = observations.to_vec();
        self.fill_latent(&mut inputs, &nominal.latent, width);
        let mean = self.actor.forward(&inputs, batch);
        ResidualOutput { nominal: nominal.mean, latent: nominal.latent, inputs, mean }
    }
}
