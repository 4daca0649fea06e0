//! Least-squares identification of the thermal parameters from logs (what the paper's reference
//! model did with real data), in integral form: over each window of W seconds,
//! T_i(t + W) - T_i(t) = sum over the window of dt * phi(t)' theta, linear in theta.
//!
//! Identifiable groups (every heat flow and conductance scaled together leaves temperatures unchanged,
//! so all are per unit motor heat capacity; C itself stays at the prior):
//! G_nat/C, G_forced/C, G_hip-thigh/C, G_thigh-calf/C, k_J/C with k_J = 1.5 R / (gear Kt)^2 (R and Kt
//! enter only as R / Kt^2; the prior R is kept and Kt solved for), P_driver/C, c_coulomb/C, c_viscous/C.
//! The computer node has no sensor: its parameters and the hip-computer coupling stay at the prior, and
//! its temperature is simulated from the prior. A group whose estimate is not positive or whose relative
//! standard error exceeds 50 %
//! (e.g. driver and friction heat, which trade off in logs at nearly constant joint speed) is reported
//! as not identified and keeps its prior value.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::log::ThermalLog;
use super::{ThermalParams, NUM_MOTORS};
use crate::error::{invalid, Result};

/// Largest relative standard error of an estimate that replaces the prior.
pub const MAX_RELATIVE_ERROR: f64 = 0.5;

/// Names of the fitted groups, in parameter order.
pub const GROUPS: [&str; 8] = [
    "ambient_conductance_per_capacitance",
    "forced_conductance_per_capacitance",
    "hip_thigh_conductance_per_capacitance",
    "thigh_calf_conductance_per_capacitance",
    "joule_coefficient_per_capacitance",
    "driver_heat_per_capacitance",
    "friction_coulomb_per_capacitance",
    "friction_viscous_per_capacitance",
];

/// One fitted group.
#[derive(Debug, Clone, Serialize)]
pub struct FittedGroup {
    /// Group name (see [`GROUPS`]).
    pub name: &'static str,
    /// Fitted value (1/s for conductances, K/(s N^2 m^2) for the joule group, K/s per unit input otherwise).
    pub value: f64,
    /// Relative standard error of the estimate.
    pub relative_standard_error: f64,
    /// Whether the log identifies it (positive, relative standard error <= 50 %).
    pub identified: bool,
}

/// The fit's result: new parameters and per-group diagnostics.
#[derive(Debug, Clone, Serialize)]
pub struct FitReport {
    /// Parameters with the identified groups replaced.
    pub params: ThermalParams,
    /// Group estimates.
    pub groups: Vec<FittedGroup>,
    /// Number of windows used.
    pub windows: usize,
}

/// The true group values of a parameter set (for tests and reports).
pub fn group_values(params: &ThermalParams) -> [f64; 8] {
    let motor = &params.motor;
    let capacity = motor.capacitance_j_per_k;
    let joule = 1.5 * motor.phase_resistance_ohm / (motor.gear_ratio * motor.torque_constant_nm_per_a).powi(2);
    [
        motor.ambient_conductance_w_per_k / capacity,
        motor.forced_conductance_w_per_k / capacity,
        params.coupling.hip_thigh_w_per_k / capacity,
        params.coupling.thigh_calf_w_per_k / capacity,
        joule / capacity,
        motor.driver_heat_w / capacity,
        motor.friction_coulomb_w_per_rad_s / capacity,
        motor.friction_viscous_w_per_rad2_s2 / capacity,
    ]
}

/// Simulated computer temperature (C) at every row, from the prior's computer parameters.
fn computer_temperatures(log: &ThermalLog, prior: &ThermalParams, dt: f64) -> Vec<f64> {
    let computer = &prior.computer;
    let coupling = prior.coupling.hip_computer_w_per_k;
    let first = &log.rows[0];
    let mut temperature = first.ambient + computer.heat_w / computer.ambient_conductance_w_per_k;
    let mut values = Vec::with_capacity(log.rows.len());
    for row in &log.rows {
        values.push(temperature);
        let from_hips: f64 = (0..4).map(|leg| coupling * (row.temperatures[3 * leg] - temperature)).sum();
        let flow = computer.heat_w - computer.ambient_conductance_w_per_k * (temperature - row.ambient) + from_hips;
        temperature += dt * flow / computer.capacitance_j_per_k;
    }
    values
}

