//! N environments stepped in parallel with rayon into flat, contiguous buffers.

use rayon::prelude::*;

use crate::config::EnvConfig;
use crate::env::{Env, EnvShared, EnvSlices, EpisodeReport};
use crate::error::{EnvError, Result};
use crate::layout::{ObservationLayout, Stage, NUM_JOINTS};
use crate::robot::RobotDescription;
use crate::sim::lock;
use crate::terrain::Terrain;

/// The outputs of a step, one row per env, contiguous (row-major).
#[derive(Debug, Clone, Default)]
pub struct StepBuffers {
    /// Actor frames (noisy), shape [N, frame_size].
    pub frames: Vec<f32>,
    /// Encoder histories, newest first, shape [N, 6 * frame_size].
    pub histories: Vec<f32>,
    /// Residual-policy observations with the latent block at zero, shape [N, 73]; empty outside stage 2.
    pub residual: Vec<f32>,
    /// Motor temperatures, C, shape [N, 12].
    pub temperatures: Vec<f32>,
    /// Critic observations, shape [N, critic_size].
    pub critic: Vec<f32>,
    /// Critic observations of the states episodes ended in (valid where `dones` is 1), shape [N, critic_size].
    pub terminal_critic: Vec<f32>,
    /// Encoder histories of the states episodes ended in, the terminal frame first (valid where
    /// `dones` is 1; `histories` then already holds the new episode's), shape [N, 6 * frame_size].
    pub terminal_histories: Vec<f32>,
    /// Rewards, shape [N].
    pub rewards: Vec<f32>,
    /// 1 where an episode ended, shape [N].
    pub dones: Vec<u8>,
    /// 1 where it ended by time-out, shape [N].
    pub time_outs: Vec<u8>,
}

/// Something that watches every step of a [`VecEnv`] (a replay recorder); it reads, never changes.
pub trait StepObserver: Send {
    /// Called after each policy step with the envs, their terrain and the step's number (1 first).
    fn observe(&mut self, envs: &[Env], terrain: &Terrain, step: u64);
}

/// A vector of environments with its own rayon pool.
pub struct VecEnv {
    shared: EnvShared,
    envs: Vec<Env>,
    pool: rayon::ThreadPool,
    buffers: StepBuffers,
    reports: Vec<Vec<EpisodeReport>>,
    observer: Option<Box<dyn StepObserver>>,
    steps: u64,
}

impl VecEnv {
    /// Builds `config.num_envs` envs of the A1 stepped on `threads` threads.
    pub fn new(config: EnvConfig, threads: usize) -> Result<Self> {
        Self::with_robot(config, RobotDescription::a1(), threads)
    }

    /// Builds envs of any robot description.
    pub fn with_robot(config: EnvConfig, robot: RobotDescription, threads: usize) -> Result<Self> {
        config.validate()?;
        if robot.num_joints() != NUM_JOINTS {
            return Err(EnvError::InvalidRobot(format!("expected {NUM_JOINTS} joints, found {}", robot.num_joints())));
        }
        let terrain = Terrain::build(&config.terrain)?;
        let shared = EnvShared::new(config, robot, terrain);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .build()
            .map_err(|error| crate::error::invalid("threads", error.to_string()))?;
        let count = shared.config.num_envs;
        let per_world = shared.config.sim.robots_per_world;
        let groups: Vec<Vec<Env>> = pool.install(|| {
            (0..count.div_ceil(per_world))
                .into_par_iter()
                .map(|group| {
                    let world = Env::new_world(&shared);
                    let ids = group * per_world..((group + 1) * per_world).min(count);
                    ids.map(|id| Env::new(id, &shared, world.clone())).collect()
                })
                .collect()
        });
        let envs: Vec<Env> = groups.into_iter().flatten().collect();
        let layout = &shared.layout;
        let buffers = StepBuffers {
            frames: vec![0.0; count * layout.frame_size],
            histories: vec![0.0; count * layout.history_size],
            residual: vec![0.0; if layout.stage == Stage::Residual { count * layout.actor_size } else { 0 }],
            temperatures: vec![0.0; count * NUM_JOINTS],
            critic: vec![0.0; count * layout.critic_size],
            terminal_critic: vec![0.0; count * layout.critic_size],
            terminal_histories: vec![0.0; count * layout.history_size],
            rewards: vec![0.0; count],
            dones: vec![0; count],
            time_outs: vec![0; count],
        };
        let mut vec_env =
            Self { shared, envs, pool, buffers, reports: vec![Vec::new(); count], observer: None, steps: 0 };
        vec_env.observe_all();
        Ok(vec_env)
    }

