//! `thermoloco`: the user-facing CLI. Thin: parse the arguments, then call the library crates
//! (training in `cli_train`, evaluations in `cli_eval`, JSON reports through `report`).

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use thermoloco_core::TrainConfig;

mod cli_eval;
mod cli_eval_args;
mod cli_train;
mod export_onnx;
mod export_thermal;
mod export_torchscript;
mod progress;
mod report;

use report::write_report;

/// Thermal-aware quadruped locomotion training.
/// What `thermoloco export` writes.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum ExportFormat {
    /// weights.safetensors + meta.json, a checkpoint folder every command loads.
    Safetensors,
    /// policy.onnx (opset 17) + policy.json (deploy metadata) + check.json (inputs and the Rust
    /// forward pass's outputs to check a runtime against).
    Onnx,
    /// policy.pt (TorchScript, for `torch.jit.load`; nominal and MTP policies) + policy.json + check.json.
    Torchscript,
}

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
    /// Thermal calibration driven by a trained policy: the loaded flat walk from 30 C and the
    /// cooling analysis (the JSON of `thermal-calibrate`); the course trials are `eval terrain-trials`.
    Calibrate {
        /// Checkpoint folder of a nominal, MTP or residual policy, or a shipped policy's name.
        #[arg(long)]
        policy: PathBuf,
        /// Where to write the JSON report.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Evaluations against a trained policy.
    Eval {
        #[command(subcommand)]
        command: cli_eval::EvalCommand,
    },
    /// Writes the acting part of a checkpoint (actor, encoder, std; a residual's with its frozen
    /// nominal): as a small checkpoint folder (safetensors, the form shipped in learner/policies/), or
    /// as an ONNX model with the metadata a deploy script needs (policy.onnx, policy.json, check.json).
    Export {
        /// Checkpoint folder or shipped name (`thermoloco eval policies` lists them).
        #[arg(long)]
        policy: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// What to write.
        #[arg(long, value_enum, default_value_t = ExportFormat::Safetensors)]
        format: ExportFormat,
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

#[derive(clap::Args, Debug)]
pub(crate) struct TrainArgs {
    /// The config: a preset or a file, then `--set` overrides.
    #[command(flatten)]
    source: ConfigSource,
    /// Stage to train: nominal, residual (needs --nominal), mtp, or all (the whole pipeline in RUN_DIR/<stage>/).
    #[arg(long, value_enum, default_value_t = StageArg::Nominal)]
    stage: StageArg,
    /// Residual stage: the nominal checkpoint folder to freeze, or `nlp` (the shipped terrain nominal).
    #[arg(long)]
    nominal: Option<PathBuf>,
    /// MTP fine-tuning: R_th added, on the paper's nearly flat terrain, no terrain curriculum.
    #[arg(long)]
    mtp_finetune: bool,
    /// Initialise the networks from this checkpoint folder (fresh optimiser, curriculum and counters);
    /// a nominal one starts an MTP run, with zero weights on the motor temperatures it never saw.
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
    /// Device (overrides the config's).
    #[arg(long, value_enum)]
    device: Option<DeviceArg>,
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

/// The presets of `TrainConfig::preset`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Preset {
    /// This 2-core machine: 512 envs on the terrain grid.
    Laptop,
    /// The paper's recipe on flat ground.
    Flat,
    /// legged_gym's flat recipe, beside the MuJoCo + rsl_rl peer.
    #[value(name = "legged_gym_flat")]
    LeggedGymFlat,
    /// The paper's sizes.
    Paper,
    /// A few envs and steps, for tests.
    Smoke,
}

impl Preset {
    /// The preset's name in `TrainConfig::preset`.
    fn name(self) -> &'static str {
        match self {
            Preset::Laptop => "laptop",
            Preset::Flat => "flat",
            Preset::LeggedGymFlat => "legged_gym_flat",
            Preset::Paper => "paper",
            Preset::Smoke => "smoke",
        }
    }
}

/// What `--stage` trains.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum StageArg {
    /// Stage 1, the nominal policy.
    Nominal,
    /// Stage 2, the residual on a frozen nominal (needs --nominal).
    Residual,
    /// The MTP baseline (with --mtp-finetune: its fine-tuning).
    Mtp,
    /// The whole pipeline in RUN_DIR/<stage>/.
    All,
}

/// What `--device` runs the networks on.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum DeviceArg {
    /// The CPU.
    Cpu,
    /// The first CUDA device (a build with `--features cuda`).
    Cuda,
}

impl DeviceArg {
    /// The name in the config's `device` field.
    fn name(self) -> &'static str {
        match self {
            DeviceArg::Cpu => "cpu",
            DeviceArg::Cuda => "cuda",
        }
    }
}

