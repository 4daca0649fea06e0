//! Thermal model in the loop (issue: thermal): the calibration target, and the residual and MTP
//! stages' observations carrying the temperatures.

use thermoloco_envs::calibration::{self, CalibrationScenario};
use thermoloco_envs::config::RandomizationConfig;
use thermoloco_envs::terrain::{TerrainConfig, TerrainKind};
use thermoloco_envs::thermal::ThermalConfig;
use thermoloco_envs::{EnvConfig, Stage, VecEnv};

#[test]
fn calibration_scenario_meets_the_papers_hardware_targets() {
    let report = calibration::run(&CalibrationScenario::default()).unwrap();
    let seconds = report.seconds_to_60c.expect("a motor must reach 60 C within 10 min");
    assert!((240.0..=360.0).contains(&seconds), "60 C after {seconds} s, target 5 min +- 1 min");
    assert!(report.hottest_motor.ends_with("_calf"), "hottest motor {} is not a knee", report.hottest_motor);
    assert!((report.mean_speed_m_s - 1.0).abs() < 0.15, "walked at {} m/s", report.mean_speed_m_s);
    for constant in &report.cooling_time_constants_s {
        assert!((600.0..=1800.0).contains(constant), "cooling time constant {constant} s outside 10-30 min");
    }
}

/// The nominal trained under the joint losses, on which their thermal calibration was set.
const LOSSY_NOMINAL: &str = "learner/checkpoints/nlp-joint-losses/iter_0001040";

#[test]
fn under_the_joint_losses_the_calibrated_model_heats_the_lossy_nominal_as_the_hardware() {
    // `thermoloco calibrate` walks the policy in the physics it was trained in (joint losses on),
    // where the thermal file's `with_joint_losses` torque constant applies.
    let json = std::env::temp_dir().join(format!("thermoloco-lossy-calibration-{}.json", std::process::id()));
    let output = std::process::Command::new(thermoloco_tests::binary("thermoloco"))
        .args(["calibrate", "--policy"])
        .arg(thermoloco_tests::workspace().join(LOSSY_NOMINAL))
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    std::fs::remove_file(&json).unwrap();
    assert_eq!(report["scenario"]["joint_losses"], true, "{report}");
    assert!(report["terminated_s"].is_null(), "{report}");
    let seconds = report["seconds_to_60c"].as_f64().expect("a motor passes 60 C");
    assert!((240.0..=360.0).contains(&seconds), "60 C after {seconds} s, target 5 min +- 1 min");
    let speed = report["mean_speed_m_s"].as_f64().unwrap();
    assert!((speed - 1.0).abs() < 0.15, "walked at {speed} m/s");
}

fn stage_config(stage: Stage) -> EnvConfig {
    EnvConfig {
        num_envs: 4,
        stage,
        terrain: TerrainConfig::flat(),
        randomization: RandomizationConfig::none(),
        thermal: ThermalConfig { initial_motor_c: [50.0, 50.0], ambient_c: [20.0, 20.0], ..ThermalConfig::default() },
        ..EnvConfig::default()
    }
}

#[test]
fn residual_observation_carries_temperatures_and_the_last_residual_action() {
    let mut envs = VecEnv::new(stage_config(Stage::Residual), 1).unwrap();
    let layout = envs.layout().clone();
    assert_eq!((layout.actor_size, layout.critic_size, layout.frame_size), (73, 266, 45));
    let nominal = vec![0.0; 4 * 12];
    let residual: Vec<f32> = (0..4 * 12).map(|index| 0.01 * (index % 12) as f32).collect();
    let buffers = envs.step(&nominal, Some(&residual)).unwrap();
    assert_eq!(buffers.residual.len(), 4 * 73);
    for env in 0..4 {
        let row = &buffers.residual[env * 73..(env + 1) * 73];
        let temperatures = &buffers.temperatures[env * 12..(env + 1) * 12];
        for motor in 0..12 {
            let expected = (temperatures[motor] - 40.0) / 20.0;
            assert!((row[33 + motor] - expected).abs() < 1e-5, "temperature block");
            assert!(temperatures[motor] > 45.0 && temperatures[motor] < 55.0);
        }
        assert!(row[45..61].iter().all(|value| *value == 0.0), "latent block is the encoder's");
        assert_eq!(&row[61..73], &residual[env * 12..(env + 1) * 12]);
        // The critic starts with the noise-free residual observation.
        let critic = &buffers.critic[env * 266..(env + 1) * 266];
        assert!((critic[33] - row[33]).abs() < 1e-6);
    }
}

