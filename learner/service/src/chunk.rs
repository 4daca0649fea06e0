//! Decoding and checking of incoming rollout chunks: every tensor's dtype, shape (against the
//! stage's layout, the steps per env and the actor's env count) and values are checked before
//! anything reaches training state; an error names the field at fault.

use thermoloco_envs::layout::NUM_JOINTS;
use thermoloco_envs::rewards::NUM_REWARD_TERMS;
use thermoloco_envs::thermal::OverheatEvent;
use thermoloco_envs::{EndReason, EpisodeReport, ObservationLayout, Stage};
use thermoloco_proto::v1::{EpisodeStats, RolloutChunk};
use thermoloco_proto::{decode_f32, decode_flags, find, TensorError};

use crate::RemoteError;

/// A checked chunk: steps [first_step, first_step + steps) of `envs` envs, time-major.
#[derive(Debug, Clone, PartialEq)]
pub struct ChunkData {
    /// Session that sent it.
    pub session: u64,
    /// Policy version it was made with.
    pub policy_version: u64,
    /// First step.
    pub first_step: usize,
    /// Steps in the chunk.
    pub steps: usize,
    /// Global env ids along the env axis.
    pub env_ids: Vec<u32>,
    /// Actor frames (nominal, MTP) or actor inputs (residual), [steps, envs, width].
    pub observations: Vec<f32>,
    /// Critic observations before each step, [steps, envs, critic].
    pub critic: Vec<f32>,
    /// Actions, [steps, envs, 12].
    pub actions: Vec<f32>,
    /// Action means, [steps, envs, 12].
    pub means: Vec<f32>,
    /// Log-probabilities, [steps, envs].
    pub log_probs: Vec<f32>,
    /// Rewards, [steps, envs].
    pub rewards: Vec<f32>,
    /// Done flags, [steps, envs].
    pub dones: Vec<u8>,
    /// Time-out flags, [steps, envs].
    pub time_outs: Vec<u8>,
    /// Critic observations where episodes ended, (step, env) order, [ended, critic].
    pub terminal_critic: Vec<f32>,
    /// Encoder histories before step 0, [envs, history], when sent.
    pub histories: Option<Vec<f32>>,
    /// Critic observations after the last step, [envs, critic], in the last chunk.
    pub last_critic: Option<Vec<f32>>,
    /// Finished episodes (global env ids).
    pub episodes: Vec<EpisodeReport>,
    /// Whether it ends the rollout.
    pub last: bool,
    /// Encoded size, bytes.
    pub bytes: usize,
}

fn field(name: &str) -> impl Fn(TensorError) -> RemoteError + '_ {
    move |error| RemoteError::InvalidChunk { field: format!("tensors.{name}"), reason: error.to_string() }
}

fn invalid(field: &str, reason: impl Into<String>) -> RemoteError {
    RemoteError::InvalidChunk { field: field.to_string(), reason: reason.into() }
}

fn reason_of(name: &str) -> Option<EndReason> {
    Some(match name {
        "time_out" => EndReason::TimeOut,
        "base_contact" => EndReason::BaseContact,
        "link_contact" => EndReason::LinkContact,
        "tilt" => EndReason::Tilt,
        "blow_up" => EndReason::BlowUp,
        _ => return None,
    })
}

