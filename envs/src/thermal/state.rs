//! Per-env thermal state in the loop: torque accumulation over the 20 ms interval, the model step,
//! over-temperature events, protection, and the residual stage's thermal reward.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{NodeVector, ThermalModel, AMBIENT, COMPUTER, NUM_MOTORS};

/// Which reading of eq. 7's temperature weight to use.
///
/// As printed, exp(-min(sigma (T_max - T), 0)) is 1 for every T below T_max, which contradicts the
/// paper's text ("almost zero at low temperatures"); the two other readings match the text.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ThermalWeighting {
    /// exp(-min(sigma (T_max - T), 0)), as printed: 1 below T_max, growing above it.
    Printed,
    /// exp(-max(sigma (T_max - T), 0)): 3e-5 at 30 C, 0.03 at 50 C, 1 from T_max on.
    Clipped,
    /// exp(sigma (T - T_max)): as `Clipped` below T_max, and keeps growing above it.
    Unclipped,
}

/// What the motor driver does above T_max (the real robot's protection), for evaluations.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case", tag = "mode")]
pub enum Protection {
    /// No protection (training default).
    Off,
    /// The hot motor's torque is cut to zero.
    Cut,
    /// The hot motor's torque is scaled by `factor`.
    Derate {
        /// Torque multiplier in [0, 1].
        factor: f32,
    },
}

/// How the initial motor temperatures are drawn from `ThermalConfig::initial_motor_c`.
///
/// The paper says "motor initial temperatures are randomly initialized within [T_max - 25, T_max + 10]"
/// and not whether per motor or per robot. Per motor (the literal reading, the default), the hottest of
/// the 12 motors is below 50 C in 4e-5 of the robots, so training never shows a cold robot; per robot,
/// the motors of a robot start together, as after a walk.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case", tag = "mode", deny_unknown_fields)]
pub enum InitialMotorDraw {
    /// Each motor drawn on its own, U[low, high].
    PerMotor,
    /// One robot temperature U[low, high]; each motor adds U[-spread_c, spread_c], clamped to [low, high].
    PerRobot {
        /// Half-width of each motor's offset from the robot's temperature, C.
        spread_c: f32,
    },
}

/// Thermal settings of an env.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ThermalConfig {
    /// Initial motor temperatures U[low, high], C (paper: [T_max - 25, T_max + 10]).
    pub initial_motor_c: [f32; 2],
    /// Per motor or per robot draw of the initial motor temperatures.
    pub initial_motor_draw: InitialMotorDraw,
    /// Ambient temperature U[low, high], C (paper: [0, 35]).
    pub ambient_c: [f32; 2],
    /// Protection above T_max.
    pub protection: Protection,
    /// Reading of eq. 7.
    pub weighting: ThermalWeighting,
    /// w_th (-1000, paper).
    pub reward_weight: f32,
    /// sigma_th (0.35, paper).
    pub sigma: f32,
    /// w_reg of R_reg (-0.1, paper).
    pub residual_regularisation: f32,
    /// Add R_th to the MTP stage's reward (its fine-tuning phase on nearly flat ground).
    pub reward_in_mtp: bool,
    /// Model parameters; `None` uses the embedded A1 file (`envs/thermal/a1_thermal.toml`).
    pub params: Option<super::ThermalParams>,
}

impl ThermalConfig {
    /// The model's parameters under the given physics (`sim.joint_losses`): the config's own or the
    /// embedded A1 file's, with its joint-loss calibration applied when the losses are on.
    pub fn resolved_params(&self, joint_losses: bool) -> super::ThermalParams {
        self.params.clone().unwrap_or_else(super::ThermalParams::a1).for_physics(joint_losses)
    }
}

impl Default for ThermalConfig {
    fn default() -> Self {
        Self {
            initial_motor_c: [35.0, 70.0],
            initial_motor_draw: InitialMotorDraw::PerMotor,
            ambient_c: [0.0, 35.0],
            protection: Protection::Off,
            weighting: ThermalWeighting::Clipped,
            reward_weight: -1000.0,
            sigma: 0.35,
            residual_regularisation: -0.1,
            reward_in_mtp: false,
            params: None,
        }
    }
}

/// The first over-temperature event of an episode.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct OverheatEvent {
    /// Seconds since the episode start.
    pub time_s: f32,
    /// Motor index (see `MOTOR_NAMES`).
    pub motor: usize,
}