#[test]
fn mtp_frames_and_histories_include_temperatures() {
    let mut envs = VecEnv::new(stage_config(Stage::Mtp), 1).unwrap();
    let buffers = envs.step(&[0.0; 4 * 12], None).unwrap();
    assert_eq!(buffers.frames.len(), 4 * 57);
    assert_eq!(buffers.histories.len(), 4 * 342);
    assert_eq!(buffers.critic.len(), 4 * 250);
    let temperature = buffers.temperatures[0];
    assert!((buffers.frames[45] - (temperature - 40.0) / 20.0).abs() < 1e-5);
}

#[test]
fn temperatures_rise_faster_under_load() {
    let run = |crouch: bool| {
        let mut config = stage_config(Stage::Nominal);
        config.thermal.initial_motor_c = [20.0, 20.0];
        let mut envs = VecEnv::new(config, 1).unwrap();
        // A deep crouch (thigh +0.25 rad, knee -0.5 rad) loads the knees far more than standing.
        let mut actions = vec![0.0; 4 * 12];
        if crouch {
            for leg in 0..16 {
                actions[3 * leg + 1] = 1.0;
                actions[3 * leg + 2] = -2.0;
            }
        }
        for _ in 0..500 {
            envs.step(&actions, None).unwrap();
        }
        envs.buffers().temperatures[2] - 20.0
    };
    let (standing, crouching) = (run(false), run(true));
    assert!(standing > 0.0, "driver heat must warm a standing motor ({standing} C)");
    assert!(crouching > 1.5 * standing, "crouching knee +{crouching} C vs standing +{standing} C after 10 s");
}

/// Drives every joint far past its default angle: the robot collapses within a second or two.
struct Collapse;

impl calibration::Driver for Collapse {
    fn actions(&mut self, envs: &thermoloco_envs::VecEnv, _step: usize) -> calibration::DriverActions {
        vec![4.0f32; envs.num_envs() * 12].into()
    }
}

#[test]
fn a_fall_ends_the_trial_and_the_reset_temperatures_do_not_count() {
    // After a fall the env resets with fresh motor temperatures, U[35, 70] C: read after the fall,
    // a course trial from 58 C would report their maximum (about 67 C) as its peak and an overheat.
    let course = calibration::run_course_with(TerrainKind::StairsCourse, 4, None, &mut Collapse).unwrap();
    assert_eq!((course.crossed, course.terminated), (0, 4), "{course:?}");
    assert_eq!(course.overheated, 0, "{course:?}");
    assert!((58.0..60.0).contains(&course.mean_peak_c), "{course:?}");
    // The flat walk stops at the fall too, without an overheat and with the pre-fall temperatures.
    let walk = calibration::run_with(&CalibrationScenario::default(), &mut Collapse).unwrap();
    assert!(walk.terminated_s.is_some_and(|time| time < 10.0), "{walk:?}");
    assert_eq!(walk.seconds_to_60c, None);
    assert!(walk.final_temperatures_c.iter().all(|value| (29.0..40.0).contains(value)), "{walk:?}");
}

/// `Collapse` trained under other env settings.
struct CollapseTrainedUnder(EnvConfig);

impl calibration::Driver for CollapseTrainedUnder {
    fn trained_env(&self) -> EnvConfig {
        self.0.clone()
    }

    fn actions(&mut self, envs: &thermoloco_envs::VecEnv, step: usize) -> calibration::DriverActions {
        Collapse.actions(envs, step)
    }
}

#[test]
fn a_scenario_runs_in_the_env_settings_its_driver_was_trained_under() {
    // The same actions move the joints 1 rad from default with the A1's action scale (0.25) and
    // 0.04 rad with a driver trained at scale 0.01: the first robot falls, the second stands.
    let scenario = CalibrationScenario { max_duration_s: 8.0, ..CalibrationScenario::default() };
    let mut trained = EnvConfig::default();
    let falls = calibration::run_with(&scenario, &mut CollapseTrainedUnder(trained.clone())).unwrap();
    assert!(falls.terminated_s.is_some(), "{falls:?}");
    trained.control.action_scale = 0.01;
    let stands = calibration::run_with(&scenario, &mut CollapseTrainedUnder(trained)).unwrap();
    assert_eq!(stands.terminated_s, None, "{stands:?}");
}