fn episode(stats: &EpisodeStats, env_ids: &[u32], max_steps: u32) -> Result<EpisodeReport, RemoteError> {
    if !env_ids.contains(&stats.env_id) {
        return Err(invalid("episodes.env_id", format!("env {} is not the actor's", stats.env_id)));
    }
    let reason =
        reason_of(&stats.reason).ok_or_else(|| invalid("episodes.reason", format!("unknown `{}`", stats.reason)))?;
    let values = [
        stats.distance_m,
        stats.mean_command_speed,
        stats.tracking_lin_vel_sum,
        stats.tracking_ang_vel_sum,
        stats.return_sum,
        stats.peak_motor_temperature_c,
        stats.first_overheat_s,
    ];
    if values.iter().any(|value| !value.is_finite()) || stats.distance_m < 0.0 {
        return Err(invalid("episodes", "non-finite or negative statistics"));
    }
    let reward_terms: [f32; NUM_REWARD_TERMS] = stats.reward_terms.as_slice().try_into().map_err(|_| {
        invalid("episodes.reward_terms", format!("{} values, expected {NUM_REWARD_TERMS}", stats.reward_terms.len()))
    })?;
    if reward_terms.iter().any(|value| !value.is_finite()) {
        return Err(invalid("episodes.reward_terms", "non-finite values"));
    }
    if stats.length_steps == 0 || stats.length_steps > max_steps {
        return Err(invalid("episodes.length_steps", format!("{} is outside 1..={max_steps}", stats.length_steps)));
    }
    if stats.steps_run == 0 || stats.steps_run > stats.length_steps {
        return Err(invalid(
            "episodes.steps_run",
            format!("{} is outside 1..={} (its length_steps)", stats.steps_run, stats.length_steps),
        ));
    }
    let first_overheat = (stats.first_overheat_s >= 0.0 && stats.first_overheat_motor >= 0)
        .then_some(OverheatEvent { time_s: stats.first_overheat_s, motor: stats.first_overheat_motor as usize });
    if stats.first_overheat_motor >= NUM_JOINTS as i32 {
        return Err(invalid("episodes.first_overheat_motor", "no such motor"));
    }
    Ok(EpisodeReport {
        env_id: stats.env_id as usize,
        length_steps: stats.length_steps,
        steps_run: stats.steps_run,
        distance_m: stats.distance_m,
        mean_command_speed: stats.mean_command_speed,
        tracking_lin_vel_sum: stats.tracking_lin_vel_sum,
        tracking_ang_vel_sum: stats.tracking_ang_vel_sum,
        return_sum: stats.return_sum,
        reward_terms,
        reason,
        terrain_level: stats.terrain_level as usize,
        terrain_column: stats.terrain_column as usize,
        first_overheat,
        peak_motor_temperature_c: stats.peak_motor_temperature_c,
    })
}

/// What a chunk is checked against.
#[derive(Debug, Clone)]
pub struct ChunkShape<'a> {
    /// The stage's layout.
    pub layout: &'a ObservationLayout,
    /// Steps per rollout.
    pub steps_per_env: usize,
    /// Longest episode, steps.
    pub max_episode_steps: u32,
}

