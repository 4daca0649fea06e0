//! The terrain and command curricula (legged_gym `_update_terrain_curriculum`,
//! `update_command_curriculum`; the paper widens vx to [-2, 2] m/s).

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thermoloco_envs::EpisodeReport;

use crate::config::CurriculumConfig;

/// The curricula's state (checkpointed).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CurriculumState {
    /// Terrain level of each env.
    pub terrain_levels: Vec<usize>,
    /// Forward command range, m/s.
    pub lin_vel_x: [f32; 2],
    /// Lateral command range, m/s.
    pub lin_vel_y: [f32; 2],
    /// Yaw-rate command range, rad/s.
    pub ang_vel_yaw: [f32; 2],
    /// Env steps since the command range was last considered.
    pub steps_since_command_update: u64,
}

/// Inputs the rules need besides the reports.
#[derive(Debug, Clone, Copy)]
pub struct CurriculumContext {
    /// Number of terrain levels.
    pub num_levels: usize,
    /// Tile edge, m.
    pub tile_size_m: f32,
    /// Episode length, s.
    pub episode_length_s: f32,
    /// Episode length, policy steps.
    pub max_episode_steps: u32,
    /// Weight of tracking_lin_vel times dt (the per-step maximum of its reward).
    pub tracking_lin_vel_max_per_step: f32,
}

/// legged_gym's command-curriculum metric over ended episodes: mean of sum(tracking_lin_vel) / (max steps x its max).
///
/// Episodes that began at a random step (each env's first, [`EpisodeReport::started_mid_episode`])
/// are left out: they ran a part of the steps the sum is divided by. legged_gym counts them, but it
/// keeps no curriculum across a resume, where ours does and draws the random steps again.
pub fn track_lin_frac(reports: &[EpisodeReport], context: &CurriculumContext) -> Option<f32> {
    let maximum = context.max_episode_steps as f32 * context.tracking_lin_vel_max_per_step;
    let whole: Vec<f32> = reports
        .iter()
        .filter(|report| !report.started_mid_episode())
        .map(|report| report.tracking_lin_vel_sum / maximum)
        .collect();
    if whole.is_empty() {
        return None;
    }
    Some(whole.iter().sum::<f32>() / whole.len() as f32)
}

impl CurriculumState {
    /// Applies both rules to the episodes that ended; `env_steps` is the env steps of the iteration.
    pub fn update(
        &mut self,
        config: &CurriculumConfig,
        context: &CurriculumContext,
        reports: &[EpisodeReport],
        env_steps: u64,
        rng: &mut ChaCha8Rng,
    ) {
        if config.terrain {
            // A part-episode after a random initial step travels a part of the distance the rule
            // expects: judged, it demotes most envs after every resume (legged_gym judges it, but
            // restarts its levels at a resume).
            for report in reports.iter().filter(|report| !report.started_mid_episode()) {
                self.terrain_levels[report.env_id] =
                    next_level(self.terrain_levels[report.env_id], report, context, rng);
            }
        }
        self.steps_since_command_update += env_steps;
        let per_env_steps = self.steps_since_command_update / self.terrain_levels.len().max(1) as u64;
        if config.commands && per_env_steps >= context.max_episode_steps as u64 {
            self.steps_since_command_update = 0;
            if let Some(fraction) = track_lin_frac(reports, context) {
                if fraction > config.command_threshold {
                    self.lin_vel_x[0] = (self.lin_vel_x[0] - config.command_step).max(-config.max_lin_vel_x);
                    self.lin_vel_x[1] = (self.lin_vel_x[1] + config.command_step).min(config.max_lin_vel_x);
                }
            }
        }
    }

    /// Mean terrain level over envs.
    pub fn mean_level(&self) -> f32 {
        self.terrain_levels.iter().sum::<usize>() as f32 / self.terrain_levels.len().max(1) as f32
    }
}

