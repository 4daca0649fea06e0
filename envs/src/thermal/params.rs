//! Parameters of the thermal model, loaded from TOML (every number's provenance is in the file).

use serde::{Deserialize, Serialize};

use crate::error::{invalid, EnvError, Result};

/// The embedded A1 parameter file.
pub const A1_THERMAL_TOML: &str = include_str!("../../thermal/a1_thermal.toml");

/// All thermal parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ThermalParams {
    /// Safety threshold T_max, C.
    pub max_temperature_c: f64,
    /// Thermal update interval, s.
    pub interval_s: f64,
    /// Per-motor parameters (all twelve A1 motors are the same unit).
    pub motor: MotorParams,
    /// The onboard computer node.
    pub computer: ComputerParams,
    /// Node-to-node conductances.
    pub coupling: CouplingParams,
    /// What changes when the envs model the joints' losses (`sim.joint_losses`); `None`: nothing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub with_joint_losses: Option<JointLossCalibration>,
}

/// The calibrated values that replace the frictionless ones under the joint losses: the motors
/// then also supply the torque the joints' damping and friction take, so the same hardware heating
/// needs another joule coefficient (the one calibrated group, 1.5 R / (gear Kt)^2).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointLossCalibration {
    /// Motor torque constant under the joint losses, N m / A.
    pub torque_constant_nm_per_a: f64,
}

/// Parameters of one motor node.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MotorParams {
    /// Heat capacity, J/K.
    pub capacitance_j_per_k: f64,
    /// Conductance to ambient at rest, W/K.
    pub ambient_conductance_w_per_k: f64,
    /// Forced-convection conductance at the reference speed, W/K.
    pub forced_conductance_w_per_k: f64,
    /// Reference speed of the forced term, m/s.
    pub reference_speed_m_s: f64,
    /// Exponent of the speed law.
    pub speed_exponent: f64,
    /// Joint-to-motor gear ratio.
    pub gear_ratio: f64,
    /// Phase resistance at the reference temperature, ohm.
    pub phase_resistance_ohm: f64,
    /// Motor torque constant, N m / A.
    pub torque_constant_nm_per_a: f64,
    /// Copper resistance coefficient, 1/K.
    pub copper_coefficient_per_k: f64,
    /// Reference temperature of the phase resistance, C.
    pub reference_temperature_c: f64,
    /// Constant driver heat, W.
    pub driver_heat_w: f64,
    /// Coulomb friction heat coefficient, W / (rad/s).
    pub friction_coulomb_w_per_rad_s: f64,
    /// Viscous friction heat coefficient, W / (rad/s)^2.
    pub friction_viscous_w_per_rad2_s2: f64,
}

/// Parameters of the computer node.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ComputerParams {
    /// Heat capacity, J/K.
    pub capacitance_j_per_k: f64,
    /// Conductance to ambient, W/K.
    pub ambient_conductance_w_per_k: f64,
    /// Constant heat, W.
    pub heat_w: f64,
}

/// Conductances between nodes, W/K.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CouplingParams {
    /// Hip motor to thigh motor of a leg.
    pub hip_thigh_w_per_k: f64,
    /// Thigh motor to calf (knee) motor of a leg.
    pub thigh_calf_w_per_k: f64,
    /// Hip motor to the computer.
    pub hip_computer_w_per_k: f64,
}

impl ThermalParams {
    /// The embedded A1 parameters.
    pub fn a1() -> Self {
        Self::from_toml_str(A1_THERMAL_TOML).expect("the embedded thermal parameters are valid")
    }

    /// The parameters the model runs with under the given physics: with `joint_losses`, the
    /// file's `with_joint_losses` values replace the frictionless ones. The result has no
    /// `with_joint_losses` table left: it is what the model uses (and what an export carries).
    pub fn for_physics(mut self, joint_losses: bool) -> Self {
        if let (true, Some(calibration)) = (joint_losses, &self.with_joint_losses) {
            self.motor.torque_constant_nm_per_a = calibration.torque_constant_nm_per_a;
        }
        self.with_joint_losses = None;
        self
    }

    /// Parses and validates a parameter file.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let params: Self =
            toml::from_str(text).map_err(|source| EnvError::Toml { what: "thermal parameters".into(), source })?;
        params.validate()?;
        Ok(params)
    }

    /// Checks that every capacity, conductance and coefficient is physical; names the field.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("thermal.interval_s", self.interval_s),
            ("thermal.motor.capacitance_j_per_k", self.motor.capacitance_j_per_k),
            ("thermal.motor.ambient_conductance_w_per_k", self.motor.ambient_conductance_w_per_k),
            ("thermal.motor.reference_speed_m_s", self.motor.reference_speed_m_s),
            ("thermal.motor.gear_ratio", self.motor.gear_ratio),
            ("thermal.motor.phase_resistance_ohm", self.motor.phase_resistance_ohm),
            ("thermal.motor.torque_constant_nm_per_a", self.motor.torque_constant_nm_per_a),
            ("thermal.computer.capacitance_j_per_k", self.computer.capacitance_j_per_k),
            ("thermal.computer.ambient_conductance_w_per_k", self.computer.ambient_conductance_w_per_k),
        ];
        let joint_loss_torque_constant = self.with_joint_losses.as_ref().map(|values| values.torque_constant_nm_per_a);
        let positive = positive.into_iter().chain(
            joint_loss_torque_constant.map(|value| ("thermal.with_joint_losses.torque_constant_nm_per_a", value)),
        );
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(invalid(field, format!("must be positive, got {value}")));
            }
        }
        let non_negative = [
            ("thermal.motor.forced_conductance_w_per_k", self.motor.forced_conductance_w_per_k),
            ("thermal.motor.speed_exponent", self.motor.speed_exponent),
            ("thermal.motor.driver_heat_w", self.motor.driver_heat_w),
            ("thermal.motor.friction_coulomb_w_per_rad_s", self.motor.friction_coulomb_w_per_rad_s),
            ("thermal.motor.friction_viscous_w_per_rad2_s2", self.motor.friction_viscous_w_per_rad2_s2),
            ("thermal.motor.copper_coefficient_per_k", self.motor.copper_coefficient_per_k),
            ("thermal.computer.heat_w", self.computer.heat_w),
            ("thermal.coupling.hip_thigh_w_per_k", self.coupling.hip_thigh_w_per_k),
            ("thermal.coupling.thigh_calf_w_per_k", self.coupling.thigh_calf_w_per_k),
            ("thermal.coupling.hip_computer_w_per_k", self.coupling.hip_computer_w_per_k),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(invalid(field, format!("must be non-negative, got {value}")));
            }
        }
        Ok(())
    }
}