    fn slices<'a>(buffers: &'a mut StepBuffers, layout: &ObservationLayout) -> Vec<EnvSlices<'a>> {
        let StepBuffers {
            frames,
            histories,
            residual,
            temperatures,
            critic,
            terminal_critic,
            terminal_histories,
            rewards,
            dones,
            time_outs,
        } = buffers;
        let residual_size = if layout.stage == Stage::Residual { layout.actor_size } else { 0 };
        let count = rewards.len();
        let mut residual_rows: Vec<&'a mut [f32]> = if residual_size == 0 {
            (0..count).map(|_| <&mut [f32]>::default()).collect()
        } else {
            residual.chunks_exact_mut(residual_size).collect()
        };
        frames
            .chunks_exact_mut(layout.frame_size)
            .zip(histories.chunks_exact_mut(layout.history_size))
            .zip(residual_rows.drain(..))
            .zip(temperatures.chunks_exact_mut(NUM_JOINTS))
            .zip(critic.chunks_exact_mut(layout.critic_size))
            .zip(
                terminal_critic
                    .chunks_exact_mut(layout.critic_size)
                    .zip(terminal_histories.chunks_exact_mut(layout.history_size)),
            )
            .zip(rewards.iter_mut())
            .zip(dones.iter_mut())
            .zip(time_outs.iter_mut())
            .map(
                |(
                    (
                        (
                            (
                                ((((frame, history), residual), temperatures), critic),
                                (terminal_critic, terminal_history),
                            ),
                            reward,
                        ),
                        done,
                    ),
                    time_out,
                )| EnvSlices {
                    frame,
                    history,
                    residual,
                    temperatures,
                    critic,
                    terminal_critic,
                    terminal_history,
                    reward,
                    done,
                    time_out,
                },
            )
            .collect()
    }

    /// The step's output rows, grouped as the envs are into worlds.
    fn grouped_slices<'a>(
        buffers: &'a mut StepBuffers,
        layout: &ObservationLayout,
        per_world: usize,
    ) -> Vec<Vec<EnvSlices<'a>>> {
        let mut rows = Self::slices(buffers, layout).into_iter();
        let mut groups = Vec::new();
        loop {
            let group: Vec<EnvSlices<'a>> = rows.by_ref().take(per_world).collect();
            if group.is_empty() {
                return groups;
            }
            groups.push(group);
        }
    }

    fn observe_all(&mut self) {
        let shared = &self.shared;
        let per_world = shared.config.sim.robots_per_world;
        let groups = Self::grouped_slices(&mut self.buffers, &shared.layout, per_world);
        let envs = &mut self.envs;
        self.pool.install(|| {
            envs.par_chunks_mut(per_world).zip(groups).for_each(|(envs, outs)| {
                let world = envs[0].shared_world().clone();
                let world = lock(&world);
                for (env, mut out) in envs.iter_mut().zip(outs) {
                    env.observe_reset(shared, &world, &mut out);
                }
            });
        });
    }

    /// Steps every env with raw nominal actions [N, 12] (and residual actions [N, 12] in stage 2).
    ///
    /// Each world steps once per physics step for all its robots, so the envs of a world advance
    /// together; worlds step in parallel. Which envs share a world depends on the env ids only, so
    /// results do not depend on the thread count.
    pub fn step(&mut self, nominal: &[f32], residual: Option<&[f32]>) -> Result<&StepBuffers> {
        let expected = self.envs.len() * NUM_JOINTS;
        check_actions("nominal", nominal, expected)?;
        if let Some(residual) = residual {
            check_actions("residual", residual, expected)?;
        }
        let shared = &self.shared;
        let per_world = shared.config.sim.robots_per_world;
        let groups = Self::grouped_slices(&mut self.buffers, &shared.layout, per_world);
        let envs = &mut self.envs;
        let reports = &mut self.reports;
        self.pool.install(|| {
            envs.par_chunks_mut(per_world)
                .zip(reports.par_chunks_mut(per_world))
                .zip(groups)
                .for_each(|((envs, reports), outs)| step_world(shared, envs, outs, reports, nominal, residual));
        });
        self.steps += 1;
        if let Some(observer) = self.observer.as_mut() {
            observer.observe(&self.envs, &self.shared.terrain, self.steps);
        }
        Ok(&self.buffers)
    }

    /// Resets every env now (applying pending terrain levels) and refreshes the observations.
    pub fn reset_all(&mut self) {
        let shared = &self.shared;
        let per_world = shared.config.sim.robots_per_world;
        let envs = &mut self.envs;
        self.pool.install(|| {
            envs.par_chunks_mut(per_world).for_each(|envs| {
                let world = envs[0].shared_world().clone();
                let mut world = lock(&world);
                for env in envs.iter_mut() {
                    env.reset_in(shared, &mut world);
                }
            })
        });
        self.observe_all();
    }

    /// Takes the reports of the episodes that ended since the last call, in env order.
    pub fn drain_reports(&mut self) -> Vec<EpisodeReport> {
        self.reports.iter_mut().flat_map(std::mem::take).collect()
    }

    /// The latest step buffers.
    pub fn buffers(&self) -> &StepBuffers {
        &self.buffers
    }

    /// Number of envs.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// The observation layout.
    pub fn layout(&self) -> &ObservationLayout {
        &self.shared.layout
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.shared.config
    }

    /// The terrain.
    pub fn terrain(&self) -> &Terrain {
        &self.shared.terrain
    }

    /// Sets every env's command ranges (the learner's command curriculum); applies from the next resample.
    pub fn set_command_ranges(
        &mut self,
        lin_vel_x: [f32; 2],
        lin_vel_y: [f32; 2],
        ang_vel_yaw: [f32; 2],
    ) -> Result<()> {
        let mut commands = self.shared.config.commands.clone();
        commands.lin_vel_x = lin_vel_x;
        commands.lin_vel_y = lin_vel_y;
        commands.ang_vel_yaw = ang_vel_yaw;
        let candidate = EnvConfig { commands, ..self.shared.config.clone() };
        candidate.validate()?;
        self.shared.config = candidate;
        Ok(())
    }

    /// Sets each env's terrain level (the learner's terrain curriculum); applies at each env's next reset.
    pub fn set_terrain_levels(&mut self, levels: &[usize]) -> Result<()> {
        if levels.len() != self.envs.len() {
            return Err(EnvError::BufferSize {
                name: "terrain_levels",
                actual: levels.len(),
                expected: self.envs.len(),
            });
        }
        for (env, level) in self.envs.iter_mut().zip(levels) {
            env.set_pending_level(*level);
        }
        Ok(())
    }

    /// Current terrain level of each env.
    pub fn terrain_levels(&self) -> Vec<usize> {
        self.envs.iter().map(Env::terrain_level).collect()
    }

    /// Sets env `index`'s ambient and motor temperatures, C (evaluation scenarios).
    pub fn set_temperatures(&mut self, index: usize, ambient: f64, motors: &[f64; NUM_JOINTS]) {
        let shared = &self.shared;
        self.envs[index].set_temperatures(shared, ambient, motors);
    }

    /// Physics blow-ups recovered from so far, over all envs.
    pub fn blow_ups(&self) -> u64 {
        self.envs.iter().map(Env::blow_ups).sum()
    }

    /// The envs (read access for tools and tests).
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }

    /// Sets the observer called after every step (replaces any earlier one).
    pub fn set_observer(&mut self, observer: Box<dyn StepObserver>) {
        self.observer = Some(observer);
    }

    /// Mutable envs (evaluation scenarios set commands and states).
    pub fn envs_mut(&mut self) -> &mut [Env] {
        &mut self.envs
    }
}

