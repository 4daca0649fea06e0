//! Training configuration: env, networks, PPO, estimator, curricula, stage budgets, checkpoints.
//! Presets: `laptop` (this 2-core machine), `paper` (the paper's sizes), `smoke` (tests).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use thermoloco_envs::terrain::TerrainKind;
use thermoloco_envs::{EnvConfig, Stage};

use thermoloco_envs::checks::{at_least_one, layers, non_negative, positive};

use crate::error::{invalid, CoreError, Result};

mod overrides;
mod sections;

pub use sections::{
    BudgetConfig, CurriculumConfig, HimConfig, KlMeasure, NetworkConfig, PpoConfig, RemoteConfig, ResidualConfig,
    ValueNormalisation,
};

/// Memory a run needs besides the networks (`thermoloco config check`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// One iteration's rollout storage, bytes.
    pub rollout_bytes: usize,
    /// The envs' worlds and the shared terrain grid, bytes.
    pub env_bytes: usize,
}

/// Everything a training run needs.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Master seed.
    pub seed: u64,
    /// Threads for env stepping (0: all cores).
    pub threads: usize,
    /// Run folder (checkpoints, logs).
    pub run_dir: PathBuf,
    /// Checkpoint every this many iterations.
    pub checkpoint_every: usize,
    /// Checkpoints kept.
    pub keep_checkpoints: usize,
    /// `cpu` or `cuda`.
    pub device: String,
    /// The environments.
    pub env: EnvConfig,
    /// Networks.
    pub networks: NetworkConfig,
    /// PPO.
    pub ppo: PpoConfig,
    /// HIM estimator.
    pub him: HimConfig,
    /// Curricula.
    pub curriculum: CurriculumConfig,
    /// Stage budgets.
    pub budget: BudgetConfig,
    /// Residual stage settings.
    pub residual: ResidualConfig,
    /// The actor protocol (straggler rule, heartbeats, caps).
    pub remote: RemoteConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self::laptop()
    }
}

impl TrainConfig {
    /// Fits this 2-core machine: 512 envs on the terrain grid, HIMLoco's 100 steps per env and
    /// heading-mode commands.
    /// Measured (BENCHMARKS.md, session 3): with legged_gym's 24 steps, 512 envs give PPO minibatches
    /// of 3,072 samples, one Adam step moves the KL past twice its target, and the adaptive rate sits at
    /// 1e-5; with 100 the paper's recipe on flat ground first walked at 36.9 min instead of not in 60.
    pub fn laptop() -> Self {
        let mut env = EnvConfig { num_envs: 512, ..EnvConfig::default() };
        env.terrain.kind = TerrainKind::Grid;
        // rsl_rl's init_at_random_ep_len (legged_gym and HIMLoco train with it).
        env.randomization.random_initial_episode_step = true;
        // HIMLoco's A1 heading mode: the terrain rule measures the distance from the start, and a
        // robot that follows yaw rates drawn from [-2, 2] walks arcs (RESULTS.md, section 9).
        env.commands.heading_command = true;
        Self {
            seed: 1,
            threads: 0,
            run_dir: PathBuf::from("runs/laptop"),
            checkpoint_every: 10,
            keep_checkpoints: 5,
            device: "cpu".into(),
            env,
            networks: NetworkConfig::default(),
            ppo: PpoConfig { steps_per_env: 100, ..PpoConfig::default() },
            him: HimConfig::default(),
            curriculum: CurriculumConfig::default(),
            budget: BudgetConfig::default(),
            residual: ResidualConfig::default(),
            remote: RemoteConfig::default(),
        }
    }

    /// The paper's sizes: 4096 envs for the nominal stage, 6000 iterations.
    pub fn paper() -> Self {
        let mut config = Self::laptop();
        config.run_dir = PathBuf::from("runs/paper");
        config.env.num_envs = 4096;
        config.budget.nominal_samples = 6000 * 4096 * config.ppo.steps_per_env as u64;
        config.budget.mtp_samples = config.budget.nominal_samples;
        config.budget.mtp_finetune_samples = 1000 * 4096 * config.ppo.steps_per_env as u64;
        config.residual.num_envs = Some(16384);
        config.budget.residual_samples = 3000 * 16384 * config.ppo.steps_per_env as u64;
        config
    }

