use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

fn isolated_params() -> ThermalParams {
    let mut params = ThermalParams::a1();
    params.coupling = CouplingParams { hip_thigh_w_per_k: 0.0, thigh_calf_w_per_k: 0.0, hip_computer_w_per_k: 0.0 };
    params.computer.heat_w = 0.0;
    params
}

fn uniform(value: f64) -> NodeVector {
    NodeVector::from_element(value)
}

#[test]
fn a_single_node_follows_the_analytic_first_order_response() {
    let params = isolated_params();
    let model = ThermalModel::new(params.clone());
    let ambient = 25.0;
    let heat_w = 12.0;
    let mut temperatures = uniform(ambient);
    let mut heat = NodeVector::zeros();
    heat[2] = heat_w;
    let resistance = 1.0 / params.motor.ambient_conductance_w_per_k;
    let tau = resistance * params.motor.capacitance_j_per_k;
    for step in 1..=90_000 {
        model.step(&mut temperatures, &heat, 0.0);
        if step % 15_000 == 0 {
            let time = step as f64 * params.interval_s;
            let expected = ambient + heat_w * resistance * (1.0 - (-time / tau).exp());
            assert!((temperatures[2] - expected).abs() < 1e-6, "t {time}: {} vs {expected}", temperatures[2]);
        }
    }
    // After 30 min (~1.8 tau) it is on its way to T_E + Q R; the analytic curve above pins the limit too.
    assert!((temperatures[0] - ambient).abs() < 1e-9, "an unheated isolated motor moved");
    assert_eq!(temperatures[AMBIENT], ambient, "ambient must not change");
}

#[test]
fn zero_input_at_ambient_stays_put() {
    let model = ThermalModel::a1();
    let mut temperatures = uniform(18.0);
    for speed in [0.0, 0.7, 2.5] {
        for _ in 0..1000 {
            model.step(&mut temperatures, &NodeVector::zeros(), speed);
        }
    }
    assert!(temperatures.iter().all(|value| (value - 18.0).abs() < 1e-9), "{temperatures:?}");
}

#[test]
fn energy_is_conserved_over_a_long_run() {
    let params = ThermalParams::a1();
    let model = ThermalModel::new(params.clone());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut temperatures = uniform(25.0);
    for motor in 0..NUM_MOTORS {
        temperatures[motor] = rng.random_range(30.0..70.0);
    }
    let capacities: Vec<f64> = (0..NUM_MOTORS)
        .map(|_| params.motor.capacitance_j_per_k)
        .chain([params.computer.capacitance_j_per_k])
        .collect();
    let stored = |t: &NodeVector| -> f64 { (0..13).map(|index| capacities[index] * t[index]).sum() };
    let lost_rate = |t: &NodeVector, speed: f64| -> f64 {
        let g = conductances(&params, speed);
        (0..13).map(|index| g[(index, AMBIENT)] * (t[index] - t[AMBIENT])).sum()
    };
    let start = stored(&temperatures);
    let (mut energy_in, mut energy_out) = (0.0, 0.0);
    let dt = params.interval_s;
    for step in 0..30_000 {
        let speed = if step % 3000 < 1500 { 1.2 } else { 0.0 };
        let mut heat = NodeVector::zeros();
        for motor in 0..NUM_MOTORS {
            heat[motor] = 5.0 + 3.0 * (step as f64 * 0.001 + motor as f64).sin().abs();
        }
        heat[COMPUTER] = 10.0;
        let before = temperatures;
        model.step(&mut temperatures, &heat, speed);
        energy_in += heat.rows(0, 13).sum() * dt;
        energy_out += 0.5 * (lost_rate(&before, speed) + lost_rate(&temperatures, speed)) * dt;
    }
    let balance = stored(&temperatures) - start - (energy_in - energy_out);
    assert!(balance.abs() < 1e-4 * energy_in, "energy balance off by {balance} J of {energy_in} J");
}

#[test]
fn speed_interpolation_error_is_below_a_hundredth_of_a_degree_per_step() {
    let params = ThermalParams::a1();
    let model = ThermalModel::new(params.clone());
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut worst = 0.0f64;
    for _ in 0..300 {
        let speed = rng.random_range(0.0..MAX_BIN_SPEED);
        let (a_continuous, b_continuous) = continuous(&params, speed);
        let (a_exact, b_exact) = discretise(&a_continuous, &b_continuous, params.interval_s);
        let (a_interpolated, b_interpolated) = model.matrices(speed);
        let mut temperatures = NodeVector::zeros();
        let mut heat = NodeVector::zeros();
        for node in 0..NUM_NODES {
            temperatures[node] = rng.random_range(0.0..90.0);
            heat[node] = if node < AMBIENT { rng.random_range(0.0..80.0) } else { 0.0 };
        }
        // A and B separately, each against the exact exponential.
        worst = worst.max(((a_interpolated - a_exact) * temperatures).amax());
        worst = worst.max(((b_interpolated - b_exact) * heat).amax());
    }
    assert!(worst < 0.01, "interpolation error {worst} C per step");
}