/// One policy step of the envs of one world (`envs`, with their output rows and report lists):
/// every env takes its actions, then the world steps `decimation` times with every robot's PD
/// torques, then every env reads its new state.
fn step_world(
    shared: &EnvShared,
    envs: &mut [Env],
    outs: Vec<EnvSlices>,
    reports: &mut [Vec<EpisodeReport>],
    nominal: &[f32],
    residual: Option<&[f32]>,
) {
    let world = envs[0].shared_world().clone();
    let mut world = lock(&world);
    for env in envs.iter_mut() {
        let rows = env.id * NUM_JOINTS..(env.id + 1) * NUM_JOINTS;
        env.begin_step(shared, &nominal[rows.clone()], residual.map(|values| &values[rows]));
    }
    for _ in 0..shared.config.sim.decimation {
        for env in envs.iter_mut() {
            env.apply_pd(shared, &mut world);
        }
        world.step();
    }
    for ((env, out), reports) in envs.iter_mut().zip(outs).zip(reports.iter_mut()) {
        env.finish_step(shared, &mut world, out, reports);
    }
}

fn check_actions(name: &'static str, values: &[f32], expected: usize) -> Result<()> {
    if values.len() != expected {
        return Err(EnvError::BufferSize { name, actual: values.len(), expected });
    }
    if let Some(index) = values.iter().position(|value| !value.is_finite()) {
        return Err(EnvError::NonFiniteAction { name, index });
    }
    Ok(())
}
