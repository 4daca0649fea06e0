//! The thermal model an export carries for deploy scripts: its parameters (`policy.json`'s
//! `thermal`) and a reference run of the Rust model (`check.json`'s `thermal`) that a port
//! (`deploy/mujoco/thermal.py`) must reproduce.

use rand::{Rng, SeedableRng};
use thermoloco_envs::thermal::{NodeVector, ThermalModel, ThermalParams, NUM_MOTORS};

/// Intervals of the reference run.
const INTERVALS: usize = 250;
/// Motors' start and ambient temperature of the reference run, C.
const START_C: f64 = 30.0;
const AMBIENT_C: f64 = 25.0;

/// The thermal parameters an export carries: those `trained` names (the embedded A1 model unless
/// the config names others) resolved for the physics a deployed policy meets, joints with losses
/// (MuJoCo Menagerie's A1, and the robot): there the motors supply the loss torque too, so the
/// file's `with_joint_losses` calibration is the one that heats like the hardware, whichever
/// physics the policy was trained in.
pub fn params_of(trained: &thermoloco_core::TrainConfig) -> ThermalParams {
    trained.env.thermal.resolved_params(true)
}

/// The reference run: seeded RMS torques (0-20 N m), mean joint speeds (0-15 rad/s) and body speeds
/// (0-2 m/s) per interval from every motor at 30 C in 25 C ambient, and the 14 node temperatures
/// after each interval (C).
pub fn reference_run(params: &ThermalParams) -> serde_json::Value {
    let model = ThermalModel::new(params.clone());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut temperatures = NodeVector::from_element(START_C);
    temperatures[thermoloco_envs::thermal::COMPUTER] = AMBIENT_C + model.computer_steady_offset();
    temperatures[thermoloco_envs::thermal::AMBIENT] = AMBIENT_C;
    let (mut intervals, mut after) = (Vec::with_capacity(INTERVALS), Vec::with_capacity(INTERVALS));
    for _ in 0..INTERVALS {
        let torque_rms: [f32; NUM_MOTORS] = std::array::from_fn(|_| rng.random_range(0.0..20.0));
        let joint_speed: [f32; NUM_MOTORS] = std::array::from_fn(|_| rng.random_range(0.0..15.0));
        let body_speed: f64 = rng.random_range(0.0..2.0);
        let heat = model.heat_inputs(&torque_rms, &joint_speed, &temperatures);
        model.step(&mut temperatures, &heat, body_speed);
        intervals
            .push(serde_json::json!({"torque_rms": torque_rms, "joint_speed": joint_speed, "body_speed": body_speed}));
        after.push(temperatures.iter().copied().collect::<Vec<f64>>());
    }
    serde_json::json!({"motors_c": START_C, "ambient_c": AMBIENT_C, "intervals": intervals, "temperatures": after})
}