    /// The paper's recipe on flat ground (issue 5's second run): nominal stage with the HIM estimator,
    /// Kp 40 / Kd 1, Table I rewards, the paper's randomisation, commands vx in [-1, 1], vy in
    /// [-0.5, 0.5], yaw rate in [-1, 1], no terrain curriculum; 100 steps per env (the laptop's).
    pub fn flat() -> Self {
        let mut config = Self::laptop();
        config.run_dir = PathBuf::from("runs/flat");
        config.env.terrain.kind = TerrainKind::Flat;
        config.env.commands.lin_vel_y = [-0.5, 0.5];
        config.env.commands.ang_vel_yaw = [-1.0, 1.0];
        // The recipe of the shipped `default` (RESULTS.md, section 1): yaw rates drawn, no heading.
        config.env.commands.heading_command = false;
        config.curriculum.terrain = false;
        config.checkpoint_every = 5;
        config
    }

    /// legged_gym's A1 flat recipe as the MuJoCo + rsl_rl peer runs it (issue 5's like-for-like run):
    /// base velocity observed (48-value frame, no estimator), the critic on the same frame, Kp 20 /
    /// Kd 0.5, legged_gym's flat rewards with the total clipped at zero, friction and pushes only,
    /// commands U[-1, 1] on all three axes without a curriculum, termination on trunk, hip or thigh
    /// contact and tilt beyond 60 degrees; legged_gym's 24 steps per env.
    pub fn legged_gym_flat() -> Self {
        let mut config = Self::laptop();
        config.run_dir = PathBuf::from("runs/legged_gym_flat");
        let env = &mut config.env;
        env.terrain.kind = TerrainKind::Flat;
        env.control.kp = 20.0;
        env.control.kd = 0.5;
        env.commands.lin_vel_x = [-1.0, 1.0];
        env.commands.lin_vel_y = [-1.0, 1.0];
        env.commands.ang_vel_yaw = [-1.0, 1.0];
        env.commands.heading_command = false;
        env.observations.base_lin_vel = true;
        env.observations.privileged_critic = false;
        env.observations.estimator = false;
        let randomization = &mut env.randomization;
        randomization.com_shift_m = 0.0;
        randomization.added_mass_kg = [0.0, 0.0];
        randomization.external_force_n = 0.0;
        env.termination.contact_links = vec!["hip".into(), "thigh".into()];
        env.termination.max_tilt_rad = 60f32.to_radians();
        env.rewards = thermoloco_envs::config::RewardConfig {
            orientation: 0.0,
            termination: 0.0,
            base_height: 0.0,
            foot_clearance: 0.0,
            smoothness: 0.0,
            torques: -2e-4,
            feet_air_time: 1.0,
            collision: -1.0,
            dof_pos_limits: -10.0,
            only_positive: true,
            ..Default::default()
        };
        config.him.enabled = false;
        config.ppo.steps_per_env = 24;
        config.curriculum.terrain = false;
        config.curriculum.commands = false;
        config.checkpoint_every = 10;
        config
    }

    /// A tiny configuration for tests: few envs, small grid, short budget.
    pub fn smoke() -> Self {
        let mut config = Self::laptop();
        config.run_dir = PathBuf::from("runs/smoke");
        config.env.num_envs = 8;
        config.env.terrain.num_levels = 3;
        config.env.terrain.num_columns = 4;
        config.env.terrain.border_m = 2.0;
        config.env.terrain.max_initial_level = 2;
        config.ppo.steps_per_env = 8;
        config.budget.nominal_samples = 8 * 8 * 6;
        config.budget.residual_samples = 8 * 8 * 6;
        config.budget.mtp_samples = 8 * 8 * 6;
        config.budget.mtp_finetune_samples = 8 * 8 * 3;
        config.checkpoint_every = 1;
        config
    }

