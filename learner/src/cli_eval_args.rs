//! The flags of `thermoloco eval`'s commands and the requests they make; `eval sweep`, which runs
//! in process over a run's checkpoints.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use thermoloco_proto::v1::{EvaluateRequest, EvaluationParameters};

/// Where the evaluator is (default: one started on loopback by this command).
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct ServerArgs {
    /// Evaluator URL, e.g. http://evaluator:50052 (default: an evaluator on loopback in this process).
    #[arg(long)]
    pub server: Option<String>,
    /// Bearer token of --server; or THERMOLOCO_TOKEN.
    #[arg(long, env = "THERMOLOCO_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// File holding the token of --server.
    #[arg(long, env = "THERMOLOCO_TOKEN_FILE")]
    pub token_file: Option<PathBuf>,
    /// PEM certificate to trust for an https:// --server.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// Name the server's certificate is issued for (default: the URL's host).
    #[arg(long)]
    pub tls_domain: Option<String>,
}

/// Where an evaluation runs and where its results go (every scenario command).
#[derive(clap::Args, Debug)]
pub(crate) struct OutputArgs {
    #[command(flatten)]
    pub server: ServerArgs,
    /// Results folder (default eval-results/<id>-<scenario>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where to write the JSON report too (walk, long-horizon: the policy's report; others: result.json).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a replay of the evaluation (a rerun recording: `rerun FILE`) to FILE; needs an evaluator
    /// built with the `replay` feature (this binary: `cargo build --release --features replay`).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Robots of each run the replay records (at least 1, at most the evaluator's `MAX_REPLAY_ROBOTS`).
    #[arg(long, default_value_t = 1,
        value_parser = clap::value_parser!(u32).range(1..=i64::from(thermoloco_eval::service::MAX_REPLAY_ROBOTS)))]
    pub record_robots: u32,
}

