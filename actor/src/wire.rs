//! A rollout as it travels to the learner: chunks of whole steps below a byte limit, per-step frames
//! instead of six-frame histories (the learner rebuilds them with the shared history rule), the
//! terminal critic observations only where an episode ended.

use thermoloco_envs::layout::NUM_JOINTS;
use thermoloco_envs::{EpisodeReport, ObservationLayout, Stage};
use thermoloco_proto::v1::{EpisodeStats, RolloutChunk, Tensor};
use thermoloco_proto::{f32_tensor, u8_tensor};

use crate::rollout::Rollout;

/// Who sends the rollout and what the learner asked for.
#[derive(Debug, Clone)]
pub struct ChunkHeader {
    /// Session id from the registration.
    pub session: u64,
    /// Policy version the rollout was made with.
    pub policy_version: u64,
    /// Whether to send the histories before step 0.
    pub send_histories: bool,
    /// Global env id of each local env.
    pub env_ids: Vec<u32>,
}

fn stats(report: &EpisodeReport, env_ids: &[u32]) -> EpisodeStats {
    EpisodeStats {
        env_id: env_ids[report.env_id],
        length_steps: report.length_steps,
        steps_run: report.steps_run,
        distance_m: report.distance_m,
        mean_command_speed: report.mean_command_speed,
        tracking_lin_vel_sum: report.tracking_lin_vel_sum,
        tracking_ang_vel_sum: report.tracking_ang_vel_sum,
        return_sum: report.return_sum,
        reward_terms: report.reward_terms.to_vec(),
        reason: report.reason.name().to_string(),
        terrain_level: report.terrain_level as u32,
        terrain_column: report.terrain_column as u32,
        peak_motor_temperature_c: report.peak_motor_temperature_c,
        first_overheat_s: report.first_overheat.as_ref().map_or(-1.0, |event| event.time_s),
        first_overheat_motor: report.first_overheat.as_ref().map_or(-1, |event| event.motor as i32),
    }
}

/// Most bytes one step of `envs` envs can take on the wire (every env ending its episode).
fn step_bytes(layout: &ObservationLayout, envs: usize) -> usize {
    let observation = match layout.stage {
        Stage::Residual => layout.actor_size,
        _ => layout.frame_size,
    };
    let per_env = observation + 2 * layout.critic_size + 2 * NUM_JOINTS + 2;
    envs * (per_env * 4 + 2)
}

/// Splits `rollout` into chunks of whole steps, each below `max_bytes` where one step fits; the
/// finished episodes travel with the last chunk.
pub fn encode(
    rollout: &Rollout,
    layout: &ObservationLayout,
    header: &ChunkHeader,
    max_bytes: usize,
) -> Vec<RolloutChunk> {
    ChunkStreamer::new(layout, header.clone(), rollout.envs, rollout.steps, max_bytes).finish(rollout)
}

/// Encodes a rollout while it is being collected: [`Self::ready`] after each step gives the chunks
/// whose steps are all in, [`Self::finish`] the rest once the rollout is complete. The chunks are
/// the same whole-step chunks below the byte limit that [`encode`] makes at the end.
#[derive(Debug, Clone)]
pub struct ChunkStreamer {
    layout: ObservationLayout,
    header: ChunkHeader,
    envs: usize,
    total_steps: usize,
    max_bytes: usize,
    /// Whether the histories before step 0 go with the first chunk.
    send_histories: bool,
    /// Steps per chunk before the last one.
    steps_per_chunk: usize,
    /// Steps already encoded.
    sent_steps: usize,
}

/// Headroom of a chunk for protobuf framing and tensor names, bytes.
const FRAMING_BYTES: usize = 64 * 1024;
/// Most bytes one finished episode's stats take on the wire.
const EPISODE_BYTES: usize = 64;

impl ChunkStreamer {
    /// A streamer for a rollout of `total_steps` steps of `envs` envs.
    pub fn new(
        layout: &ObservationLayout,
        header: ChunkHeader,
        envs: usize,
        total_steps: usize,
        max_bytes: usize,
    ) -> Self {
        debug_assert_eq!(header.env_ids.len(), envs);
        // The residual stage sends its inputs whole; the other stages send frames and, when asked,
        // the histories before the first step.
        let send_histories = header.send_histories && layout.stage != Stage::Residual;
        let once = if send_histories { envs * layout.history_size * 4 } else { 0 } + envs * layout.critic_size * 4;
        let budget = max_bytes.saturating_sub(once + FRAMING_BYTES);
        let steps_per_chunk = (budget / step_bytes(layout, envs).max(1)).clamp(1, total_steps.max(1));
        Self {
            layout: layout.clone(),
            header,
            envs,
            total_steps,
            max_bytes,
            send_histories,
            steps_per_chunk,
            sent_steps: 0,
        }
    }