/// Decodes and checks `chunk` (the session's ownership and version are the hub's to check).
pub fn decode(chunk: &RolloutChunk, shape: &ChunkShape, bytes: usize) -> Result<ChunkData, RemoteError> {
    let layout = shape.layout;
    let (first, steps, envs) = (chunk.first_step as usize, chunk.num_steps as usize, chunk.env_ids.len());
    if steps == 0 || first + steps > shape.steps_per_env {
        return Err(invalid(
            "num_steps",
            format!("steps {first}..{} outside the rollout of {}", first + steps, shape.steps_per_env),
        ));
    }
    if envs == 0 {
        return Err(invalid("env_ids", "no envs"));
    }
    let tensors = &chunk.tensors;
    let (name, width) = match layout.stage {
        Stage::Residual => ("inputs", layout.actor_size),
        _ => ("frames", layout.frame_size),
    };
    let f32s = |name: &'static str, dims: &[usize]| -> Result<Vec<f32>, RemoteError> {
        decode_f32(find(tensors, name).map_err(field(name))?, dims).map_err(field(name))
    };
    let flags = |name: &'static str| -> Result<Vec<u8>, RemoteError> {
        decode_flags(find(tensors, name).map_err(field(name))?, &[steps, envs]).map_err(field(name))
    };
    let critic_size = layout.critic_size;
    let dones = flags("dones")?;
    let time_outs = flags("time_outs")?;
    if time_outs.iter().zip(&dones).any(|(time_out, done)| *time_out > *done) {
        return Err(invalid("tensors.time_outs", "a time-out where the episode did not end"));
    }
    let ended = dones.iter().filter(|done| **done == 1).count();
    let histories = match find(tensors, "histories") {
        Ok(tensor) if first == 0 => Some(decode_f32(tensor, &[envs, layout.history_size]).map_err(field("histories"))?),
        Ok(_) => return Err(invalid("tensors.histories", "histories come with the first chunk only")),
        Err(_) => None,
    };
    if histories.is_some() && layout.stage == Stage::Residual {
        return Err(invalid("tensors.histories", "the residual stage sends its inputs, not histories"));
    }
    let last = first + steps == shape.steps_per_env;
    if last != chunk.last {
        return Err(invalid("last", "must be set exactly on the chunk that ends the rollout"));
    }
    let last_critic = match last {
        true => Some(f32s("last_critic", &[envs, critic_size])?),
        false => None,
    };
    let episodes = chunk
        .episodes
        .iter()
        .map(|stats| episode(stats, &chunk.env_ids, shape.max_episode_steps))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(ChunkData {
        session: chunk.session,
        policy_version: chunk.policy_version,
        first_step: first,
        steps,
        env_ids: chunk.env_ids.clone(),
        observations: f32s(name, &[steps, envs, width])?,
        critic: f32s("critic", &[steps, envs, critic_size])?,
        actions: f32s("actions", &[steps, envs, NUM_JOINTS])?,
        means: f32s("means", &[steps, envs, NUM_JOINTS])?,
        log_probs: f32s("log_probs", &[steps, envs])?,
        rewards: f32s("rewards", &[steps, envs])?,
        dones,
        time_outs,
        terminal_critic: f32s("terminal_critic", &[ended, critic_size])?,
        histories,
        last_critic,
        episodes,
        last,
        bytes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats() -> EpisodeStats {
        EpisodeStats {
            env_id: 3,
            length_steps: 100,
            steps_run: 100,
            distance_m: 1.5,
            mean_command_speed: 0.5,
            tracking_lin_vel_sum: 0.8,
            tracking_ang_vel_sum: 0.3,
            return_sum: 0.6,
            reason: "time_out".into(),
            terrain_level: 2,
            terrain_column: 4,
            peak_motor_temperature_c: 41.0,
            first_overheat_s: -1.0,
            first_overheat_motor: -1,
            reward_terms: vec![0.1; NUM_REWARD_TERMS],
        }
    }

    fn field_of(stats: &EpisodeStats) -> String {
        match episode(stats, &[3], 1000) {
            Err(RemoteError::InvalidChunk { field, .. }) => field,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn an_episodes_reward_terms_arrive_whole_and_finite() {
        let report = episode(&stats(), &[3], 1000).unwrap();
        assert_eq!(report.reward_terms, [0.1; NUM_REWARD_TERMS]);
        // An older actor's message without the terms, one value short, or a NaN: refused by name.
        for terms in [vec![], vec![0.1; NUM_REWARD_TERMS - 1], {
            let mut terms = vec![0.1; NUM_REWARD_TERMS];
            terms[5] = f32::NAN;
            terms
        }] {
            assert_eq!(field_of(&EpisodeStats { reward_terms: terms, ..stats() }), "episodes.reward_terms");
        }
    }

    #[test]
    fn an_episodes_steps_run_lie_within_its_length() {
        let part = episode(&EpisodeStats { steps_run: 40, ..stats() }, &[3], 1000).unwrap();
        assert!(part.started_mid_episode());
        assert!(!episode(&stats(), &[3], 1000).unwrap().started_mid_episode());
        // An older actor's message without the field (0), or more steps run than the episode's length.
        for steps_run in [0, 101] {
            assert_eq!(field_of(&EpisodeStats { steps_run, ..stats() }), "episodes.steps_run");
        }
    }
}