#[test]
fn zero_order_hold_matches_a_fine_rk4_integration() {
    let params = ThermalParams::a1();
    let speed = 0.8;
    let (a_continuous, b_continuous) = continuous(&params, speed);
    let (a_discrete, b_discrete) = discretise(&a_continuous, &b_continuous, params.interval_s);
    let mut heat = NodeVector::zeros();
    for motor in 0..NUM_MOTORS {
        heat[motor] = 4.0 + motor as f64;
    }
    heat[COMPUTER] = 10.0;
    let mut initial = uniform(20.0);
    for motor in 0..NUM_MOTORS {
        initial[motor] = 30.0 + 2.0 * motor as f64;
    }
    let mut zoh = initial;
    for _ in 0..3000 {
        zoh = a_discrete * zoh + b_discrete * heat;
    }
    let derivative = |t: &NodeVector| a_continuous * t + b_continuous * heat;
    let mut rk4 = initial;
    let h = 0.001;
    for _ in 0..60_000 {
        let k1 = derivative(&rk4);
        let k2 = derivative(&(rk4 + k1 * (h / 2.0)));
        let k3 = derivative(&(rk4 + k2 * (h / 2.0)));
        let k4 = derivative(&(rk4 + k3 * h));
        rk4 += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    let error = (zoh - rk4).amax();
    assert!(error < 1e-4, "ZOH and RK4 differ by {error} C after 60 s");
}

#[test]
fn walking_cools_faster_than_standing_at_equal_heat() {
    let model = ThermalModel::a1();
    let mut standing = uniform(25.0);
    let mut walking = uniform(25.0);
    for motor in 0..NUM_MOTORS {
        standing[motor] = 60.0;
        walking[motor] = 60.0;
    }
    let mut heat = NodeVector::zeros();
    heat[COMPUTER] = 10.0;
    for _ in 0..15_000 {
        model.step(&mut standing, &heat, 0.0);
        model.step(&mut walking, &heat, 1.0);
    }
    assert!(walking[2] < standing[2] - 1.0, "walking {} vs standing {}", walking[2], standing[2]);
}

#[test]
fn joule_heat_follows_i_squared_r_with_the_copper_coefficient() {
    let model = ThermalModel::a1();
    let motor = &model.params.motor;
    let mut torques = [0.0f32; NUM_MOTORS];
    torques[2] = 9.1;
    let mut temperatures = uniform(25.0);
    temperatures[2] = 75.0;
    let heat = model.heat_inputs(&torques, &[0.0; NUM_MOTORS], &temperatures);
    // tau / gear = 1 N m at the motor -> i = 1 / Kt; R(75 C) = R (1 + 0.00393 * 50).
    let current = 1.0 / motor.torque_constant_nm_per_a;
    let expected = 1.5 * motor.phase_resistance_ohm * (1.0 + 0.00393 * 50.0) * current * current + motor.driver_heat_w;
    assert!((heat[2] - expected).abs() < 1e-6 * expected, "{} vs {expected}", heat[2]);
    assert_eq!(heat[0], motor.driver_heat_w);
    assert_eq!(heat[COMPUTER], model.params.computer.heat_w);
    assert_eq!(heat[AMBIENT], 0.0);
}

#[test]
fn every_parameter_states_its_provenance() {
    let mut last_tag = false;
    for line in A1_THERMAL_TOML.lines() {
        let line = line.trim();
        if line.starts_with('#') {
            last_tag |= ["[fact", "[assumption", "[calibration"].iter().any(|tag| line.contains(tag));
            continue;
        }
        if line.contains('=') {
            assert!(last_tag, "parameter `{line}` has no [fact], [assumption] or [calibration] comment");
        }
        last_tag = false;
    }
}

#[test]
fn the_joint_loss_calibration_changes_only_the_joule_heat_and_only_under_the_losses() {
    let file = ThermalParams::a1();
    let calibrated =
        file.with_joint_losses.as_ref().expect("the A1 file calibrates the joint losses").torque_constant_nm_per_a;
    let frictionless = file.clone().for_physics(false);
    let lossy = file.clone().for_physics(true);
    assert_eq!(frictionless.motor, file.motor, "frictionless physics keeps the file's motor");
    assert_eq!(lossy.motor.torque_constant_nm_per_a, calibrated);
    assert_eq!(
        MotorParams { torque_constant_nm_per_a: file.motor.torque_constant_nm_per_a, ..lossy.motor.clone() },
        file.motor,
        "only the torque constant changes"
    );
    assert!(frictionless.with_joint_losses.is_none() && lossy.with_joint_losses.is_none(), "resolved parameters");
    // At equal torque (9.1 N m at the joint, 1 N m at the motor) and 25 C, the joule heat scales as
    // (Kt / Kt')^2; the driver heat is unchanged.
    let (mut torques, temperatures) = ([0.0f32; NUM_MOTORS], uniform(25.0));
    torques[2] = 9.1;
    let joule = |params: &ThermalParams| {
        ThermalModel::new(params.clone()).heat_inputs(&torques, &[0.0; NUM_MOTORS], &temperatures)[2]
            - params.motor.driver_heat_w
    };
    let expected = (file.motor.torque_constant_nm_per_a / calibrated).powi(2);
    assert!((joule(&lossy) / joule(&frictionless) - expected).abs() < 1e-9, "joule ratio");
}

#[test]
fn a_bad_joint_loss_torque_constant_names_its_field() {
    let start = A1_THERMAL_TOML.find("[with_joint_losses]").unwrap();
    let table = A1_THERMAL_TOML[start..].replace("\ntorque_constant_nm_per_a = ", "\ntorque_constant_nm_per_a = -");
    let error = ThermalParams::from_toml_str(&format!("{}{table}", &A1_THERMAL_TOML[..start])).unwrap_err().to_string();
    assert!(error.contains("thermal.with_joint_losses.torque_constant_nm_per_a"), "{error}");
    // A parameter file without the table is still valid and runs the frictionless values under the losses.
    let without = ThermalParams::from_toml_str(&A1_THERMAL_TOML[..start]).unwrap();
    assert_eq!(without.clone().for_physics(true).motor, without.motor);
}
