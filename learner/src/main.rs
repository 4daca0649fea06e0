//! `thermoloco`: the user-facing CLI (train, config check).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use thermoloco_learner::{checkpoint, Runner, TrainConfig};

/// Thermal-aware quadruped locomotion training.
#[derive(Parser, Debug)]
#[command(name = "thermoloco", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train a pipeline (resumes from the run folder's newest good checkpoint).
    Train(TrainArgs),
    /// Configuration tools.
    Config {
        #[command(subcommand)]
        command: ConfigCommand,
    },
}

#[derive(Parser, Debug)]
struct TrainArgs {
    /// Preset: laptop, paper or smoke.
    #[arg(long, default_value = "laptop")]
    preset: String,
    /// TOML config (replaces the preset).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Stage to train: nominal (residual, mtp and all are not implemented yet).
    #[arg(long, default_value = "nominal")]
    stage: String,
    /// Stop after this many iterations (default: the stage's sample budget).
    #[arg(long)]
    iterations: Option<usize>,
    /// Run folder (default: the preset's).
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Start fresh even if the run folder holds checkpoints.
    #[arg(long)]
    fresh: bool,
    /// Device: cpu or cuda.
    #[arg(long)]
    device: Option<String>,
    /// Number of envs (overrides the preset).
    #[arg(long)]
    envs: Option<usize>,
}

#[derive(Subcommand, Debug)]
enum ConfigCommand {
    /// Validate a preset or file and print the samples, iterations and memory it needs.
    Check {
        /// Preset name.
        #[arg(long, default_value = "laptop")]
        preset: String,
        /// TOML config (replaces the preset).
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

fn load_config(preset: &str, path: &Option<PathBuf>) -> anyhow::Result<TrainConfig> {
    match path {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
            Ok(TrainConfig::from_toml_str(&text).with_context(|| format!("in {}", path.display()))?)
        }
        None => Ok(TrainConfig::preset(preset)?),
    }
}

fn train(args: TrainArgs) -> anyhow::Result<()> {
    if args.stage != "nominal" {
        bail!("stage `{}` is not implemented yet: this build trains the nominal stage only", args.stage);
    }
    let mut config = load_config(&args.preset, &args.config)?;
    if let Some(run_dir) = args.run_dir {
        config.run_dir = run_dir;
    }
    if let Some(device) = args.device {
        config.device = device;
    }
    if let Some(envs) = args.envs {
        config.env.num_envs = envs;
    }
    config.validate()?;
    let resume = if args.fresh { None } else { checkpoint::latest(&config.run_dir) };
    if let Some(found) = &resume {
        println!("resuming from {} (iteration {})", found.path.display(), found.meta.iteration);
    }
    let total = args.iterations.unwrap_or_else(|| config.nominal_iterations());
    let mut runner = Runner::new(config, resume)?;
    let remaining = total.saturating_sub(runner.iteration);
    println!(
        "training nominal stage: {} envs x {} steps = {} samples/iteration, {} iterations to go, run folder {}",
        runner.config.env.num_envs,
        runner.config.ppo.steps_per_env,
        runner.config.samples_per_iteration(),
        remaining,
        runner.config.run_dir.display()
    );
    std::fs::create_dir_all(&runner.config.run_dir)?;
    let metrics_path = runner.config.run_dir.join("metrics.jsonl");
    let mut metrics = std::fs::OpenOptions::new().create(true).append(true).open(&metrics_path)?;
    runner.learn(remaining, |log| {
        let frac = log.track_lin_frac.map_or("-".to_string(), |value| format!("{value:.3}"));
        println!(
            "it {:>6} | {:>9} samples | {:>7.0} s | {:>6.0} samples/s (collect {:.1} s, learn {:.1} s) | reward {:+.4} | episodes {:>4} | track_lin_frac {} | terrain {:.2} | vx {:?} | lr {:.2e}",
            log.iteration, log.samples, log.wall_time_s, log.samples_per_s, log.collect_s, log.learn_s, log.mean_reward,
            log.episodes, frac, log.mean_terrain_level, log.lin_vel_x, log.update.learning_rate
        );
        if let Ok(line) = serde_json::to_string(log) {
            let _ = writeln!(metrics, "{line}");
        }
    })?;
    let path = runner.save_checkpoint()?;
    println!("final checkpoint {}", path.display());
    Ok(())
}

fn config_check(preset: &str, path: &Option<PathBuf>) -> anyhow::Result<()> {
    let config = load_config(preset, path)?;
    config.validate()?;
    let layout = thermoloco_envs::ObservationLayout::new(config.env.stage);
    let per_sample = 4 * (layout.history_size + 2 * layout.critic_size + 2 * 12 + 6);
    let rollout_bytes = config.samples_per_iteration() as usize * per_sample;
    // 15 KB per env world (BENCHMARKS.md) plus the shared terrain grid.
    let env_bytes = config.env.num_envs * 15_000 + 12_000_000;
    println!("config is valid");
    println!("samples per iteration: {}", config.samples_per_iteration());
    println!("nominal stage: {} samples = {} iterations", config.budget.nominal_samples, config.nominal_iterations());
    println!("memory: rollout storage {:.1} MB, envs {:.1} MB", rollout_bytes as f64 / 1e6, env_bytes as f64 / 1e6);
    Ok(())
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Train(args) => train(args),
        Command::Config { command: ConfigCommand::Check { preset, config } } => config_check(&preset, &config),
    }
}