/// The walking check's robots, command and seed (`eval walk` and `eval sweep`).
#[derive(clap::Args, Debug)]
pub(crate) struct CheckArgs {
    /// Robots.
    #[arg(long, default_value_t = 64)]
    robots: u32,
    /// Forward command, m/s.
    #[arg(long, default_value_t = 0.5)]
    speed: f32,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Options of `eval walk`.
#[derive(clap::Args, Debug)]
pub(crate) struct WalkArgs {
    /// Checkpoint folder of a nominal, MTP or residual policy, or a shipped name (`thermoloco eval
    /// policies` lists them); with --server, a name the evaluator lists.
    #[arg(long)]
    policy: String,
    #[command(flatten)]
    check: CheckArgs,
    /// Terrain: flat, nearly_flat, stairs_course, slope_course.
    #[arg(long, default_value = "flat")]
    terrain: String,
    /// Base height at the start, m (default: standing on the ground in the default pose, no drop).
    #[arg(long)]
    spawn_height: Option<f32>,
    /// Every motor's temperature at the start, C (ambient 25 C; a residual policy reacts to it).
    #[arg(long, default_value_t = 30.0)]
    motor_c: f32,
    #[command(flatten)]
    pub output: OutputArgs,
}

impl WalkArgs {
    /// The request.
    pub fn request(&self) -> EvaluateRequest {
        EvaluateRequest {
            scenario: "walk".to_string(),
            policies: vec![self.policy.clone()],
            seed: self.check.seed,
            parameters: Some(EvaluationParameters {
                robots: Some(self.check.robots),
                speed: Some(self.check.speed),
                motor_c: Some(self.motor_c),
                terrains: vec![self.terrain.clone()],
                spawn_height_m: self.spawn_height,
                ..Default::default()
            }),
        }
    }
}

/// Options of `eval long-horizon`.
#[derive(clap::Args, Debug)]
pub(crate) struct LongHorizonArgs {
    /// Checkpoint folder of a nominal, MTP or residual policy, or a shipped name (`thermoloco eval
    /// policies` lists them).
    #[arg(long)]
    policy: String,
    /// Robots.
    #[arg(long, default_value_t = 64)]
    robots: u32,
    /// Walk duration, s.
    #[arg(long, default_value_t = 800.0)]
    duration_s: f32,
    /// Seconds between command draws.
    #[arg(long, default_value_t = 30.0)]
    command_interval_s: f32,
    /// Every motor's temperature at the start, C.
    #[arg(long, default_value_t = 20.0)]
    motor_c: f32,
    /// Largest |forward command|, m/s (commands are drawn in [-max, max]).
    #[arg(long, default_value_t = 2.0)]
    max_vx: f32,
    /// Largest |lateral command|, m/s.
    #[arg(long, default_value_t = 1.0)]
    max_vy: f32,
    /// Largest |yaw-rate command|, rad/s.
    #[arg(long, default_value_t = 2.0)]
    max_yaw: f32,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    pub output: OutputArgs,
}

impl LongHorizonArgs {
    /// The request.
    pub fn request(&self) -> EvaluateRequest {
        EvaluateRequest {
            scenario: "long_horizon".to_string(),
            policies: vec![self.policy.clone()],
            seed: self.seed,
            parameters: Some(EvaluationParameters {
                robots: Some(self.robots),
                duration_s: Some(self.duration_s),
                command_interval_s: Some(self.command_interval_s),
                motor_c: Some(self.motor_c),
                max_lin_vel_x: Some(self.max_vx),
                max_lin_vel_y: Some(self.max_vy),
                max_ang_vel_yaw: Some(self.max_yaw),
                ..Default::default()
            }),
        }
    }
}

/// Options of `eval step-commands`.
#[derive(clap::Args, Debug)]
pub(crate) struct StepArgs {
    /// Policies to compare (repeat the flag): shipped names, checkpoint folders, or with --server names it lists.
    #[arg(long = "policy", required = true)]
    policies: Vec<String>,
    /// Robots per start temperature.
    #[arg(long, default_value_t = 16)]
    robots: u32,
    /// Start temperatures, C (repeat the flag; default 30 and 58).
    #[arg(long = "start-c")]
    start_c: Vec<f32>,
    /// Holding the step, s.
    #[arg(long, default_value_t = 4.0)]
    hold_s: f32,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    pub output: OutputArgs,
}

impl StepArgs {
    /// The request.
    pub fn request(&self) -> anyhow::Result<EvaluateRequest> {
        Ok(EvaluateRequest {
            scenario: "step_commands".to_string(),
            policies: self.policies.clone(),
            seed: self.seed,
            parameters: Some(EvaluationParameters {
                robots: Some(self.robots),
                duration_s: Some(self.hold_s),
                start_temperatures_c: self.start_c.clone(),
                ..Default::default()
            }),
        })
    }
}

/// Options of `eval terrain-trials`.
#[derive(clap::Args, Debug)]
pub(crate) struct TrialsArgs {
    /// Policies to compare (repeat the flag): shipped names, checkpoint folders, or with --server names it lists.
    #[arg(long = "policy", required = true)]
    policies: Vec<String>,
    /// Trials per course per start temperature (the paper's 300).
    #[arg(long, default_value_t = 300)]
    trials: u32,
    /// Courses (repeat the flag; default stairs_course and slope_course).
    #[arg(long = "terrain")]
    terrains: Vec<String>,
    /// Start temperatures, C (repeat the flag; default 30, 50 and 58).
    #[arg(long = "start-c")]
    start_c: Vec<f32>,
    /// Payload, kg.
    #[arg(long, default_value_t = 3.0)]
    payload_kg: f32,
    /// Forward command, m/s.
    #[arg(long, default_value_t = 1.0)]
    speed: f32,
    /// How the yaw command is set: `held` at zero (the policy alone keeps the course) or `lane`
    /// (the long course's lane controller steers to the spawn line).
    #[arg(long, default_value = "held", value_parser = ["held", "lane"])]
    steering: String,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    pub output: OutputArgs,
}

impl TrialsArgs {
    /// The request.
    pub fn request(&self) -> anyhow::Result<EvaluateRequest> {
        Ok(EvaluateRequest {
            scenario: "terrain_trials".to_string(),
            policies: self.policies.clone(),
            seed: self.seed,
            parameters: Some(EvaluationParameters {
                trials: Some(self.trials),
                terrains: self.terrains.clone(),
                start_temperatures_c: self.start_c.clone(),
                payload_kg: Some(self.payload_kg),
                speed: Some(self.speed),
                steering: Some(self.steering.clone()),
                ..Default::default()
            }),
        })
    }
}

/// Options of `eval long-course`.
#[derive(clap::Args, Debug)]
pub(crate) struct CourseArgs {
    /// Policies to compare (repeat the flag): shipped names, checkpoint folders, or with --server names it lists.
    #[arg(long = "policy", required = true)]
    policies: Vec<String>,
    /// Robots per policy.
    #[arg(long, default_value_t = 8)]
    robots: u32,
    /// Course length, m (the paper's 650).
    #[arg(long, default_value_t = 650.0)]
    length_m: f32,
    /// Forward command, m/s.
    #[arg(long, default_value_t = 1.0)]
    speed: f32,
    /// Payload, kg.
    #[arg(long, default_value_t = 3.0)]
    payload_kg: f32,
    /// Every motor's temperature at the start, C.
    #[arg(long, default_value_t = 30.0)]
    motor_c: f32,
    /// Longest walk, s (default: twice the course at the commanded speed).
    #[arg(long)]
    time_limit_s: Option<f32>,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    pub output: OutputArgs,
}

impl CourseArgs {
    /// The request.
    pub fn request(&self) -> EvaluateRequest {
        EvaluateRequest {
            scenario: "long_course".to_string(),
            policies: self.policies.clone(),
            seed: self.seed,
            parameters: Some(EvaluationParameters {
                robots: Some(self.robots),
                course_length_m: Some(self.length_m),
                speed: Some(self.speed),
                payload_kg: Some(self.payload_kg),
                motor_c: Some(self.motor_c),
                duration_s: self.time_limit_s,
                ..Default::default()
            }),
        }
    }
}

/// Options of `eval sweep`.
#[derive(clap::Args, Debug)]
pub(crate) struct SweepArgs {
    /// Run folder (its checkpoints/ are checked).
    #[arg(long)]
    run_dir: PathBuf,
    #[command(flatten)]
    check: CheckArgs,
    /// Check every checkpoint instead of stopping at the first pass.
    #[arg(long)]
    all: bool,
    /// Check every this many checkpoints.
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// Where to write the JSON rows.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// `eval sweep`: the walking check over a run's checkpoints, in process.
pub(crate) fn eval_sweep(args: &SweepArgs) -> anyhow::Result<()> {
    if args.check.robots == 0 || args.stride == 0 {
        bail!("--robots and --stride must be at least 1");
    }
    let check = thermoloco_eval::walk::WalkCheck {
        robots: args.check.robots as usize,
        speed: args.check.speed,
        seed: args.check.seed,
        ..Default::default()
    };
    let rows = thermoloco_eval::walk::sweep(&args.run_dir, &check, args.all, args.stride, |row| {
        println!(
            "iteration {:>6} | {:>9} samples | {:>7.0} s | speed error {:.3} m/s | mean speed {:.3} m/s | terminations {} | upright {:.3} | {}",
            row.iteration,
            row.samples,
            row.wall_time_s,
            row.report.mean_speed_error,
            row.report.mean_speed,
            row.report.terminations,
            row.report.upright_fraction,
            if row.report.passed { "PASS" } else { "fail" }
        );
    })?;
    match rows.iter().find(|row| row.report.passed) {
        Some(row) => {
            println!("first pass: iteration {} at {:.0} s, {} samples", row.iteration, row.wall_time_s, row.samples)
        }
        None => println!("no checkpoint passes the walking check"),
    }
    write_rows(&rows, args.json.as_deref())
}

fn write_rows(rows: &[thermoloco_eval::SweepRow], json: Option<&Path>) -> anyhow::Result<()> {
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(rows)?;
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