    /// The full chunks among the first `steps_done` steps of `rollout` not sent yet; the steps of the
    /// last chunk wait for [`Self::finish`].
    pub fn ready(&mut self, rollout: &Rollout, steps_done: usize) -> Vec<RolloutChunk> {
        let mut chunks = Vec::new();
        while self.sent_steps + self.steps_per_chunk <= steps_done
            && self.sent_steps + self.steps_per_chunk < self.total_steps
        {
            chunks.push(self.chunk(rollout, self.steps_per_chunk, false));
        }
        chunks
    }

    /// The chunks of the complete `rollout` not sent yet, the last one with the bootstrap critic
    /// observations and the finished episodes.
    pub fn finish(mut self, rollout: &Rollout) -> Vec<RolloutChunk> {
        debug_assert_eq!(rollout.steps, self.total_steps);
        let episode_bytes = rollout.reports.len() * EPISODE_BYTES;
        let once = self.envs * self.layout.critic_size * 4 + episode_bytes;
        let last_budget = self.max_bytes.saturating_sub(once + FRAMING_BYTES);
        let last_steps = (last_budget / step_bytes(&self.layout, self.envs).max(1)).clamp(1, self.steps_per_chunk);
        let mut chunks = Vec::new();
        while self.total_steps - self.sent_steps > last_steps {
            let count = self.steps_per_chunk.min(self.total_steps - self.sent_steps - last_steps);
            chunks.push(self.chunk(rollout, count, false));
        }
        if self.sent_steps < self.total_steps {
            chunks.push(self.chunk(rollout, self.total_steps - self.sent_steps, true));
        }
        chunks
    }

    /// The chunk of the next `count` steps.
    fn chunk(&mut self, rollout: &Rollout, count: usize, last: bool) -> RolloutChunk {
        let (first, envs, layout) = (self.sent_steps, self.envs, &self.layout);
        let mut tensors = step_tensors(rollout, layout, first, count);
        if first == 0 && self.send_histories {
            tensors.push(f32_tensor(
                "histories",
                &[envs, layout.history_size],
                &rollout.histories[..envs * layout.history_size],
            ));
        }
        let mut episodes = Vec::new();
        if last {
            tensors.push(f32_tensor("last_critic", &[envs, layout.critic_size], &rollout.last_critic));
            episodes = rollout.reports.iter().map(|report| stats(report, &self.header.env_ids)).collect();
        }
        self.sent_steps += count;
        RolloutChunk {
            session: self.header.session,
            policy_version: self.header.policy_version,
            first_step: first as u32,
            num_steps: count as u32,
            tensors,
            episodes,
            last,
            env_ids: self.header.env_ids.clone(),
        }
    }
}

fn step_tensors(rollout: &Rollout, layout: &ObservationLayout, first: usize, count: usize) -> Vec<Tensor> {
    let envs = rollout.envs;
    let range = |width: usize| first * envs * width..(first + count) * envs * width;
    let mut tensors = Vec::with_capacity(10);
    let history = layout.history_size;
    if layout.stage == Stage::Residual {
        let width = layout.actor_size;
        debug_assert!(rollout.histories.len() >= (first + count) * envs * width);
        tensors.push(f32_tensor("inputs", &[count, envs, width], &rollout.histories[range(width)]));
    } else {
        // The newest frame heads each history.
        let frame = layout.frame_size;
        let mut frames = Vec::with_capacity(count * envs * frame);
        for row in rollout.histories[range(history)].chunks_exact(history) {
            frames.extend_from_slice(&row[..frame]);
        }
        tensors.push(f32_tensor("frames", &[count, envs, frame], &frames));
    }
    let critic = layout.critic_size;
    tensors.push(f32_tensor("critic", &[count, envs, critic], &rollout.critic[range(critic)]));
    tensors.push(f32_tensor("actions", &[count, envs, NUM_JOINTS], &rollout.actions[range(NUM_JOINTS)]));
    tensors.push(f32_tensor("means", &[count, envs, NUM_JOINTS], &rollout.means[range(NUM_JOINTS)]));
    tensors.push(f32_tensor("log_probs", &[count, envs], &rollout.log_probs[range(1)]));
    tensors.push(f32_tensor("rewards", &[count, envs], &rollout.rewards[range(1)]));
    tensors.push(u8_tensor("dones", &[count, envs], &rollout.dones[range(1)]));
    tensors.push(u8_tensor("time_outs", &[count, envs], &rollout.time_outs[range(1)]));
    let mut terminal = Vec::new();
    let mut ended = 0;
    for index in range(1) {
        if rollout.dones[index] == 1 {
            terminal.extend_from_slice(&rollout.next_critic[index * critic..(index + 1) * critic]);
            ended += 1;
        }
    }
    tensors.push(f32_tensor("terminal_critic", &[ended, critic], &terminal));
    tensors
}