    /// A named preset.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "laptop" => Ok(Self::laptop()),
            "paper" => Ok(Self::paper()),
            "flat" => Ok(Self::flat()),
            "legged_gym_flat" => Ok(Self::legged_gym_flat()),
            "smoke" => Ok(Self::smoke()),
            other => Err(invalid(
                "preset",
                format!("unknown preset `{other}` (laptop, flat, legged_gym_flat, paper, smoke)"),
            )),
        }
    }

    /// Parses a TOML config (on top of the laptop preset's defaults) and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let config: Self =
            toml::from_str(text).map_err(|source| CoreError::Toml { what: "train config".into(), source })?;
        config.validate()?;
        Ok(config)
    }

    /// The whole config as TOML, which `from_toml_str` reads back to the same config.
    pub fn to_toml_string(&self) -> Result<String> {
        Ok(toml::to_string_pretty(self)?)
    }

    /// Threads for env stepping and torch: `threads`, or every core when it is 0.
    pub fn resolved_threads(&self) -> usize {
        if self.threads > 0 {
            return self.threads;
        }
        std::thread::available_parallelism().map_or(1, |count| count.get())
    }

    /// Samples per iteration.
    pub fn samples_per_iteration(&self) -> u64 {
        (self.env.num_envs * self.ppo.steps_per_env) as u64
    }

    /// Iterations of the nominal stage implied by its sample budget.
    pub fn nominal_iterations(&self) -> usize {
        self.budget.nominal_samples.div_ceil(self.samples_per_iteration()) as usize
    }

    /// Iterations of the configured stage (`env.stage`) implied by its sample budget.
    pub fn stage_iterations(&self) -> usize {
        let samples = match self.env.stage {
            Stage::Nominal => self.budget.nominal_samples,
            Stage::Residual => self.budget.residual_samples,
            Stage::Mtp => self.budget.mtp_samples,
        };
        samples.div_ceil(self.samples_per_iteration()) as usize
    }

    /// Whether this stage's critic learns normalised value targets (`ppo.value_normalisation`).
    pub fn normalises_value_targets(&self) -> bool {
        let thermal_reward =
            self.env.stage == Stage::Residual || (self.env.stage == Stage::Mtp && self.env.thermal.reward_in_mtp);
        match self.ppo.value_normalisation {
            ValueNormalisation::Never => false,
            ValueNormalisation::ThermalReward => thermal_reward,
            ValueNormalisation::Always => true,
        }
    }

    /// PPO's settings for this stage: `ppo`, with the residual stage's own entropy coefficient.
    pub fn stage_ppo(&self) -> PpoConfig {
        let mut ppo = self.ppo.clone();
        if self.env.stage == Stage::Residual {
            ppo.entropy_coefficient = self.residual.entropy_coefficient;
        }
        ppo
    }

    /// Memory the run needs besides the networks: one iteration's rollout storage and the envs.
    pub fn memory_estimate(&self) -> MemoryEstimate {
        let layout = self.env.layout();
        let joints = thermoloco_envs::layout::NUM_JOINTS;
        let per_sample = 4 * (layout.history_size + 2 * layout.critic_size + 2 * joints + 6);
        MemoryEstimate {
            rollout_bytes: self.samples_per_iteration() as usize * per_sample,
            // 15 KB per env world (measured, BENCHMARKS.md) plus the shared terrain grid.
            env_bytes: self.env.num_envs * 15_000 + 12_000_000,
        }
    }

    /// Checks every field; names the first at fault.
    pub fn validate(&self) -> Result<()> {
        self.env.validate()?;
        if self.env.stage == Stage::Residual {
            positive("residual.initial_std", self.residual.initial_std)?;
            layers("residual.actor_hidden", &self.residual.actor_hidden)?;
            non_negative("residual.entropy_coefficient", self.residual.entropy_coefficient)?;
        }
        self.ppo.validate()?;
        if self.samples_per_iteration() < self.ppo.minibatches as u64 {
            return Err(invalid("ppo.minibatches", "more minibatches than samples per iteration"));
        }
        self.networks.validate()?;
        self.him.validate()?;
        if self.him.enabled && !self.env.observations.estimator {
            return Err(invalid(
                "him.enabled",
                "the actor has no estimator inputs (env.observations.estimator = false)",
            ));
        }
        self.curriculum.validate()?;
        at_least_one("checkpoint_every", self.checkpoint_every)?;
        at_least_one("keep_checkpoints", self.keep_checkpoints)?;
        self.remote.validate()?;
        if self.device != "cpu" && self.device != "cuda" {
            return Err(invalid("device", format!("`{}` is neither cpu nor cuda", self.device)));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_translate_budgets() {
        for name in ["laptop", "flat", "legged_gym_flat", "paper", "smoke"] {
            TrainConfig::preset(name).unwrap().validate().unwrap();
        }
        let paper = TrainConfig::paper();
        assert_eq!(paper.nominal_iterations(), 6000);
        assert_eq!(paper.samples_per_iteration(), 4096 * 100);
    }

    #[test]
    fn the_terrain_presets_steer_to_headings_and_the_flat_recipes_draw_yaw_rates() {
        for (name, heading) in [("laptop", true), ("paper", true), ("flat", false), ("legged_gym_flat", false)] {
            let config = TrainConfig::preset(name).unwrap();
            assert_eq!(config.env.commands.heading_command, heading, "{name}");
            assert_eq!(config.curriculum.terrain, heading, "{name}: heading mode goes with the terrain rule");
        }
    }

    #[test]
    fn value_targets_are_normalised_in_the_stages_the_setting_names() {
        // (stage, R_th in the MTP reward) -> normalised under never / thermal_reward / always.
        let cases = [
            (Stage::Nominal, false, [false, false, true]),
            (Stage::Residual, false, [false, true, true]),
            (Stage::Mtp, false, [false, false, true]),
            (Stage::Mtp, true, [false, true, true]),
        ];
        let settings = [ValueNormalisation::Never, ValueNormalisation::ThermalReward, ValueNormalisation::Always];
        for (stage, reward_in_mtp, expected) in cases {
            for (setting, normalised) in settings.into_iter().zip(expected) {
                let mut config = TrainConfig::smoke();
                (config.env.stage, config.env.thermal.reward_in_mtp) = (stage, reward_in_mtp);
                config.ppo.value_normalisation = setting;
                assert_eq!(config.normalises_value_targets(), normalised, "{stage:?} {reward_in_mtp} {setting:?}");
            }
        }
        let text = TrainConfig::smoke().to_toml_string().unwrap().replace("\"thermal_reward\"", "\"sometimes\"");
        let error = TrainConfig::from_toml_str(&text).unwrap_err().to_string();
        assert!(error.contains("sometimes"), "{error}");
    }

    #[test]
    fn every_preset_prints_as_toml_that_reads_back_to_itself() {
        for name in ["laptop", "flat", "legged_gym_flat", "paper", "smoke"] {
            let preset = TrainConfig::preset(name).unwrap();
            let text = preset.to_toml_string().unwrap();
            assert_eq!(TrainConfig::from_toml_str(&text).unwrap(), preset, "{name}:\n{text}");
        }
        let mut per_robot = TrainConfig::laptop();
        per_robot.env.thermal.initial_motor_draw =
            thermoloco_envs::thermal::InitialMotorDraw::PerRobot { spread_c: 5.0 };
        let text = per_robot.to_toml_string().unwrap();
        assert!(text.contains("mode = \"per_robot\""), "{text}");
        assert_eq!(TrainConfig::from_toml_str(&text).unwrap(), per_robot);
    }

    #[test]
    fn bad_fields_are_named() {
        let error = TrainConfig::from_toml_str("[ppo]\nlearning_rate = -1.0\n").unwrap_err().to_string();
        assert!(error.contains("ppo.learning_rate"), "{error}");
        let error = TrainConfig::from_toml_str("[ppo]\nlearnig_rate = 1.0\n").unwrap_err().to_string();
        assert!(error.contains("learnig_rate"), "{error}");
        let error = TrainConfig::from_toml_str("[ppo]\nlearning_rate_bounds = [1e-3, 1e-4]\n").unwrap_err().to_string();
        assert!(error.contains("ppo.learning_rate_bounds"), "{error}");
        let error = TrainConfig::from_toml_str("device = \"tpu\"\n").unwrap_err().to_string();
        assert!(error.contains("device"), "{error}");
    }

    #[test]
    fn each_bad_field_is_named_itself() {
        let cases = [
            ("[ppo]\nsteps_per_env = 0\n", "ppo.steps_per_env"),
            ("[ppo]\nepochs = 0\n", "ppo.epochs"),
            ("[ppo]\nminibatches = 0\n", "ppo.minibatches"),
            ("[ppo]\nminibatches = 100000000\n", "ppo.minibatches"),
            ("[ppo]\nlearning_rate = 0.0\n", "ppo.learning_rate"),
            ("[ppo]\ninitial_std = -1.0\n", "ppo.initial_std"),
            ("[ppo]\nclip = 0.0\n", "ppo.clip"),
            ("[ppo]\ndesired_kl = 0.0\n", "ppo.desired_kl"),
            ("[ppo]\ngamma = 1.5\n", "ppo.gamma"),
            ("[ppo]\nlambda = -0.1\n", "ppo.lambda"),
            ("[ppo]\nvalue_coefficient = -1.0\n", "ppo.value_coefficient"),
            ("[ppo]\nentropy_coefficient = -1.0\n", "ppo.entropy_coefficient"),
            ("[ppo]\nmax_grad_norm = 0.0\n", "ppo.max_grad_norm"),
            ("[networks]\nactor_hidden = []\n", "networks.actor_hidden"),
            ("[networks]\ncritic_hidden = []\n", "networks.critic_hidden"),
            ("[networks]\nencoder_hidden = [0]\n", "networks.encoder_hidden"),
            ("[him]\nprototypes = 0\n", "him.prototypes"),
            ("[him]\nsinkhorn_iterations = 0\n", "him.sinkhorn_iterations"),
            ("[him]\ntemperature = 0.0\n", "him.temperature"),
            ("[him]\nsinkhorn_epsilon = 0.0\n", "him.sinkhorn_epsilon"),
            ("[him]\nmax_grad_norm = 0.0\n", "him.max_grad_norm"),
            ("[him]\nlearning_rate = -1e-3\n", "him.learning_rate"),
            ("[curriculum]\ncommand_threshold = 0.0\n", "curriculum.command_threshold"),
            ("[curriculum]\ncommand_step = 0.0\n", "curriculum.command_step"),
            ("[curriculum]\nmax_lin_vel_x = -1.0\n", "curriculum.max_lin_vel_x"),
            ("checkpoint_every = 0\n", "checkpoint_every"),
            ("keep_checkpoints = 0\n", "keep_checkpoints"),
            ("[remote]\nmin_fraction = 0.0\n", "remote.min_fraction"),
            ("[remote]\ndeadline_s = 0.0\n", "remote.deadline_s"),
            ("[remote]\nheartbeat_timeout_s = -1.0\n", "remote.heartbeat_timeout_s"),
            ("[remote]\nheartbeat_interval_ms = 5000\n", "remote.heartbeat_interval_ms"),
            ("[remote]\nmax_actors = 0\n", "remote.max_actors"),
            ("[remote]\nmax_message_bytes = 1000\n", "remote.max_message_bytes"),
            ("[remote]\nmax_buffered_bytes = 65536\n", "remote.max_buffered_bytes"),
        ];
        for (text, field) in cases {
            let error = TrainConfig::from_toml_str(text).unwrap_err().to_string();
            assert!(error.contains(&format!("`{field}`")) || error.contains(field), "{text}: {error}");
        }
        let mut residual = TrainConfig::smoke();
        residual.env.stage = Stage::Residual;
        residual.residual.initial_std = 0.0;
        let error = residual.validate().unwrap_err().to_string();
        assert!(error.contains("`residual.initial_std`"), "{error}");
        residual.residual.initial_std = 0.1;
        residual.residual.actor_hidden.clear();
        let error = residual.validate().unwrap_err().to_string();
        assert!(error.contains("`residual.actor_hidden`"), "{error}");
        residual.residual.actor_hidden = vec![8];
        residual.residual.entropy_coefficient = -0.01;
        let error = residual.validate().unwrap_err().to_string();
        assert!(error.contains("`residual.entropy_coefficient`"), "{error}");
    }

    #[test]
    fn only_the_residual_stage_trains_without_the_entropy_bonus_by_default() {
        let mut config = TrainConfig::from_toml_str("[ppo]\nentropy_coefficient = 0.02\n").unwrap();
        for (stage, expected) in [(Stage::Nominal, 0.02), (Stage::Mtp, 0.02), (Stage::Residual, 0.0)] {
            config.env.stage = stage;
            assert_eq!(config.stage_ppo().entropy_coefficient, expected, "{stage:?}");
            assert_eq!(config.stage_ppo(), PpoConfig { entropy_coefficient: expected, ..config.ppo.clone() });
        }
        assert_eq!(TrainConfig::laptop().ppo.entropy_coefficient, 0.01, "rsl_rl's bonus in the other stages");
        let config =
            TrainConfig::from_toml_str("[env]\nstage = \"residual\"\n[residual]\nentropy_coefficient = 0.01\n")
                .unwrap();
        assert_eq!(config.stage_ppo().entropy_coefficient, 0.01);
    }
}
