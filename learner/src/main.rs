//! `thermoloco`: the user-facing CLI (train, config check).

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use thermoloco_learner::{IterationLog, Runner, TrainConfig};

mod cli_eval;
mod cli_train;

/// Thermal-aware quadruped locomotion training.
#[derive(Parser, Debug)]
#[command(name = "thermoloco", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train a pipeline (resumes from the run folder's newest good checkpoint): the learner and
    /// local actors sized to this machine's cores, talking gRPC over loopback.
    Train(TrainArgs),
    /// Run the learner alone, serving actors (`thermoloco-actor --learner URL`) on `--listen`.
    Learner {
        /// Address to listen on, e.g. 0.0.0.0:50051 (port 0: any free port; the bound address is printed).
        #[arg(long, default_value = "0.0.0.0:50051")]
        listen: String,
        /// Serve TLS with this PEM certificate chain (needs --tls-key; actors then use https://).
        #[arg(long, requires = "tls_key", env = "THERMOLOCO_TLS_CERT")]
        tls_cert: Option<PathBuf>,
        /// PEM private key of --tls-cert.
        #[arg(long, requires = "tls_cert", env = "THERMOLOCO_TLS_KEY")]
        tls_key: Option<PathBuf>,
        #[command(flatten)]
        train: TrainArgs,
    },
    /// Configuration tools.
    Config {
        #[command(subcommand)]
        command: ConfigCommand,
    },
    /// Thermal calibration driven by a trained policy (the JSON of `thermal-calibrate`, with courses).
    Calibrate {
        /// Checkpoint folder of a nominal, MTP or residual policy, or a shipped policy's name.
        #[arg(long)]
        policy: PathBuf,
        /// Trials per course.
        #[arg(long, default_value_t = 8)]
        trials: usize,
        /// Where to write the JSON report.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Evaluations against a trained policy.
    Eval {
        #[command(subcommand)]
        command: cli_eval::EvalCommand,
    },
    /// Writes the acting part of a nominal checkpoint (actor, encoder, std) as a small checkpoint
    /// folder, the form shipped in learner/policies/.
    Export {
        /// Checkpoint folder.
        #[arg(long)]
        policy: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
}

#[derive(Subcommand, Debug)]
enum BenchCommand {
    /// Samples/s and MB/s the learner takes in from synthetic actors over loopback gRPC.
    Ingest {
        /// Synthetic actors.
        #[arg(long, default_value_t = 8)]
        actors: usize,
        /// Envs per actor.
        #[arg(long, default_value_t = 64)]
        envs: usize,
        /// Rollouts timed.
        #[arg(long, default_value_t = 20)]
        rounds: usize,
        /// Where to write the JSON report.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Samples/s of one full PPO update at 512 x 24 and 4096 x 24 (and the estimator's own cost).
    Ppo {
        /// Where to write the JSON report.
        #[arg(long)]
        json: PathBuf,
        /// Env counts (batch = envs x steps per env).
        #[arg(long, value_delimiter = ',', default_value = "512,4096")]
        envs: Vec<usize>,
        /// Steps per env of the batch (24: legged_gym's; the laptop preset trains with 100).
        #[arg(long, default_value_t = 24)]
        steps_per_env: usize,
        /// Torch threads.
        #[arg(long, default_value_t = 2)]
        threads: i32,
        /// Also time rsl_rl's PPO (PyPI rsl-rl-lib, CPU torch) on the same networks and batch.
        #[arg(long)]
        compare_rsl_rl: bool,
        /// Python with rsl-rl-lib and tensordict (torch comes from the libtorch wheel's site folder).
        #[arg(long, default_value = "python3")]
        python: String,
    },
}

const RSL_RL_SCRIPT: &str = include_str!("../bench/rsl_rl_ppo.py");

/// Times rsl_rl's update for `envs` envs; returns its samples/s.
fn rsl_rl_samples_per_s(python: &str, envs: usize, steps_per_env: usize, threads: i32) -> anyhow::Result<f64> {
    let script = std::env::temp_dir().join(format!("thermoloco-rsl-rl-{}.py", std::process::id()));
    std::fs::write(&script, RSL_RL_SCRIPT)?;
    // The torch wheel `make setup` installed lives in the folder above .libtorch (found from the
    // working directory upwards), unless THERMOLOCO_TORCH_SITE names it.
    let site = std::env::var_os("THERMOLOCO_TORCH_SITE").map(PathBuf::from).or_else(|| {
        let start = std::env::current_dir().ok()?;
        start
            .ancestors()
            .map(|dir| dir.join(".libtorch"))
            .find(|link| link.exists())
            .and_then(|link| link.canonicalize().ok())
            .map(|torch| torch.join(".."))
    });
    let site = site.context("cannot find the torch wheel: run `make setup` or set THERMOLOCO_TORCH_SITE")?;
    let output = std::process::Command::new(python)
        .arg(&script)
        .args(["--envs", &envs.to_string(), "--steps", &steps_per_env.to_string(), "--threads", &threads.to_string()])
        .env("PYTHONPATH", site)
        .output()
        .context("cannot start python for the rsl_rl side")?;
    if !output.status.success() {
        bail!("rsl_rl benchmark failed: {}", String::from_utf8_lossy(&output.stderr));
    }
    let text = String::from_utf8_lossy(&output.stdout);
    let line = text.lines().last().unwrap_or_default();
    let value: serde_json::Value = serde_json::from_str(line).context("rsl_rl benchmark printed no JSON")?;
    value["samples_per_s"].as_f64().context("no samples_per_s from rsl_rl")
}

#[derive(clap::Args, Debug)]
pub(crate) struct TrainArgs {
    /// Preset: laptop, flat, legged_gym_flat, paper or smoke.
    #[arg(long, default_value = "laptop")]
    preset: String,
    /// TOML config (replaces the preset).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Stage to train: nominal, residual (needs --nominal), mtp, or all (the whole pipeline in RUN_DIR/<stage>/).
    #[arg(long, default_value = "nominal")]
    stage: String,
    /// Residual stage: the nominal checkpoint folder to freeze, or `nlp` (the shipped terrain nominal).
    #[arg(long)]
    nominal: Option<PathBuf>,
    /// MTP fine-tuning: R_th added, on the paper's nearly flat terrain, no terrain curriculum.
    #[arg(long)]
    mtp_finetune: bool,
    /// Initialise the networks from this checkpoint folder (fresh optimiser, curriculum and counters).
    #[arg(long)]
    init_from: Option<PathBuf>,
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
    /// Checkpoint every this many iterations (overrides the preset).
    #[arg(long)]
    checkpoint_every: Option<usize>,
    /// Checkpoints kept (overrides the preset; keep them all to find when a run first walks).
    #[arg(long)]
    keep_checkpoints: Option<usize>,
    /// Step the envs inside the learner process instead of over gRPC (the reference of the
    /// transport benchmark).
    #[arg(long)]
    in_process: bool,
    /// Bearer token actors must present (default for `train`: a random one shared with the local actors).
    #[arg(long, env = "THERMOLOCO_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// File holding the bearer token (a Docker secret, say).
    #[arg(long, env = "THERMOLOCO_TOKEN_FILE")]
    token_file: Option<PathBuf>,
    /// Serve Prometheus metrics (iteration figures, policy lag, waiting time, chunk counters) on
    /// this address, e.g. 0.0.0.0:9100.
    #[arg(long, env = "THERMOLOCO_METRICS_LISTEN")]
    metrics_listen: Option<std::net::SocketAddr>,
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
    /// Print a preset or file as a complete TOML config, a starting point for `--config FILE`.
    Show {
        /// Preset name.
        #[arg(long, default_value = "laptop")]
        preset: String,
        /// TOML config (replaces the preset).
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

pub(crate) fn load_config(preset: &str, path: &Option<PathBuf>) -> anyhow::Result<TrainConfig> {
    match path {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
            Ok(TrainConfig::from_toml_str(&text).with_context(|| format!("in {}", path.display()))?)
        }
        None => Ok(TrainConfig::preset(preset)?),
    }
}

/// Prints one iteration's line (the runner has already appended it to RUN_DIR/metrics.jsonl).
pub(crate) fn print_progress(runner: &Runner, log: &IterationLog) {
    let frac = log.track_lin_frac.map_or("-".to_string(), |value| format!("{value:.3}"));
    println!(
        "{} it {:>6} | {:>9} samples | {:>7.0} s | {:>6.0} samples/s (collect {:.1} s, learn {:.1} s) | reward {:+.4} | episodes {:>4} | track_lin_frac {} | terrain {:.2} | vx {:?} | std {:.2} | lr {:.2e}",
        runner.config.env.stage.name(), log.iteration, log.samples, log.wall_time_s, log.samples_per_s, log.collect_s, log.learn_s,
        log.mean_reward, log.episodes, frac, log.mean_terrain_level, log.lin_vel_x, log.action_std, log.update.learning_rate
    );
    if let Some(thermal) = &log.thermal {
        let rms = |value: Option<f32>| value.map_or("-".to_string(), |value| format!("{value:.3}"));
        let [cold, warm, hot] = thermal.residual_rms_by_hottest;
        println!(
            "    hottest motor {:.1} C mean | over 60 C {:.1} % of samples | residual rms <50 C {} | 50-60 C {} | >60 C {}",
            thermal.mean_hottest_c,
            100.0 * thermal.over_limit_fraction,
            rms(cold),
            rms(warm),
            rms(hot)
        );
    }
}

fn config_check(preset: &str, path: &Option<PathBuf>) -> anyhow::Result<()> {
    let config = load_config(preset, path)?;
    config.validate()?;
    let layout = config.env.layout();
    let per_sample = 4 * (layout.history_size + 2 * layout.critic_size + 2 * 12 + 6);
    let rollout_bytes = config.samples_per_iteration() as usize * per_sample;
    // 15 KB per env world (BENCHMARKS.md) plus the shared terrain grid.
    let env_bytes = config.env.num_envs * 15_000 + 12_000_000;
    println!("config is valid");
    println!("samples per iteration: {}", config.samples_per_iteration());
    for stage in [thermoloco_envs::Stage::Nominal, thermoloco_envs::Stage::Residual, thermoloco_envs::Stage::Mtp] {
        let mut staged = config.clone();
        staged.env.stage = stage;
        if let (thermoloco_envs::Stage::Residual, Some(envs)) = (stage, config.residual.num_envs) {
            staged.env.num_envs = envs;
        }
        println!(
            "{} stage: {} envs, {} samples/iteration, {} iterations",
            stage.name(),
            staged.env.num_envs,
            staged.samples_per_iteration(),
            staged.stage_iterations()
        );
    }
    println!("memory: rollout storage {:.1} MB, envs {:.1} MB", rollout_bytes as f64 / 1e6, env_bytes as f64 / 1e6);
    Ok(())
}

fn bench_ppo(
    json: &std::path::Path,
    envs: &[usize],
    steps_per_env: usize,
    threads: i32,
    rsl_rl_python: Option<&str>,
) -> anyhow::Result<()> {
    if steps_per_env == 0 || envs.contains(&0) {
        bail!("--envs and --steps-per-env must be at least 1");
    }
    tch::set_num_threads(threads);
    let mut config = TrainConfig::laptop();
    config.ppo.steps_per_env = steps_per_env;
    let (rows, peak) = thermoloco_learner::bench::run(&config, envs);
    let mut report_rows = Vec::new();
    for (row, envs) in rows.iter().zip(envs) {
        println!(
            "batch {:>6}: {:>8.0} samples/s ({:.2} s per update, estimator +{:.2} s), {:.1} % of sgemm peak",
            row.batch,
            row.samples_per_s,
            row.update_seconds,
            row.estimator_seconds,
            100.0 * row.fraction_of_sgemm_peak
        );
        let mut value = serde_json::to_value(row)?;
        if let Some(python) = rsl_rl_python {
            let reference = rsl_rl_samples_per_s(python, *envs, steps_per_env, threads)?;
            println!("           rsl_rl: {reference:>8.0} samples/s -> ratio {:.3}", row.samples_per_s / reference);
            value["rsl_rl_samples_per_s"] = serde_json::json!(reference);
            value["ratio_vs_rsl_rl"] = serde_json::json!(row.samples_per_s / reference);
        }
        report_rows.push(value);
    }
    let report = serde_json::json!({ "threads": threads, "sgemm_peak_gflops": peak, "rows": report_rows });
    let text = serde_json::to_string_pretty(&report)?;
    std::fs::write(json, &text).with_context(|| format!("cannot write {}", json.display()))?;
    println!("{text}");
    Ok(())
}

/// Lets libtorch's CPU allocator back buffers of 2 MB and more with transparent huge pages
/// (`madvise`), unless the environment already says otherwise. Large PPO batches otherwise spend a
/// third of their time in page faults: every minibatch's big tensors are fresh `mmap`s (BENCHMARKS.md,
/// "Session 7"). c10 reads the variable once, at its first allocation, so this runs first.
fn enable_huge_page_allocations() {
    if std::env::var_os("THP_MEM_ALLOC_ENABLE").is_none() {
        std::env::set_var("THP_MEM_ALLOC_ENABLE", "1");
    }
}

fn main() -> anyhow::Result<()> {
    enable_huge_page_allocations();
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Train(args) => cli_train::train(args, None, None),
        Command::Learner { listen, tls_cert, tls_key, train } => {
            let tls = cli_train::server_tls(tls_cert.as_deref(), tls_key.as_deref())?;
            cli_train::train(train, Some(listen), tls)
        }
        Command::Config { command: ConfigCommand::Check { preset, config } } => config_check(&preset, &config),
        Command::Config { command: ConfigCommand::Show { preset, config } } => {
            print!("{}", load_config(&preset, &config)?.to_toml_string()?);
            Ok(())
        }
        Command::Calibrate { policy, trials, json } => {
            let (loaded, trained) = thermoloco_learner::eval::load_trained(&policy)?;
            let report = thermoloco_learner::eval::calibrate(&loaded, &trained, trials.max(1))?;
            let text = serde_json::to_string_pretty(&report)?;
            println!("{text}");
            if let Some(path) = json {
                std::fs::write(&path, &text).with_context(|| format!("cannot write {}", path.display()))?;
            }
            Ok(())
        }
        Command::Eval { command } => cli_eval::run(command),
        Command::Export { policy, out } => {
            let source = thermoloco_learner::checkpoint::load(&policy)?;
            let path = thermoloco_learner::checkpoint::export_policy(&source, &out)?;
            println!("wrote {} (iteration {}, {} samples)", path.display(), source.meta.iteration, source.meta.samples);
            Ok(())
        }
        Command::Bench { command: BenchCommand::Ingest { actors, envs, rounds, json } } => {
            if actors == 0 || envs == 0 || rounds == 0 {
                bail!("--actors, --envs and --rounds must be at least 1");
            }
            let report = thermoloco_learner::remote::bench::run(&TrainConfig::laptop(), actors, envs, rounds)?;
            let text = serde_json::to_string_pretty(&report)?;
            println!("{text}");
            if let Some(path) = json {
                std::fs::write(&path, &text).with_context(|| format!("cannot write {}", path.display()))?;
            }
            Ok(())
        }
        Command::Bench {
            command: BenchCommand::Ppo { json, envs, steps_per_env, threads, compare_rsl_rl, python },
        } => bench_ppo(&json, &envs, steps_per_env, threads, compare_rsl_rl.then_some(python.as_str())),
    }
}