/// Regressors of motor `motor` at row `index` (temperatures averaged over the interval).
fn features(log: &ThermalLog, prior: &ThermalParams, motor: usize, index: usize) -> [f64; 8] {
    let (row, next) = (&log.rows[index], &log.rows[index + 1]);
    let mean = |m: usize| 0.5 * (row.temperatures[m] + next.temperatures[m]);
    let own = mean(motor);
    let excess = own - row.ambient;
    let parameters = &prior.motor;
    let speed_factor = (row.body_speed.max(0.0) / parameters.reference_speed_m_s).powf(parameters.speed_exponent);
    let joint = motor % 3;
    let base = motor - joint;
    let hip_thigh = match joint {
        0 => -(own - mean(base + 1)),
        1 => -(own - mean(base)),
        _ => 0.0,
    };
    let thigh_calf = match joint {
        1 => -(own - mean(base + 2)),
        2 => -(own - mean(base + 1)),
        _ => 0.0,
    };
    let resistance_factor = 1.0 + parameters.copper_coefficient_per_k * (own - parameters.reference_temperature_c);
    let speed = row.joint_speed[motor].abs();
    [
        -excess,
        -excess * speed_factor,
        hip_thigh,
        thigh_calf,
        row.torque_rms[motor].powi(2) * resistance_factor,
        1.0,
        speed,
        speed * speed,
    ]
}

/// Fits the identifiable groups of `log` over windows of `window_s` seconds, starting from `prior`.
pub fn fit(log: &ThermalLog, prior: &ThermalParams, window_s: f64) -> Result<FitReport> {
    let dt = log.rows[1].time_s - log.rows[0].time_s;
    if !(dt > 0.0) {
        return Err(invalid("log.time_s", "rows must be in increasing time order"));
    }
    let window = ((window_s / dt).round() as usize).max(1);
    let computer = computer_temperatures(log, prior, dt);
    let per_motor_windows = (log.rows.len() - 1) / window;
    if per_motor_windows < 4 {
        return Err(invalid("log", format!("too short: {} windows of {window_s} s", per_motor_windows)));
    }
    let count = per_motor_windows * NUM_MOTORS;
    let mut design = DMatrix::<f64>::zeros(count, 8);
    let mut target = DVector::<f64>::zeros(count);
    let hip_computer = prior.coupling.hip_computer_w_per_k / prior.motor.capacitance_j_per_k;
    let mut row_index = 0;
    for motor in 0..NUM_MOTORS {
        for window_index in 0..per_motor_windows {
            let start = window_index * window;
            let mut sum = [0.0f64; 8];
            let mut known = 0.0;
            for index in start..start + window {
                let phi = features(log, prior, motor, index);
                for (total, value) in sum.iter_mut().zip(phi) {
                    *total += dt * value;
                }
                if motor % 3 == 0 {
                    let own = 0.5 * (log.rows[index].temperatures[motor] + log.rows[index + 1].temperatures[motor]);
                    known -= dt * hip_computer * (own - computer[index]);
                }
            }
            for (column, value) in sum.iter().enumerate() {
                design[(row_index, column)] = *value;
            }
            target[row_index] =
                log.rows[start + window].temperatures[motor] - log.rows[start].temperatures[motor] - known;
            row_index += 1;
        }
    }
    solve(design, target, prior, count)
}

fn solve(design: DMatrix<f64>, target: DVector<f64>, prior: &ThermalParams, windows: usize) -> Result<FitReport> {
    // Column scaling for conditioning.
    let scales: Vec<f64> = (0..8).map(|column| design.column(column).norm().max(1e-300)).collect();
    let mut scaled = design.clone();
    for (column, scale) in scales.iter().enumerate() {
        scaled.column_mut(column).scale_mut(1.0 / scale);
    }
    let svd = scaled.clone().svd(true, true);
    let solution = svd.solve(&target, 1e-12).map_err(|reason| invalid("fit", reason.to_string()))?;
    let theta: Vec<f64> = (0..8).map(|column| solution[column] / scales[column]).collect();
    let residual = &target - &design * DVector::from_vec(theta.clone());
    let dof = (windows as f64 - 8.0).max(1.0);
    let variance = residual.norm_squared() / dof;
    let normal = scaled.transpose() * &scaled;
    let covariance = normal.try_inverse().unwrap_or_else(|| DMatrix::from_element(8, 8, f64::INFINITY));
    let prior_values = group_values(prior);
    let mut groups = Vec::with_capacity(8);
    for column in 0..8 {
        let standard_error = (variance * covariance[(column, column)]).sqrt() / scales[column];
        let relative = standard_error / theta[column].abs().max(1e-300);
        let identified = relative <= MAX_RELATIVE_ERROR && theta[column] > 0.0;
        groups.push(FittedGroup {
            name: GROUPS[column],
            value: theta[column],
            relative_standard_error: relative,
            identified,
        });
    }
    let value = |column: usize| if groups[column].identified { groups[column].value } else { prior_values[column] };
    let mut params = prior.clone();
    let capacity = params.motor.capacitance_j_per_k;
    params.motor.ambient_conductance_w_per_k = value(0) * capacity;
    params.motor.forced_conductance_w_per_k = value(1) * capacity;
    params.coupling.hip_thigh_w_per_k = value(2) * capacity;
    params.coupling.thigh_calf_w_per_k = value(3) * capacity;
    let joule = value(4) * capacity;
    params.motor.torque_constant_nm_per_a =
        (1.5 * params.motor.phase_resistance_ohm / joule).sqrt() / params.motor.gear_ratio;
    params.motor.driver_heat_w = value(5) * capacity;
    params.motor.friction_coulomb_w_per_rad_s = value(6) * capacity;
    params.motor.friction_viscous_w_per_rad2_s2 = value(7) * capacity;
    params.validate()?;
    Ok(FitReport { params, groups, windows })
}

