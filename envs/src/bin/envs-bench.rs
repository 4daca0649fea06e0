//! Env throughput benchmark: policy steps/s (4 physics substeps + height scan + observations + rewards)
//! for 1 and 2 threads, flat and the rough grid, N = 64, 256, 1024, resident memory per env, and, with
//! `--mujoco-model`, the same robot and protocol in MuJoCo's C rollout in the same run.
//!
//! `cargo run --release -p thermoloco-envs --bin envs-bench -- --json FILE [--mujoco-model PATH]
//! [--robots-per-world 16,1]`

use std::io::Write;
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context};
use clap::Parser;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde_json::{json, Map, Value};
use thermoloco_envs::terrain::{TerrainConfig, TerrainKind};
use thermoloco_envs::{EnvConfig, VecEnv};

const MUJOCO_SCRIPT: &str = include_str!("../../bench/mujoco_rollout.py");

/// Command-line arguments.
#[derive(Parser, Debug)]
#[command(about = "rapier env throughput, optionally side by side with MuJoCo")]
struct Args {
    /// Where to write the JSON report.
    #[arg(long)]
    json: PathBuf,
    /// MuJoCo Menagerie A1 XML; when given, MuJoCo runs the same protocol in the same run.
    #[arg(long)]
    mujoco_model: Option<PathBuf>,
    /// Timed policy steps per measurement.
    #[arg(long, default_value_t = 100)]
    steps: usize,
    /// Env counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "64,256,1024")]
    sizes: Vec<usize>,
    /// Thread counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Terrains to measure (`flat`, `rough`).
    #[arg(long, value_delimiter = ',', default_value = "flat,rough")]
    terrains: Vec<String>,
    /// Robots per rapier world to measure (`sim.robots_per_world`); the first gives the report's
    /// headline keys (and the ratios to MuJoCo), every one its `_w{R}` keys.
    #[arg(long, value_delimiter = ',', default_value = "16,1")]
    robots_per_world: Vec<usize>,
    /// Python interpreter with the `mujoco` package.
    #[arg(long, default_value = "python3")]
    python: String,
    /// The joint losses on both sides: rapier's `sim.joint_losses` and Menagerie's damping and
    /// frictionloss kept in MuJoCo (without it both are frictionless).
    #[arg(long)]
    joint_losses: bool,
}

fn rough_grid() -> TerrainConfig {
    TerrainConfig { kind: TerrainKind::Grid, border_m: 5.0, ..TerrainConfig::default() }
}

fn resident_bytes() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    let pages: u64 = statm.split_whitespace().nth(1).and_then(|value| value.parse().ok()).unwrap_or(0);
    pages * 4096
}

/// Policy steps per second of `num_envs` random-action envs on `threads` threads.
fn measure(
    terrain: &TerrainConfig,
    num_envs: usize,
    threads: usize,
    steps: usize,
    robots_per_world: usize,
    joint_losses: bool,
) -> anyhow::Result<f64> {
    let mut config = EnvConfig { num_envs, terrain: terrain.clone(), ..EnvConfig::default() };
    config.sim.robots_per_world = robots_per_world;
    config.sim.joint_losses = joint_losses;
    let mut envs = VecEnv::new(config, threads)?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let normal = Normal::new(0.0f32, 1.0)?;
    let batches: Vec<Vec<f32>> =
        (0..steps + 10).map(|_| (0..num_envs * 12).map(|_| normal.sample(&mut rng)).collect()).collect();
    for actions in &batches[..10] {
        envs.step(actions, None)?;
    }
    let start = Instant::now();
    for actions in &batches[10..] {
        envs.step(actions, None)?;
    }
    Ok((num_envs * steps) as f64 / start.elapsed().as_secs_f64())
}

/// Seconds per env of one thermal update (RMS torques -> heat inputs -> interpolated ZOH step).
fn thermal_update_seconds(updates: usize) -> f64 {
    use thermoloco_envs::thermal::{MotorThermalState, ThermalModel};
    let model = ThermalModel::a1();
    let mut states: Vec<MotorThermalState> = (0..64).map(|_| MotorThermalState::new(25.0)).collect();
    let torques: Vec<f32> = (0..12).map(|index| 3.0 + index as f32).collect();
    let speeds = [2.0f32; 12];
    let start = Instant::now();
    for round in 0..updates / 64 {
        for state in &mut states {
            for _ in 0..4 {
                state.accumulate(&torques, &speeds);
            }
            state.advance(&model, 0.01 * (round % 200) as f32, 0.0);
        }
    }
    std::hint::black_box(&states);
    start.elapsed().as_secs_f64() / (updates / 64 * 64) as f64
}

fn memory_per_env(terrain: &TerrainConfig) -> anyhow::Result<(f64, f64)> {
    let before = resident_bytes();
    let small = VecEnv::new(EnvConfig { num_envs: 64, terrain: terrain.clone(), ..EnvConfig::default() }, 1)?;
    let with_small = resident_bytes();
    let large = VecEnv::new(EnvConfig { num_envs: 1088, terrain: terrain.clone(), ..EnvConfig::default() }, 1)?;
    let with_large = resident_bytes();
    drop((small, large));
    let per_env = (with_large.saturating_sub(with_small)) as f64 / 1088.0;
    let shared = (with_small.saturating_sub(before)) as f64 - 64.0 * per_env;
    Ok((per_env, shared.max(0.0)))
}

