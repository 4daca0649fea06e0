//! One rollout from the actors' chunks: steps concatenated per actor, actors side by side along the
//! env axis (time-major [T, N, ...] as the in-process worker makes it), encoder histories rebuilt
//! from the per-step frames with the shared rule of `thermoloco_envs::observations::push_history`.

use thermoloco_actor::Rollout;
use thermoloco_envs::layout::NUM_JOINTS;
use thermoloco_envs::observations::push_history;
use thermoloco_envs::{ObservationLayout, Stage};

use crate::chunk::ChunkData;

/// Where an env's encoder history stands after the last accepted rollout.
#[derive(Debug, Clone, PartialEq)]
pub struct Continuation {
    /// History before the last step, newest first, [history].
    pub history: Vec<f32>,
    /// Whether the episode ended at the last step (the next history starts fresh).
    pub done: bool,
}

/// One actor's complete rollout: its chunks in step order.
#[derive(Debug, Clone)]
pub struct Part {
    /// Global env ids along the env axis.
    pub env_ids: Vec<u32>,
    /// Chunks, contiguous from step 0 to the last.
    pub chunks: Vec<ChunkData>,
}

/// The per-actor arrays of a part, all steps, [T, n, ...].
struct Joined {
    observations: Vec<f32>,
    critic: Vec<f32>,
    next_critic: Vec<f32>,
    actions: Vec<f32>,
    means: Vec<f32>,
    log_probs: Vec<f32>,
    rewards: Vec<f32>,
    dones: Vec<u8>,
    time_outs: Vec<u8>,
    last_critic: Vec<f32>,
}

fn join(part: &Part, layout: &ObservationLayout) -> Joined {
    let envs = part.env_ids.len();
    let critic_size = layout.critic_size;
    let mut joined = Joined {
        observations: Vec::new(),
        critic: Vec::new(),
        next_critic: Vec::new(),
        actions: Vec::new(),
        means: Vec::new(),
        log_probs: Vec::new(),
        rewards: Vec::new(),
        dones: Vec::new(),
        time_outs: Vec::new(),
        last_critic: Vec::new(),
    };
    let mut terminal: Vec<&[f32]> = Vec::new();
    for chunk in &part.chunks {
        joined.observations.extend_from_slice(&chunk.observations);
        joined.critic.extend_from_slice(&chunk.critic);
        joined.actions.extend_from_slice(&chunk.actions);
        joined.means.extend_from_slice(&chunk.means);
        joined.log_probs.extend_from_slice(&chunk.log_probs);
        joined.rewards.extend_from_slice(&chunk.rewards);
        joined.dones.extend_from_slice(&chunk.dones);
        joined.time_outs.extend_from_slice(&chunk.time_outs);
        terminal.extend(chunk.terminal_critic.chunks_exact(critic_size));
        if let Some(last) = &chunk.last_critic {
            joined.last_critic = last.clone();
        }
    }
    // Next critic observation: the terminal one where the episode ended, else the next step's.
    let steps = joined.dones.len() / envs;
    let mut terminal = terminal.into_iter();
    for step in 0..steps {
        for env in 0..envs {
            let index = step * envs + env;
            let next: &[f32] = if joined.dones[index] == 1 {
                terminal.next().expect("one terminal observation per done (checked at decode)")
            } else if step + 1 < steps {
                &joined.critic[(index + envs) * critic_size..(index + envs + 1) * critic_size]
            } else {
                &joined.last_critic[env * critic_size..(env + 1) * critic_size]
            };
            joined.next_critic.extend_from_slice(next);
        }
    }
    joined
}

/// Encoder histories of every step of a part, [T, n, history], from its frames; the history before
/// step 0 comes from the part (sent) or from `continuations` (rebuilt), which are then advanced.
fn rebuild_histories(
    part: &Part,
    joined: &Joined,
    layout: &ObservationLayout,
    continuations: &mut [Option<Continuation>],
) -> Vec<f32> {
    let envs = part.env_ids.len();
    let (frame, history) = (layout.frame_size, layout.history_size);
    let steps = joined.dones.len() / envs;
    let sent = part.chunks.first().and_then(|chunk| chunk.histories.clone());
    let mut current: Vec<Vec<f32>> = (0..envs)
        .map(|env| {
            let first_frame = &joined.observations[env * frame..(env + 1) * frame];
            if let Some(sent) = &sent {
                return sent[env * history..(env + 1) * history].to_vec();
            }
            let continuation = continuations[part.env_ids[env] as usize]
                .as_ref()
                .expect("parts without histories have continuations (checked at submit)");
            let mut rebuilt = continuation.history.clone();
            push_history(&mut rebuilt, first_frame, continuation.done);
            rebuilt
        })
        .collect();
    let mut histories = Vec::with_capacity(steps * envs * history);
    for step in 0..steps {
        for env in 0..envs {
            if step > 0 {
                let index = step * envs + env;
                let done_before = joined.dones[index - envs] == 1;
                push_history(&mut current[env], &joined.observations[index * frame..(index + 1) * frame], done_before);
            }
            histories.extend_from_slice(&current[env]);
        }
    }
    let last_step = steps - 1;
    for env in 0..envs {
        continuations[part.env_ids[env] as usize] =
            Some(Continuation { history: current[env].clone(), done: joined.dones[last_step * envs + env] == 1 });
    }
    histories
}

/// Merges complete parts into one rollout (envs ordered as the parts are), with action std `std`.
pub fn assemble(
    parts: &[Part],
    layout: &ObservationLayout,
    std: &[f32],
    continuations: &mut [Option<Continuation>],
) -> Rollout {
    let joined: Vec<Joined> = parts.iter().map(|part| join(part, layout)).collect();
    let inputs: Vec<Vec<f32>> = parts
        .iter()
        .zip(&joined)
        .map(|(part, joined)| match layout.stage {
            Stage::Residual => joined.observations.clone(),
            _ => rebuild_histories(part, joined, layout, continuations),
        })
        .collect();
    let steps = parts.first().map_or(0, |part| part.chunks.iter().map(|chunk| chunk.steps).sum());
    let envs: usize = parts.iter().map(|part| part.env_ids.len()).sum();
    let mut rollout = Rollout { steps, envs, std: std.to_vec(), ..Rollout::default() };
    let input_width = inputs.first().map_or(0, |values| values.len() / (steps * parts[0].env_ids.len()).max(1));
    let critic = layout.critic_size;
    for step in 0..steps {
        for ((part, joined), input) in parts.iter().zip(&joined).zip(&inputs) {
            let n = part.env_ids.len();
            let span = |width: usize| step * n * width..(step + 1) * n * width;
            rollout.histories.extend_from_slice(&input[span(input_width)]);
            rollout.critic.extend_from_slice(&joined.critic[span(critic)]);
            rollout.next_critic.extend_from_slice(&joined.next_critic[span(critic)]);
            rollout.actions.extend_from_slice(&joined.actions[span(NUM_JOINTS)]);
            rollout.means.extend_from_slice(&joined.means[span(NUM_JOINTS)]);
            rollout.log_probs.extend_from_slice(&joined.log_probs[span(1)]);
            rollout.rewards.extend_from_slice(&joined.rewards[span(1)]);
            rollout.dones.extend_from_slice(&joined.dones[span(1)]);
            rollout.time_outs.extend_from_slice(&joined.time_outs[span(1)]);
        }
    }
    for joined in &joined {
        rollout.last_critic.extend_from_slice(&joined.last_critic);
    }
    rollout.reports =
        parts.iter().flat_map(|part| part.chunks.iter().flat_map(|chunk| chunk.episodes.clone())).collect();
    rollout
}