/// Mean squared error (C^2) of `params` predicting `log`'s temperatures from its first row and inputs.
pub fn prediction_mse(params: &ThermalParams, log: &ThermalLog) -> f64 {
    let model = super::ThermalModel::new(params.clone());
    let first = &log.rows[0];
    let mut state = super::MotorThermalState::new(first.ambient);
    state.set(&model, first.ambient, &first.temperatures);
    let mut total = 0.0;
    let mut count = 0usize;
    for row in &log.rows {
        for motor in 0..NUM_MOTORS {
            total += (state.temperatures[motor] - row.temperatures[motor]).powi(2);
            count += 1;
        }
        let torques = row.torque_rms.map(|value| value as f32);
        let speeds = row.joint_speed.map(|value| value as f32);
        state.accumulate(&torques, &speeds);
        state.advance(&model, row.body_speed as f32, row.time_s as f32);
    }
    total / count as f64
}

#[cfg(test)]
mod tests {
    use super::super::log::synthesise;
    use super::*;

    #[test]
    fn noise_free_logs_recover_every_group_within_five_percent() {
        let truth = ThermalParams::a1();
        let log = synthesise(&truth, 3600.0, 1, 0.0);
        let mut prior = truth.clone();
        prior.motor.ambient_conductance_w_per_k *= 1.7;
        prior.motor.torque_constant_nm_per_a *= 0.8;
        prior.motor.driver_heat_w *= 2.0;
        prior.coupling.thigh_calf_w_per_k *= 0.5;
        let report = fit(&log, &prior, 5.0).unwrap();
        let expected = group_values(&truth);
        for (group, value) in report.groups.iter().zip(expected) {
            assert!(group.identified, "{} not identified: {group:?}", group.name);
            assert!((group.value - value).abs() <= 0.05 * value, "{}: {} vs {value}", group.name, group.value);
        }
    }

    #[test]
    fn noisy_logs_predict_held_out_logs_within_the_papers_accuracy() {
        let truth = ThermalParams::a1();
        let training = synthesise(&truth, 3600.0, 2, 0.5);
        let held_out = synthesise(&truth, 1800.0, 3, 0.5);
        let mut prior = truth.clone();
        prior.motor.ambient_conductance_w_per_k *= 1.5;
        prior.motor.torque_constant_nm_per_a *= 1.3;
        let report = fit(&training, &prior, 10.0).unwrap();
        let mse = prediction_mse(&report.params, &held_out);
        assert!(mse < 2.5, "held-out MSE {mse} C^2");
        assert!(prediction_mse(&prior, &held_out) > mse, "the fit must beat the prior");
    }

    #[test]
    fn a_malformed_log_names_line_and_column() {
        let log = synthesise(&ThermalParams::a1(), 1.0, 4, 0.0);
        let text = log.to_csv();
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let mut fields: Vec<String> = lines[3].split(',').map(str::to_string).collect();
        fields[5] = "hot".into();
        lines[3] = fields.join(",");
        let error = ThermalLog::parse(&lines.join("\n")).unwrap_err().to_string();
        assert!(error.contains("line 4") && error.contains("tau_rms_2"), "{error}");
        let error = ThermalLog::parse("time_s,ambient_c\n0,1\n1,2\n").unwrap_err().to_string();
        assert!(error.contains("missing column `body_speed_m_s`"), "{error}");
        assert_eq!(ThermalLog::parse(&text).unwrap(), log);
    }
}
