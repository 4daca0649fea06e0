//! `thermoloco eval`: the walking check, its sweep over a run's checkpoints, and the paper's
//! long-horizon walk, each against a trained policy of any stage.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Subcommand;

/// Runs one `eval` command.
pub(crate) fn run(command: EvalCommand) -> anyhow::Result<()> {
    match command {
        EvalCommand::Walk(args) => eval_walk(&args),
        EvalCommand::Sweep { run_dir, check, all, stride, json } => {
            eval_sweep(&run_dir, check.robots, check.speed, check.seed, all, stride, json.as_deref())
        }
        EvalCommand::LongHorizon(args) => eval_long_horizon(&args),
    }
}

/// The walking check's robots, command and seed (`eval walk` and `eval sweep`).
#[derive(clap::Args, Debug)]
pub(crate) struct CheckArgs {
    /// Robots.
    #[arg(long, default_value_t = 64)]
    robots: usize,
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
    /// Checkpoint folder of a nominal, MTP or residual policy, or a shipped one: `default` (flat) or `nlp` (terrain).
    #[arg(long)]
    policy: PathBuf,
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
    /// Where to write the JSON report.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// `thermoloco eval`: evaluations of a trained policy.
#[derive(Subcommand, Debug)]
pub(crate) enum EvalCommand {
    /// The walking check: robots standing on flat ground, commanded forward for 20 s.
    Walk(WalkArgs),
    /// The walking check on a run's checkpoints, oldest first, up to the first that passes: when a
    /// run first walked (wall time, samples).
    Sweep {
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
    },
    /// The paper's long-horizon walk: 800 s on nearly flat ground from 20 C motors, the training
    /// randomisation, new commands every 30 s; when each robot's first motor passes 60 C.
    LongHorizon(LongHorizonArgs),
}

/// Options of `eval long-horizon`.
#[derive(clap::Args, Debug)]
pub(crate) struct LongHorizonArgs {
    /// Checkpoint folder of a nominal, MTP or residual policy, or a shipped one (`default`, `nlp`).
    #[arg(long)]
    policy: PathBuf,
    /// Robots.
    #[arg(long, default_value_t = 64)]
    robots: usize,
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
    /// Where to write the JSON report (every robot's walk).
    #[arg(long)]
    json: Option<PathBuf>,
}

fn eval_walk(args: &WalkArgs) -> anyhow::Result<()> {
    use thermoloco_envs::terrain::TerrainKind;
    if args.spawn_height.is_some_and(|height| !(height.is_finite() && (0.1..=2.0).contains(&height))) {
        bail!("--spawn-height must be between 0.1 and 2 m");
    }
    check_motor_c(args.motor_c)?;
    let terrain = match args.terrain.as_str() {
        "flat" => TerrainKind::Flat,
        "nearly_flat" => TerrainKind::NearlyFlat,
        "stairs_course" => TerrainKind::StairsCourse,
        "slope_course" => TerrainKind::SlopeCourse,
        other => bail!("unknown --terrain `{other}` (flat, nearly_flat, stairs_course, slope_course)"),
    };
    if args.check.robots == 0 {
        bail!("--robots must be at least 1");
    }
    let (loaded, trained) = thermoloco_eval::load_trained(&args.policy)?;
    let check = thermoloco_eval::walk::WalkCheck {
        robots: args.check.robots,
        speed: args.check.speed,
        seed: args.check.seed,
        terrain,
        spawn_height_m: args.spawn_height,
        motor_c: args.motor_c,
        ..Default::default()
    };
    let report = thermoloco_eval::walk::walk(&loaded, &trained, &check)?;
    crate::write_report(&report, args.json.as_deref())?;
    Ok(())
}

fn eval_sweep(
    run_dir: &std::path::Path,
    robots: usize,
    speed: f32,
    seed: u64,
    all: bool,
    stride: usize,
    json: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    if robots == 0 || stride == 0 {
        bail!("--robots and --stride must be at least 1");
    }
    let check = thermoloco_eval::walk::WalkCheck { robots, speed, seed, ..Default::default() };
    let rows = thermoloco_eval::walk::sweep(run_dir, &check, all, stride, |row| {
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
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(&rows)?;
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

fn check_motor_c(motor_c: f32) -> anyhow::Result<()> {
    if !(motor_c.is_finite() && (-20.0..=120.0).contains(&motor_c)) {
        bail!("--motor-c must be between -20 and 120 C");
    }
    Ok(())
}

fn eval_long_horizon(args: &LongHorizonArgs) -> anyhow::Result<()> {
    if args.robots == 0 {
        bail!("--robots must be at least 1");
    }
    for (flag, value) in [("--duration-s", args.duration_s), ("--command-interval-s", args.command_interval_s)] {
        if !(value.is_finite() && value > 0.0) {
            bail!("{flag} must be a positive number of seconds, got {value}");
        }
    }
    for (flag, value) in [("--max-vx", args.max_vx), ("--max-vy", args.max_vy), ("--max-yaw", args.max_yaw)] {
        if !(value.is_finite() && value >= 0.0) {
            bail!("{flag} must be zero or more, got {value}");
        }
    }
    check_motor_c(args.motor_c)?;
    let (loaded, trained) = thermoloco_eval::load_trained(&args.policy)?;
    let scenario = thermoloco_eval::long_horizon::LongHorizon {
        robots: args.robots,
        duration_s: args.duration_s,
        command_interval_s: args.command_interval_s,
        motor_c: args.motor_c,
        max_lin_vel_x: args.max_vx,
        max_lin_vel_y: args.max_vy,
        max_ang_vel_yaw: args.max_yaw,
        seed: args.seed,
    };
    let report = thermoloco_eval::long_horizon::run(&loaded, &trained, &scenario, |seconds| {
        if (seconds.round() as u32) % 60 == 0 {
            eprintln!("walked {seconds:.0} s of {:.0}", args.duration_s);
        }
    })?;
    let text = serde_json::to_string_pretty(&report)?;
    if let Some(path) = &args.json {
        std::fs::write(path, &text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let median = report.median_first_overheat_s.map_or("after the walk".to_string(), |time| format!("{time:.0} s"));
    println!(
        "{} robots: {} overheated, {} fell; median first overheat {median}; overheated by minute {:?}; tracking error {:.3} m/s",
        report.robots.len(),
        report.overheated,
        report.fell,
        report.overheated_by_minute.iter().map(|share| (share * 100.0).round() / 100.0).collect::<Vec<_>>(),
        report.mean_lin_vel_error
    );
    Ok(())
}