fn write_heightfield(terrain: &TerrainConfig, path: &std::path::Path) -> anyhow::Result<String> {
    let built = thermoloco_envs::terrain::Terrain::build(terrain)?;
    let grid = built.grid.as_ref().context("the rough terrain has a grid")?;
    let mut bytes = Vec::with_capacity(12 + 4 * grid.heights.len());
    bytes.extend((grid.nx as u32).to_le_bytes());
    bytes.extend((grid.ny as u32).to_le_bytes());
    bytes.extend(grid.scale.to_le_bytes());
    for height in &grid.heights {
        bytes.extend(height.to_le_bytes());
    }
    std::fs::write(path, bytes)?;
    // Spawn origins of the first 64 tiles, as the rapier envs use them.
    let origins: Vec<String> = (0..64)
        .map(|index| {
            let origin = built.origin(index % built.num_levels(), index / built.num_levels());
            format!("{}:{}:{}", origin[0], origin[1], origin[2])
        })
        .collect();
    Ok(origins.join(","))
}

fn run_mujoco(
    args: &Args,
    model: &std::path::Path,
    hfield: Option<(&std::path::Path, &str)>,
    lite: bool,
) -> anyhow::Result<f64> {
    let dir = std::env::temp_dir().join(format!("thermoloco-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let script = dir.join("mujoco_rollout.py");
    std::fs::File::create(&script)?.write_all(MUJOCO_SCRIPT.as_bytes())?;
    let mut command = Command::new(&args.python);
    command.arg(&script).arg("--model").arg(model).arg("--nbatch").arg("64").arg("--steps").arg(args.steps.to_string());
    if let Some((path, origins)) = hfield {
        command.arg("--hfield").arg(path).arg("--origins").arg(origins);
    }
    if lite {
        command.arg("--lite");
    }
    if args.joint_losses {
        command.arg("--joint-losses");
    }
    let output = command.env("OMP_NUM_THREADS", "1").output().context("cannot start python for the MuJoCo side")?;
    if !output.status.success() {
        bail!("mujoco rollout failed: {}", String::from_utf8_lossy(&output.stderr));
    }
    let line = String::from_utf8_lossy(&output.stdout);
    let value: Value = serde_json::from_str(line.trim()).context("mujoco rollout printed no JSON")?;
    value["policy_steps_per_s"].as_f64().context("no policy_steps_per_s in the mujoco output")
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let mut report = Map::new();
    report.insert("joint_losses".into(), json!(args.joint_losses));
    let terrains = [("flat", TerrainConfig::flat()), ("rough", rough_grid())];
    for (name, terrain) in terrains.iter().filter(|(name, _)| args.terrains.iter().any(|wanted| wanted == name)) {
        for threads in &args.threads {
            for size in &args.sizes {
                for (index, per_world) in args.robots_per_world.iter().enumerate() {
                    let rate = measure(terrain, *size, *threads, args.steps, *per_world, args.joint_losses)?;
                    println!(
                        "rapier {name} N={size} threads={threads} robots/world={per_world}: {rate:.0} policy steps/s"
                    );
                    report.insert(
                        format!("rapier_{name}_steps_per_s_{threads}t_n{size}_w{per_world}"),
                        json!(rate.round()),
                    );
                    if index > 0 {
                        continue;
                    }
                    report.insert(format!("rapier_{name}_steps_per_s_{threads}t_n{size}"), json!(rate.round()));
                    if *size == 64 {
                        report.insert(format!("rapier_{name}_steps_per_s_{threads}t"), json!(rate.round()));
                    }
                }
            }
        }
    }
    let thermal = thermal_update_seconds(640_000);
    report.insert("thermal_update_seconds_per_env".into(), json!(thermal));
    for name in ["flat", "rough"] {
        if let Some(rate) = report.get(&format!("rapier_{name}_steps_per_s_1t")).and_then(Value::as_f64) {
            let share = thermal * rate;
            println!("thermal update: {:.2} us per env, {:.2} % of a {name} env step", thermal * 1e6, share * 100.0);
            report.insert(format!("thermal_share_of_{name}_env_step"), json!((share * 1e4).round() / 1e4));
        }
    }
    let (per_env, shared) = memory_per_env(&rough_grid())?;
    println!("memory: {:.0} KB per env, {:.1} MB shared (terrain)", per_env / 1024.0, shared / 1048576.0);
    report.insert("memory_per_env_bytes".into(), json!(per_env.round()));
    report.insert("memory_shared_terrain_bytes".into(), json!(shared.round()));

    if let Some(model) = &args.mujoco_model {
        let hfield_path = std::env::temp_dir().join(format!("thermoloco-hfield-{}.bin", std::process::id()));
        let origins = write_heightfield(&rough_grid(), &hfield_path)?;
        for (lite, suffix) in [(false, ""), (true, "_lite")] {
            let flat = run_mujoco(&args, model, None, lite)?;
            let rough = run_mujoco(&args, model, Some((&hfield_path, &origins)), lite)?;
            println!("mujoco{suffix}: flat {flat:.0}, rough {rough:.0} policy steps/s (64 robots, 1 thread)");
            report.insert(format!("mujoco{suffix}_flat_steps_per_s_1t"), json!(flat.round()));
            report.insert(format!("mujoco{suffix}_rough_steps_per_s_1t"), json!(rough.round()));
            for (name, reference) in [("flat", flat), ("rough", rough)] {
                let ours = report.get(&format!("rapier_{name}_steps_per_s_1t")).and_then(Value::as_f64).unwrap_or(0.0);
                report.insert(format!("ratio{suffix}_{name}_1t"), json!((ours / reference * 1000.0).round() / 1000.0));
            }
        }
        std::fs::remove_file(&hfield_path).ok();
    }
    let text = serde_json::to_string_pretty(&Value::Object(report))?;
    std::fs::write(&args.json, &text).with_context(|| format!("cannot write {}", args.json.display()))?;
    println!("{text}");
    Ok(())
}