/// One env's thermal state.
#[derive(Debug, Clone)]
pub struct MotorThermalState {
    /// Node temperatures, C, shape [14].
    pub temperatures: NodeVector,
    torque_squares: [f32; NUM_MOTORS],
    speed_sums: [f32; NUM_MOTORS],
    samples: u32,
    /// dT/dt of each motor over the last interval, C/s, shape [12].
    pub rates: [f32; NUM_MOTORS],
    /// First over-temperature event of the episode, if any.
    pub first_overheat: Option<OverheatEvent>,
    /// Highest motor temperature of the episode, C.
    pub peak_c: f32,
}

impl MotorThermalState {
    /// A state with every node at `ambient` (C).
    pub fn new(ambient: f64) -> Self {
        Self {
            temperatures: NodeVector::from_element(ambient),
            torque_squares: [0.0; NUM_MOTORS],
            speed_sums: [0.0; NUM_MOTORS],
            samples: 0,
            rates: [0.0; NUM_MOTORS],
            first_overheat: None,
            peak_c: ambient as f32,
        }
    }

    /// Draws ambient and motor temperatures; the computer starts at ambient plus its steady offset.
    pub fn randomise(&mut self, model: &ThermalModel, config: &ThermalConfig, rng: &mut ChaCha8Rng) {
        let ambient = f64::from(draw(rng, config.ambient_c));
        let [low, high] = config.initial_motor_c;
        let mut motors = [0.0f64; NUM_MOTORS];
        match config.initial_motor_draw {
            InitialMotorDraw::PerMotor => {
                for value in &mut motors {
                    *value = f64::from(draw(rng, config.initial_motor_c));
                }
            }
            InitialMotorDraw::PerRobot { spread_c } => {
                let robot = draw(rng, config.initial_motor_c);
                for value in &mut motors {
                    let offset = draw(rng, [-spread_c, spread_c]);
                    *value = f64::from((robot + offset).clamp(low, high));
                }
            }
        }
        self.set(model, ambient, &motors);
    }

    /// Sets ambient and motor temperatures (C) explicitly (evaluation scenarios).
    pub fn set(&mut self, model: &ThermalModel, ambient: f64, motors: &[f64; NUM_MOTORS]) {
        *self = Self::new(ambient);
        for (index, value) in motors.iter().enumerate() {
            self.temperatures[index] = *value;
        }
        self.temperatures[COMPUTER] = ambient + model.computer_steady_offset();
        self.temperatures[AMBIENT] = ambient;
        self.peak_c = motors.iter().copied().fold(f64::MIN, f64::max) as f32;
    }

    /// Records one physics substep's joint torques (N m) and speeds (rad/s).
    pub fn accumulate(&mut self, torques: &[f32], joint_speeds: &[f32]) {
        for index in 0..NUM_MOTORS {
            self.torque_squares[index] += torques[index] * torques[index];
            self.speed_sums[index] += joint_speeds[index].abs();
        }
        self.samples += 1;
    }

    /// Closes the interval: RMS torque and mean speed in, model step at body speed `speed` (m/s).
    pub fn advance(&mut self, model: &ThermalModel, speed: f32, episode_time_s: f32) {
        let samples = self.samples.max(1) as f32;
        let mut rms = [0.0f32; NUM_MOTORS];
        let mut mean_speed = [0.0f32; NUM_MOTORS];
        for index in 0..NUM_MOTORS {
            rms[index] = (self.torque_squares[index] / samples).sqrt();
            mean_speed[index] = self.speed_sums[index] / samples;
        }
        let heat = model.heat_inputs(&rms, &mean_speed, &self.temperatures);
        let before = self.temperatures;
        model.step(&mut self.temperatures, &heat, f64::from(speed));
        let interval = model.params.interval_s;
        for index in 0..NUM_MOTORS {
            self.rates[index] = ((self.temperatures[index] - before[index]) / interval) as f32;
            let temperature = self.temperatures[index] as f32;
            self.peak_c = self.peak_c.max(temperature);
            if self.first_overheat.is_none() && temperature > model.params.max_temperature_c as f32 {
                self.first_overheat = Some(OverheatEvent { time_s: episode_time_s, motor: index });
            }
        }
        self.torque_squares = [0.0; NUM_MOTORS];
        self.speed_sums = [0.0; NUM_MOTORS];
        self.samples = 0;
    }