/// legged_gym's rule: up past half a tile, down below half the commanded distance; past the top, a random level.
fn next_level(level: usize, report: &EpisodeReport, context: &CurriculumContext, rng: &mut ChaCha8Rng) -> usize {
    let move_up = report.distance_m > context.tile_size_m / 2.0;
    let move_down = !move_up && report.distance_m < report.mean_command_speed * context.episode_length_s * 0.5;
    let level = if move_up {
        level + 1
    } else if move_down {
        level.saturating_sub(1)
    } else {
        level
    };
    if level >= context.num_levels {
        return rng.random_range(0..context.num_levels);
    }
    level
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use thermoloco_envs::EndReason;

    fn report(env_id: usize, distance_m: f32, speed: f32, tracking: f32) -> EpisodeReport {
        EpisodeReport {
            env_id,
            length_steps: 1000,
            steps_run: 1000,
            distance_m,
            mean_command_speed: speed,
            tracking_lin_vel_sum: tracking,
            tracking_ang_vel_sum: 0.0,
            return_sum: 0.0,
            reward_terms: [0.0; thermoloco_envs::rewards::NUM_REWARD_TERMS],
            reason: EndReason::TimeOut,
            terrain_level: 0,
            terrain_column: 0,
            first_overheat: None,
            peak_motor_temperature_c: 30.0,
        }
    }

    fn context() -> CurriculumContext {
        CurriculumContext {
            num_levels: 10,
            tile_size_m: 8.0,
            episode_length_s: 20.0,
            max_episode_steps: 1000,
            tracking_lin_vel_max_per_step: 0.02,
        }
    }

    #[test]
    fn terrain_levels_move_by_distance() {
        let mut state = CurriculumState {
            terrain_levels: vec![3, 3, 3, 9],
            lin_vel_x: [-1.0, 1.0],
            lin_vel_y: [-1.0, 1.0],
            ang_vel_yaw: [-2.0, 2.0],
            steps_since_command_update: 0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let reports =
            [report(0, 5.0, 0.5, 0.0), report(1, 2.0, 0.5, 0.0), report(2, 3.5, 0.3, 0.0), report(3, 6.0, 0.5, 0.0)];
        let config = CurriculumConfig { commands: false, ..CurriculumConfig::default() };
        state.update(&config, &context(), &reports, 0, &mut rng);
        // up (5 > 4); down (2 < 0.5 * 20 * 0.5 = 5); stays (3.5: not above 4, not below 0.3 * 20 * 0.5 = 3); past the top -> random.
        assert_eq!(&state.terrain_levels[..3], &[4, 2, 3]);
        assert!(state.terrain_levels[3] < 10);
    }

    #[test]
    fn commands_widen_when_tracking_passes_the_threshold() {
        let mut state = CurriculumState {
            terrain_levels: vec![0; 2],
            lin_vel_x: [-1.0, 1.0],
            lin_vel_y: [-1.0, 1.0],
            ang_vel_yaw: [-2.0, 2.0],
            steps_since_command_update: 0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        // sum 17 of a maximum of 1000 * 0.02 = 20 -> 0.85 > 0.8
        let good = [report(0, 0.0, 0.0, 17.0), report(1, 0.0, 0.0, 17.0)];
        let config = CurriculumConfig { terrain: false, ..CurriculumConfig::default() };
        state.update(&config, &context(), &good, 2000, &mut rng);
        assert_eq!(state.lin_vel_x, [-1.5, 1.5]);
        state.update(&config, &context(), &good, 2000, &mut rng);
        state.update(&config, &context(), &good, 2000, &mut rng);
        assert_eq!(state.lin_vel_x, [-2.0, 2.0], "capped at the paper's 2 m/s");
        let poor = [report(0, 0.0, 0.0, 10.0)];
        let mut other = CurriculumState { lin_vel_x: [-1.0, 1.0], ..state.clone() };
        other.update(&config, &context(), &poor, 2000, &mut rng);
        assert_eq!(other.lin_vel_x, [-1.0, 1.0]);
        assert!((track_lin_frac(&good, &context()).unwrap() - 0.85).abs() < 1e-6);
    }

    #[test]
    fn part_episodes_after_a_random_start_are_not_judged() {
        let mut state = CurriculumState {
            terrain_levels: vec![3, 3],
            lin_vel_x: [-1.0, 1.0],
            lin_vel_y: [-1.0, 1.0],
            ang_vel_yaw: [-2.0, 2.0],
            steps_since_command_update: 0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        // Env 0 ran 300 of its 1000 steps: 1.5 m at 0.5 m/s would demote a whole episode (< 5 m),
        // and its tracking sum of 5.1 (0.85 of its 300 steps' maximum) reads 0.255 of the whole.
        let part = EpisodeReport { steps_run: 300, ..report(0, 1.5, 0.5, 5.1) };
        let whole = report(1, 2.0, 0.5, 17.0);
        state.update(&CurriculumConfig::default(), &context(), &[part.clone(), whole.clone()], 2000, &mut rng);
        assert_eq!(state.terrain_levels, vec![3, 2], "the part-episode's env keeps its level");
        assert_eq!(state.lin_vel_x, [-1.5, 1.5], "the whole episode's 0.85 alone decides the widening");
        assert!((track_lin_frac(&[part.clone(), whole], &context()).unwrap() - 0.85).abs() < 1e-6);
        assert_eq!(track_lin_frac(&[part], &context()), None);
    }
}
