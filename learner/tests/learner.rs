//! Learner behaviour users rely on: actors' pure-Rust forward pass equals tch's, resume is exact,
//! corrupted checkpoints are skipped, and PPO improves a small task.

use std::path::PathBuf;

use tch::nn::Module;
use tch::{Device, Kind, Tensor};
use thermoloco_actor::NominalPolicy;
use thermoloco_core::checkpoint;
use thermoloco_core::config::ValueNormalisation;
use thermoloco_train::networks::NominalNetworks;
use thermoloco_train::{pipeline, Runner, TrainConfig};

fn scratch(name: &str) -> PathBuf {
    let path = std::env::temp_dir().join(format!("thermoloco-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&path);
    path
}

fn smoke(run_dir: PathBuf) -> TrainConfig {
    let mut config = TrainConfig::smoke();
    config.run_dir = run_dir;
    config.threads = 1;
    config
}

#[test]
fn pure_rust_forward_pass_matches_tch() {
    let runner = Runner::new(smoke(scratch("forward")), None).unwrap();
    let networks: &NominalNetworks = runner.networks.nominal().unwrap();
    let policy: NominalPolicy = runner.export_policy().unwrap();
    tch::manual_seed(3);
    let batch = 37;
    let history = networks.sizes.policy.history_size as i64;
    let input = Tensor::randn([batch, history], (Kind::Float, Device::Cpu)) * 2.0;
    let values: Vec<f32> = Vec::try_from(input.view([-1])).unwrap();
    let output = policy.forward(&values, batch as usize);
    let (velocity, latent) = tch::no_grad(|| networks.encode(&input));
    let means = tch::no_grad(|| networks.action_mean(&input));
    for (name, rust, torch) in
        [("velocity", &output.velocity, velocity), ("latent", &output.latent, latent), ("mean", &output.mean, means)]
    {
        let torch: Vec<f32> = Vec::try_from(torch.contiguous().view([-1])).unwrap();
        let worst = rust.iter().zip(&torch).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{name}: pure Rust and tch differ by {worst}");
    }
}

fn weights_of(runner: &Runner) -> Vec<(String, Vec<f32>)> {
    let mut all: Vec<(String, Vec<f32>)> = runner
        .networks
        .actor_critic()
        .variables()
        .into_iter()
        .map(|(name, tensor)| (name, Vec::<f32>::try_from(tensor.detach().contiguous().view([-1])).unwrap()))
        .collect();
    all.sort_by(|left, right| left.0.cmp(&right.0));
    all
}

/// Runs 3 + 3 iterations with a resume between against 6 straight ones (envs rebuilt and reset
/// after iteration 3 exactly as a resume does) and checks both end in the same state.
fn assert_resume_is_bit_identical(name: &str, configure: impl Fn(&mut TrainConfig)) {
    let config_in = |run_dir: PathBuf| {
        let mut config = smoke(run_dir);
        configure(&mut config);
        config
    };
    let straight_dir = scratch(&format!("{name}-straight"));
    let mut straight = Runner::new(config_in(straight_dir.clone()), None).unwrap();
    straight.learn(3, |_| {}).unwrap();
    straight.reset_envs().unwrap();
    straight.learn(3, |_| {}).unwrap();

    let resumed_dir = scratch(&format!("{name}-resumed"));
    let mut first = Runner::new(config_in(resumed_dir.clone()), None).unwrap();
    first.learn(3, |_| {}).unwrap();
    drop(first);
    let found = checkpoint::latest(&resumed_dir).expect("a checkpoint after 3 iterations");
    assert_eq!(found.meta.iteration, 3);
    let mut resumed = Runner::new(config_in(resumed_dir.clone()), Some(found)).unwrap();
    resumed.learn(3, |_| {}).unwrap();

    assert_eq!(straight.iteration, resumed.iteration);
    assert_eq!(straight.curriculum, resumed.curriculum, "curriculum state differs");
    assert_eq!(straight.ppo.learning_rate, resumed.ppo.learning_rate);
    assert_eq!(straight.ppo.value_targets, resumed.ppo.value_targets, "value target statistics differ");
    assert!(weights_of(&straight) == weights_of(&resumed), "weights differ after resume");
    let _ = std::fs::remove_dir_all(straight_dir);
    let _ = std::fs::remove_dir_all(resumed_dir);
}

#[test]
fn three_plus_three_iterations_resume_bit_identically() {
    assert_resume_is_bit_identical("raw", |_| {});
}

#[test]
fn a_run_with_normalised_value_targets_resumes_bit_identically() {
    assert_resume_is_bit_identical("normalised", |config| config.ppo.value_normalisation = ValueNormalisation::Always);
}

#[test]
fn a_raw_returns_checkpoint_is_not_resumed_with_normalised_value_targets() {
    let run_dir = scratch("normalise-mismatch");
    let mut runner = Runner::new(smoke(run_dir.clone()), None).unwrap();
    runner.learn(1, |_| {}).unwrap();
    let found = checkpoint::latest(&run_dir).unwrap();
    assert_eq!(found.meta.value_targets, None, "a raw-returns run keeps no statistics");
    let mut config = smoke(run_dir.clone());
    config.ppo.value_normalisation = ValueNormalisation::Always;
    let error = Runner::new(config, Some(found)).err().expect("refused").to_string();
    assert!(error.contains("ppo.value_normalisation") && error.contains("raw returns"), "{error}");
    let _ = std::fs::remove_dir_all(run_dir);
}

#[test]
fn a_corrupted_checkpoint_is_skipped_for_the_previous_good_one() {
    let run_dir = scratch("corrupt");
    let mut runner = Runner::new(smoke(run_dir.clone()), None).unwrap();
    runner.learn(2, |_| {}).unwrap();
    let newest = checkpoint::folder(&run_dir).join("iter_0000002").join("weights.safetensors");
    let bytes = std::fs::read(&newest).unwrap();
    std::fs::write(&newest, &bytes[..bytes.len() / 2]).unwrap();
    let error = checkpoint::load(newest.parent().unwrap()).unwrap_err().to_string();
    assert!(error.contains("iter_0000002") && error.contains("checksum"), "{error}");
    let found = checkpoint::latest(&run_dir).expect("the previous checkpoint");
    assert_eq!(found.meta.iteration, 1);
    let _ = std::fs::remove_dir_all(run_dir);
}

#[test]
fn a_run_initialised_from_an_exported_policy_keeps_its_actor_and_learning_rate() {
    let source_dir = scratch("init-source");
    let mut source_runner = Runner::new(smoke(source_dir.clone()), None).unwrap();
    source_runner.learn(2, |_| {}).unwrap();
    let mut source = checkpoint::latest(&source_dir).unwrap();
    source.meta.learning_rate = 2.5e-5;
    let exported = checkpoint::export_policy(&source, &source_dir.join("exported")).unwrap();
    let run_dir = scratch("init-target");
    let mut config = smoke(run_dir.clone());
    config.seed = 7;
    let final_path = pipeline::run_stage(config, Some(&exported), Some(0), true, |_, _| {}).unwrap();
    let started = checkpoint::load(&final_path).unwrap();
    assert_eq!(started.meta.learning_rate, 2.5e-5, "fine-tuning starts from the source's learning rate");
    let acting = started.tensors.keys().filter(|name| name.starts_with("net.actor.") || *name == "net.std");
    for name in acting.chain(started.tensors.keys().filter(|name| name.starts_with("net.encoder."))) {
        assert_eq!(started.tensors[name].values, source.tensors[name].values, "{name} comes from the policy");
    }
    let critic: Vec<&String> = started.tensors.keys().filter(|name| name.starts_with("net.critic.")).collect();
    assert!(!critic.is_empty());
    assert!(
        critic.iter().any(|name| started.tensors[*name].values != source.tensors[*name].values),
        "an exported policy has no critic: the new run's critic is freshly initialised"
    );
    let _ = std::fs::remove_dir_all(source_dir);
    let _ = std::fs::remove_dir_all(run_dir);
}

#[test]
fn an_mtp_run_initialised_from_a_nominal_starts_with_its_weights_and_zero_temperature_weights() {
    use thermoloco_envs::{ObservationLayout, Stage};
    use thermoloco_train::widen::first_layer_columns;
    let source_dir = scratch("mtp-source");
    let mut source_runner = Runner::new(smoke(source_dir.clone()), None).unwrap();
    source_runner.learn(1, |_| {}).unwrap();
    let source = checkpoint::latest(&source_dir).unwrap();
    let run_dir = scratch("mtp-target");
    let config = pipeline::stage_config(&smoke(run_dir.clone()), pipeline::StageKind::MtpFinetune);
    let final_path = pipeline::run_stage(config, Some(&source.path), Some(0), true, |_, _| {}).unwrap();
    let started = checkpoint::load(&final_path).unwrap();
    assert_eq!(started.meta.stage, "mtp");
    let layers = first_layer_columns(&ObservationLayout::new(Stage::Nominal))
        .into_iter()
        .zip(first_layer_columns(&ObservationLayout::new(Stage::Mtp)));
    for ((name, nominal_columns), (_, mtp_columns)) in layers {
        let (from, to) = (&source.tensors[&format!("net.{name}")], &started.tensors[&format!("net.{name}")]);
        assert_eq!(to.shape, [from.shape[0], mtp_columns.len()], "{name}");
        for row in 0..from.shape[0] {
            for (target, column) in mtp_columns.iter().enumerate() {
                let value = to.values[row * mtp_columns.len() + target];
                match nominal_columns.iter().position(|candidate| candidate == column) {
                    Some(source_index) => assert_eq!(value, from.values[row * nominal_columns.len() + source_index]),
                    None => assert_eq!((column.block, value), ("motor_temperatures", 0.0), "{name}"),
                }
            }
        }
    }
    for name in ["net.actor.0.bias", "net.encoder.2.weight", "net.critic.2.weight", "net.std", "net.prototypes"] {
        assert_eq!(started.tensors[name].values, source.tensors[name].values, "{name} comes from the nominal");
    }
    let _ = std::fs::remove_dir_all(source_dir);
    let _ = std::fs::remove_dir_all(run_dir);
}

#[test]
fn residual_stage_starts_from_the_nominal_behaviour_and_matches_tch() {
    use thermoloco_actor::ResidualPolicy;
    use thermoloco_train::runner::StageNetworks;
    let nominal_dir = scratch("nominal-for-residual");
    let mut nominal = Runner::new(smoke(nominal_dir.clone()), None).unwrap();
    nominal.learn(1, |_| {}).unwrap();
    let mut config = smoke(scratch("residual"));
    config.env.stage = thermoloco_envs::Stage::Residual;
    config.residual.nominal_checkpoint = Some(checkpoint::folder(&nominal_dir).join("iter_0000001"));
    let runner = Runner::new(config, None).unwrap();
    let StageNetworks::Residual { frozen, networks, .. } = &runner.networks else { panic!("not a residual run") };
    // The frozen policy equals the nominal run's exported policy.
    let exported = nominal.export_policy().unwrap();
    let histories = vec![0.3f32; 4 * 270];
    assert_eq!(frozen.forward(&histories, 4).mean, exported.forward(&histories, 4).mean);
    // The residual's output layer starts at zero: a_res = 0 before training.
    let residual =
        ResidualPolicy::from_tensors(frozen.clone(), 73, 45, &[512, 256, 128], &networks.policy_tensors()).unwrap();
    let observations = vec![0.5f32; 4 * 73];
    let output = residual.forward(&histories, &observations, 4);
    assert!(output.mean.iter().all(|value| *value == 0.0));
    // The pure-Rust residual forward pass equals tch's once the output layer is non-zero.
    tch::no_grad(|| {
        for (_, mut tensor) in networks.vs.variables() {
            let noise = Tensor::randn(tensor.size(), (Kind::Float, Device::Cpu)) * 0.05;
            let _ = tensor.g_add_(&noise);
        }
    });
    let residual =
        ResidualPolicy::from_tensors(frozen.clone(), 73, 45, &[512, 256, 128], &networks.policy_tensors()).unwrap();
    let output = residual.forward(&histories, &observations, 4);
    let inputs = Tensor::from_slice(&output.inputs).view([4, 73]);
    let torch: Vec<f32> = Vec::try_from(tch::no_grad(|| networks.actor.forward(&inputs)).view([-1])).unwrap();
    let worst = output.mean.iter().zip(&torch).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "residual forward differs by {worst}");
    let _ = std::fs::remove_dir_all(nominal_dir);
}

#[test]
fn calibration_drives_a_residual_checkpoint_on_its_frozen_nominal() {
    use thermoloco_actor::ActingPolicy;
    use thermoloco_envs::calibration::{self, CalibrationScenario};
    use thermoloco_eval::{load_trained, PolicyDriver};
    use thermoloco_train::runner::StageNetworks;
    // Noise-free observations (the walking check reads the trained config's), so that the runs below
    // can be compared exactly: stage 2's extra observation noise would shift the envs' noise streams.
    let quiet = |run_dir: PathBuf| {
        let mut config = smoke(run_dir);
        config.env.observations.noise = false;
        config
    };
    let nominal_dir = scratch("nominal-for-calibration");
    let mut nominal = Runner::new(quiet(nominal_dir.clone()), None).unwrap();
    nominal.learn(1, |_| {}).unwrap();
    let nominal_path = checkpoint::folder(&nominal_dir).join("iter_0000001");
    let residual_checkpoint = |name: &str, perturb: bool| {
        let mut config = quiet(scratch(name));
        config.env.stage = thermoloco_envs::Stage::Residual;
        config.residual.nominal_checkpoint = Some(nominal_path.clone());
        let runner = Runner::new(config, None).unwrap();
        if perturb {
            let StageNetworks::Residual { networks, .. } = &runner.networks else { panic!("not a residual run") };
            tch::manual_seed(5);
            tch::no_grad(|| {
                for (_, mut tensor) in networks.vs.variables() {
                    let _ = tensor.g_add_(&(Tensor::randn(tensor.size(), (Kind::Float, Device::Cpu)) * 0.05));
                }
            });
        }
        runner.save_checkpoint().unwrap()
    };
    let scenario = CalibrationScenario { max_duration_s: 3.0, ..Default::default() };
    let heat = |path: &std::path::Path| {
        let (policy, trained) = load_trained(path).unwrap();
        let report = calibration::run_with(
            &scenario,
            &mut PolicyDriver { policy: &policy, trained: &trained, progress: &|_| {} },
        )
        .unwrap();
        (matches!(policy, ActingPolicy::Residual(_)), report.final_temperatures_c)
    };
    let (nominal_is_residual, nominal_heat) = heat(&nominal_path);
    let fresh_path = residual_checkpoint("residual-fresh", false);
    let (fresh_is_residual, fresh_heat) = heat(&fresh_path);
    assert!(!nominal_is_residual && fresh_is_residual);
    // A fresh residual (output layer at zero) adds nothing: the walk heats exactly as the nominal's.
    assert_eq!(fresh_heat, nominal_heat);
    // The walking check drives it the same way: a fresh residual walks exactly as its nominal.
    let check = thermoloco_eval::WalkCheck { robots: 2, duration_s: 3.0, ..Default::default() };
    let walk = |path: &std::path::Path| {
        let (policy, trained) = load_trained(path).unwrap();
        let report = thermoloco_eval::walk(&policy, &trained, &check).unwrap();
        (report.mean_speed_error, report.mean_speed, report.upright_fraction)
    };
    assert_eq!(walk(&fresh_path), walk(&nominal_path));
    // A non-zero residual's corrections reach the joints and change the heating.
    let perturbed_path = residual_checkpoint("residual-perturbed", true);
    let (_, perturbed_heat) = heat(&perturbed_path);
    assert_ne!(perturbed_heat, nominal_heat);
    assert!(perturbed_heat.iter().all(|value| value.is_finite() && *value > 29.0));
    for path in [nominal_dir, fresh_path, perturbed_path] {
        let _ = std::fs::remove_dir_all(path);
    }
}

#[test]
fn the_walking_check_fails_an_untrained_policy() {
    let run_dir = scratch("walk");
    let mut runner = Runner::new(smoke(run_dir.clone()), None).unwrap();
    runner.learn(1, |_| {}).unwrap();
    let (policy, trained) = thermoloco_eval::load_trained(&checkpoint::folder(&run_dir).join("iter_0000001")).unwrap();
    let check = thermoloco_eval::WalkCheck { robots: 4, duration_s: 4.0, ..Default::default() };
    let report = thermoloco_eval::walk(&policy, &trained, &check).unwrap();
    assert!(report.mean_speed_error.is_finite() && (0.0..=1.0).contains(&report.upright_fraction));
    // A policy that has not learned to walk cannot hold 0.5 m/s.
    assert!(!report.passed, "{report:?}");
    assert!(report.mean_speed_error > 0.1, "{report:?}");
    let _ = std::fs::remove_dir_all(run_dir);
}

#[test]
fn the_pipeline_runs_every_stage_and_resumes_where_it_stopped() {
    let run_dir = scratch("pipeline");
    let config = smoke(run_dir.clone());
    thermoloco_train::pipeline::run_all(&config, |_, _| {}).unwrap();
    let final_iteration = |stage: &str| checkpoint::latest(&run_dir.join(stage)).map(|found| found.meta.iteration);
    assert_eq!(final_iteration("nominal"), Some(6));
    assert_eq!(final_iteration("residual"), Some(6));
    assert_eq!(final_iteration("mtp"), Some(6));
    assert_eq!(final_iteration("mtp_finetune"), Some(3));
    let residual = checkpoint::latest(&run_dir.join("residual")).unwrap();
    assert_eq!(residual.meta.stage, "residual");
    assert!(
        residual.tensors.keys().any(|name| name.starts_with("frozen.encoder.")),
        "the frozen nominal travels with the residual checkpoint"
    );
    let finetune = checkpoint::latest(&run_dir.join("mtp_finetune")).unwrap();
    assert!(finetune.meta.config.env.thermal.reward_in_mtp);
    // A second call finds every stage done and trains nothing more.
    let mut iterations = 0;
    thermoloco_train::pipeline::run_all(&config, |_, _| iterations += 1).unwrap();
    assert_eq!(iterations, 0);
    let _ = std::fs::remove_dir_all(run_dir);
}

#[test]
fn the_shipped_policies_walk_as_their_provenance_says_on_a_few_robots() {
    // On 64 robots (RESULTS.md, section 9) `nlp` (the joint-loss nominal's iteration 2710; 2 robots:
    // error 0.071 m/s, yaw rate 0.024 rad/s) and `nlp-frictionless` pass the walking check; `default` tracks the
    // forward speed (error 0.089 m/s) but turns at 0.078 rad/s, above the check's 0.05 rad/s yaw
    // bound, so it does not pass; `ours` (the residual on the joint-loss nominal, section 14) passes
    // (2 robots: error 0.086 m/s, yaw rate 0.022 rad/s); `mtp`, which observes temperature, walks
    // and passes from 58 C (error 0.042 m/s, yaw rate 0.037 rad/s; from 30 C it walks at 0.23 m/s,
    // section 16). Their speed error and yaw rate are mostly a steady bias, so two robots show the
    // same, and a regression in the envs, the observation layout (the MTP's temperatures too) or the
    // actor's forward pass (the residual's on its frozen nominal too) shows up here.
    for (policy, motor_c, passes_yaw_bound) in [
        ("default", "30", false),
        ("nlp", "30", true),
        ("nlp-frictionless", "30", true),
        ("ours", "30", true),
        ("mtp", "58", true),
    ] {
        let dir = scratch(&format!("{policy}-walk"));
        std::fs::create_dir_all(&dir).unwrap();
        let json = dir.join("walk.json");
        let output = std::process::Command::new(env!("CARGO_BIN_EXE_thermoloco"))
            .args(["eval", "walk", "--policy", policy, "--robots", "2", "--motor-c", motor_c, "--json"])
            .arg(&json)
            .arg("--out")
            .arg(dir.join("results"))
            .output()
            .unwrap();
        assert!(output.status.success(), "{policy}: {}", String::from_utf8_lossy(&output.stderr));
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let error = report["mean_speed_error"].as_f64().unwrap();
        let upright = report["upright_fraction"].as_f64().unwrap();
        let terminations = report["terminations"].as_u64().unwrap();
        let yaw_rate = report["mean_abs_yaw_rate"].as_f64().unwrap();
        assert!(error.is_finite() && error >= 0.0 && (0.0..=1.0).contains(&upright), "{policy}: {report}");
        let passes = error < 0.1 && yaw_rate < 0.05 && terminations == 0 && upright >= 1.0;
        assert_eq!(report["passed"].as_bool().unwrap(), passes, "{policy}: {report}");
        assert!(error < 0.1 && terminations == 0 && upright >= 1.0, "{policy} no longer walks forward: {report}");
        assert_eq!(yaw_rate < 0.05, passes_yaw_bound, "{policy}'s yaw rate changed: {report}");
        assert_eq!(report["check"]["robots"].as_u64().unwrap(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn set_overrides_reach_the_printed_config_and_a_bad_one_names_its_field() {
    // An experiment's arm is its base config and one `--set`; `config show` prints what `train` reads.
    let show = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_thermoloco"))
            .args(["config", "show", "--preset", "smoke"])
            .args(extra)
            .output()
            .unwrap()
    };
    let base = show(&[]);
    let overridden =
        show(&["--set", "env.thermal.weighting=printed", "--set", "ppo.learning_rate_bounds=[1e-5, 1e-3]"]);
    assert!(base.status.success() && overridden.status.success(), "{}", String::from_utf8_lossy(&overridden.stderr));
    let parse =
        |output: &std::process::Output| TrainConfig::from_toml_str(&String::from_utf8_lossy(&output.stdout)).unwrap();
    let mut expected = parse(&base);
    expected.env.thermal.weighting = thermoloco_envs::thermal::ThermalWeighting::Printed;
    expected.ppo.learning_rate_bounds = [1e-5, 1e-3];
    assert_eq!(parse(&overridden), expected);
    let refused = show(&["--set", "ppo.learning_rate_boundz=[1e-5, 1e-3]"]);
    assert!(!refused.status.success());
    let message = String::from_utf8_lossy(&refused.stderr);
    assert!(message.contains("learning_rate_boundz") && message.contains("--set"), "{message}");
}

#[test]
fn recorded_actor_inputs_reproduce_the_means_the_actor_acted_with() {
    // PPO's old means and log-probabilities come from the actors' pure-Rust pass on the inputs they
    // saw; the update recomputes them with tch from the recorded inputs. Any difference (a history
    // recorded other than as acted on, around resets in particular) shows up as a KL before the
    // first step and biases every update.
    let mut runner = Runner::new(smoke(scratch("recorded-inputs")), None).unwrap();
    let steps = 60;
    let (rollout, _) = runner.source.collect(&runner.networks.policy_weights(0), steps, &runner.curriculum).unwrap();
    let networks: &NominalNetworks = runner.networks.nominal().unwrap();
    let count = (rollout.steps * rollout.envs) as i64;
    let histories = Tensor::from_slice(&rollout.histories).view([count, -1]);
    let means: Vec<f32> =
        Vec::try_from(tch::no_grad(|| networks.action_mean(&histories)).contiguous().view([-1])).unwrap();
    let worst =
        rollout.means.iter().zip(&means).map(|(acted, recomputed)| (acted - recomputed).abs()).fold(0.0f32, f32::max);
    let resets = rollout.dones.iter().filter(|done| **done == 1).count();
    assert!(resets > 0, "the rollout should cross at least one reset");
    assert!(worst < 1e-5, "recomputed means differ from the acted ones by {worst} ({resets} resets)");
}

#[test]
fn the_long_horizon_walk_times_the_first_overheat_of_each_robot() {
    use thermoloco_eval::long_horizon::{self, LongHorizon};
    let (policy, trained) = thermoloco_eval::load_trained(std::path::Path::new("default")).unwrap();
    let walk = |motor_c: f32| {
        let scenario = LongHorizon { robots: 4, duration_s: 10.0, motor_c, ..LongHorizon::default() };
        let mut seconds = 0;
        let never = || false;
        let mut progress = |units: u64| seconds += units;
        let mut control = thermoloco_eval::scenario::Control::new(2, &never, &mut progress);
        let report = long_horizon::run(&policy, &trained, &scenario, &mut control).unwrap();
        assert_eq!(seconds, 10, "one unit of progress per second walked");
        report
    };
    // From 20 C no motor gets near 60 C in 10 s.
    let cold = walk(20.0);
    assert_eq!(cold.overheated, 0, "{cold:?}");
    assert!(cold.robots.iter().all(|robot| (20.0..40.0).contains(&robot.peak_c)), "{cold:?}");
    assert_eq!(cold.overheated_by_minute, vec![0.0]);
    assert_eq!(cold.mean_hottest_c_every_10s.len(), 1);
    // From 60.5 C every robot's first overheat is its first policy step (20 ms), the median too.
    let hot = walk(60.5);
    assert_eq!(hot.overheated, 4, "{hot:?}");
    for robot in &hot.robots {
        assert!(robot.first_overheat_s.is_some_and(|time| time <= 0.021), "{robot:?}");
        assert!(robot.peak_c >= 60.4 && robot.overheated_motor.is_some(), "{robot:?}");
    }
    assert!(hot.median_first_overheat_s.is_some_and(|time| time <= 0.021), "{hot:?}");
    assert_eq!(hot.overheated_by_minute, vec![1.0]);
    // From 59.9 C (ambient 0 to 35 C) some motors heat past 60 C and some cool: a robot counts as
    // overheated exactly when its peak passed 60 C.
    let edge = walk(59.9);
    for robot in &edge.robots {
        assert_eq!(robot.first_overheat_s.is_some(), robot.peak_c > 60.0, "{robot:?}");
    }
}