#[derive(Subcommand, Debug)]
enum ConfigCommand {
    /// Validate a preset or file and print the samples, iterations and memory it needs.
    Check {
        /// The config: a preset or a file, then `--set` overrides.
        #[command(flatten)]
        source: ConfigSource,
    },
    /// Print a preset or file as a complete TOML config, a starting point for `--config FILE`.
    Show {
        /// The config: a preset or a file, then `--set` overrides.
        #[command(flatten)]
        source: ConfigSource,
    },
}

/// Where a train config comes from: a preset or a TOML file, then field overrides.
#[derive(clap::Args, Debug)]
pub(crate) struct ConfigSource {
    /// Preset (replaced by --config).
    #[arg(long, value_enum, default_value_t = Preset::Laptop)]
    preset: Preset,
    /// TOML config (replaces the preset).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one config field: KEY=VALUE, KEY dotted (`--set env.thermal.weighting=printed`,
    /// `--set ppo.learning_rate_bounds=[1e-5,1e-3]`); repeatable, applied in order.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
}

impl ConfigSource {
    /// The preset or file, with the overrides applied, validated.
    pub(crate) fn load(&self) -> anyhow::Result<TrainConfig> {
        let base = match &self.config {
            Some(path) => {
                let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
                TrainConfig::from_toml_str(&text).with_context(|| format!("in {}", path.display()))?
            }
            None => TrainConfig::preset(self.preset.name())?,
        };
        Ok(base.with_overrides(&self.overrides)?)
    }
}

fn config_check(source: &ConfigSource) -> anyhow::Result<()> {
    let config = source.load()?;
    config.validate()?;
    let memory = config.memory_estimate();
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
    println!(
        "memory: rollout storage {:.1} MB, envs {:.1} MB",
        memory.rollout_bytes as f64 / 1e6,
        memory.env_bytes as f64 / 1e6
    );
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
    let (rows, peak) = thermoloco_train::bench::run(&config, envs);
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
            let reference = thermoloco_train::bench::rsl_rl::samples_per_s(python, *envs, steps_per_env, threads)?;
            println!("           rsl_rl: {reference:>8.0} samples/s -> ratio {:.3}", row.samples_per_s / reference);
            value["rsl_rl_samples_per_s"] = serde_json::json!(reference);
            value["ratio_vs_rsl_rl"] = serde_json::json!(row.samples_per_s / reference);
        }
        report_rows.push(value);
    }
    let report = serde_json::json!({ "threads": threads, "sgemm_peak_gflops": peak, "rows": report_rows });
    write_report(&report, Some(json))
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
        Command::Config { command: ConfigCommand::Check { source } } => config_check(&source),
        Command::Config { command: ConfigCommand::Show { source } } => {
            print!("{}", source.load()?.to_toml_string()?);
            Ok(())
        }
        Command::Calibrate { policy, json } => {
            let (loaded, trained) = thermoloco_eval::load_trained(&policy)?;
            let total_s = thermoloco_envs::calibration::CalibrationScenario::default().max_duration_s;
            let bar = progress::CalibrateBar::new(total_s);
            let report = thermoloco_eval::calibrate_with_progress(&loaded, &trained, &|seconds| bar.update(seconds))?;
            bar.finish();
            write_report(&report, json.as_deref())
        }
        Command::Eval { command } => cli_eval::run(command),
        Command::Export { policy, out, format } => {
            let source = thermoloco_core::policies::load(&policy)?;
            match format {
                ExportFormat::Safetensors => {
                    thermoloco_core::checkpoint::export_policy(&source, &out)?;
                }
                ExportFormat::Onnx | ExportFormat::Torchscript => {
                    match format {
                        ExportFormat::Onnx => export_onnx::export(&source, &out)?,
                        _ => export_torchscript::export(&source, &out)?,
                    }
                    let check = export_onnx::check_examples(&source, 8)?;
                    std::fs::write(out.join("check.json"), serde_json::to_vec(&check)?)?;
                }
            }
            println!("wrote {} (iteration {}, {} samples)", out.display(), source.meta.iteration, source.meta.samples);
            Ok(())
        }
        Command::Bench { command: BenchCommand::Ingest { actors, envs, rounds, json } } => {
            if actors == 0 || envs == 0 || rounds == 0 {
                bail!("--actors, --envs and --rounds must be at least 1");
            }
            let report = thermoloco_service::bench::run(&TrainConfig::laptop(), actors, envs, rounds)?;
            write_report(&report, json.as_deref())
        }
        Command::Bench {
            command: BenchCommand::Ppo { json, envs, steps_per_env, threads, compare_rsl_rl, python },
        } => bench_ppo(&json, &envs, steps_per_env, threads, compare_rsl_rl.then_some(python.as_str())),
    }
}