    /// Motor temperatures, C, shape [12].
    pub fn motor_temperatures(&self) -> [f32; NUM_MOTORS] {
        let mut values = [0.0; NUM_MOTORS];
        for (index, value) in values.iter_mut().enumerate() {
            *value = self.temperatures[index] as f32;
        }
        values
    }

    /// Applies the protection mode to the commanded torques (N m) of motors above T_max.
    pub fn protect(&self, protection: Protection, max_temperature: f64, torques: &mut [f32]) {
        let factor = match protection {
            Protection::Off => return,
            Protection::Cut => 0.0,
            Protection::Derate { factor } => factor,
        };
        for (index, torque) in torques.iter_mut().enumerate().take(NUM_MOTORS) {
            if self.temperatures[index] > max_temperature {
                *torque *= factor;
            }
        }
    }
}

fn draw(rng: &mut ChaCha8Rng, range: [f32; 2]) -> f32 {
    if range[1] <= range[0] {
        return range[0];
    }
    rng.random_range(range[0]..=range[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Share of 4000 robots whose hottest motor starts below 50 C, and the widest spread within a robot.
    fn cold_share_and_spread(draw: InitialMotorDraw) -> (f64, f64) {
        use rand::SeedableRng;
        let model = ThermalModel::a1();
        let config = ThermalConfig { initial_motor_draw: draw, ..ThermalConfig::default() };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut state = MotorThermalState::new(25.0);
        let (mut cold, mut widest) = (0usize, 0.0f64);
        for _ in 0..4000 {
            state.randomise(&model, &config, &mut rng);
            let motors = state.motor_temperatures();
            assert!(motors.iter().all(|t| (35.0..=70.0).contains(t)), "{motors:?}");
            let hottest = motors.iter().cloned().fold(f32::MIN, f32::max);
            let coldest = motors.iter().cloned().fold(f32::MAX, f32::min);
            cold += usize::from(hottest < 50.0);
            widest = widest.max(f64::from(hottest - coldest));
        }
        (cold as f64 / 4000.0, widest)
    }

    #[test]
    fn per_robot_draws_give_cold_robots_that_per_motor_draws_do_not() {
        // Per motor: P(hottest < 50) = (15 / 35)^12 = 3.9e-5.
        let (cold, widest) = cold_share_and_spread(InitialMotorDraw::PerMotor);
        assert!(cold < 0.002, "{cold}");
        assert!(widest > 25.0, "{widest}");
        // Per robot, spread 5: P = (10 + int_45^55 ((55 - b) / 10)^12 db) / 35 = (10 + 10 / 13) / 35 = 0.3077.
        let (cold, widest) = cold_share_and_spread(InitialMotorDraw::PerRobot { spread_c: 5.0 });
        assert!((cold - 0.3077).abs() < 0.03, "{cold}");
        assert!(widest <= 10.0 + 1e-4, "{widest}");
    }

    #[test]
    fn protection_cuts_only_hot_motors() {
        let model = ThermalModel::a1();
        let mut state = MotorThermalState::new(25.0);
        let mut motors = [40.0; NUM_MOTORS];
        motors[5] = 61.0;
        state.set(&model, 25.0, &motors);
        let mut torques = [10.0f32; NUM_MOTORS];
        state.protect(Protection::Cut, 60.0, &mut torques);
        assert_eq!(torques[5], 0.0);
        assert_eq!(torques[4], 10.0);
        let mut torques = [10.0f32; NUM_MOTORS];
        state.protect(Protection::Derate { factor: 0.5 }, 60.0, &mut torques);
        assert_eq!(torques[5], 5.0);
    }

    #[test]
    fn an_overheat_is_recorded_with_time_and_motor() {
        let model = ThermalModel::a1();
        let mut state = MotorThermalState::new(25.0);
        let mut motors = [30.0; NUM_MOTORS];
        motors[8] = 59.99;
        state.set(&model, 25.0, &motors);
        let mut torques = [0.0f32; NUM_MOTORS];
        torques[8] = 30.0;
        for step in 0..50 {
            state.accumulate(&torques, &[0.0; NUM_MOTORS]);
            state.advance(&model, 0.0, step as f32 * 0.02);
        }
        let event = state.first_overheat.expect("the heated knee crosses 60 C");
        assert_eq!(event.motor, 8);
        assert!(state.peak_c > 60.0);
    }
}
