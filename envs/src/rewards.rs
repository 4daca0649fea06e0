//! Table I of the paper, one named function per term (unweighted; the env multiplies each by its
//! weight and the policy dt, as legged_gym does, and does not clip the total at zero).
//!
//! Readings follow HIMLoco: orientation penalises ||g_xy||^2; body height is measured above the mean
//! terrain height under the base; foot clearance compares each foot's z in the base frame with the
//! target and weights the squared error by the foot's horizontal speed in the base frame.

use crate::thermal::{ThermalWeighting, NUM_MOTORS};

/// exp(-||cmd_xy - v_xy||^2 / sigma); velocities in the base frame, m/s.
pub fn tracking_lin_vel(command_xy: [f32; 2], velocity_xy: [f32; 2], sigma: f32) -> f32 {
    let error = (command_xy[0] - velocity_xy[0]).powi(2) + (command_xy[1] - velocity_xy[1]).powi(2);
    (-error / sigma).exp()
}

/// exp(-(cmd_yaw - w_z)^2 / sigma); rad/s.
pub fn tracking_ang_vel(command_yaw: f32, yaw_rate: f32, sigma: f32) -> f32 {
    (-(command_yaw - yaw_rate).powi(2) / sigma).exp()
}

/// v_z^2, base frame, (m/s)^2.
pub fn lin_vel_z(velocity_z: f32) -> f32 {
    velocity_z * velocity_z
}

/// ||w_xy||^2, base frame, (rad/s)^2.
pub fn ang_vel_xy(angular_velocity: [f32; 3]) -> f32 {
    angular_velocity[0].powi(2) + angular_velocity[1].powi(2)
}

/// ||g_xy||^2 of the projected gravity (unit vector in the base frame).
pub fn orientation(projected_gravity: [f32; 3]) -> f32 {
    projected_gravity[0].powi(2) + projected_gravity[1].powi(2)
}

/// ||ddq||^2 with ddq = (dq - dq_last) / dt, (rad/s^2)^2.
pub fn dof_acc(dq: &[f32], dq_last: &[f32], dt: f32) -> f32 {
    dq.iter().zip(dq_last).map(|(now, last)| ((now - last) / dt).powi(2)).sum()
}

/// (h_target - h)^2 with h = base z minus the mean terrain height of the scan, m^2.
pub fn base_height(base_z: f32, mean_terrain_height: f32, target: f32) -> f32 {
    (target - (base_z - mean_terrain_height)).powi(2)
}

/// sum_i (p_target - p_z^i)^2 * ||v_xy^i||; foot positions and velocities in the base frame.
pub fn foot_clearance(foot_z_base: [f32; 4], foot_speed_xy_base: [f32; 4], target: f32) -> f32 {
    foot_z_base.iter().zip(foot_speed_xy_base).map(|(z, speed)| (target - z).powi(2) * speed).sum()
}

/// legged_gym's torques term: sum tau^2, (N m)^2.
pub fn torques(torques: &[f32]) -> f32 {
    torques.iter().map(|value| value * value).sum()
}

/// legged_gym's dof_pos_limits term: how far each joint is beyond its soft limits [low, high], rad, summed.
pub fn dof_pos_limits(q: &[f32], soft_limits: &[[f32; 2]]) -> f32 {
    q.iter().zip(soft_limits).map(|(value, [low, high])| (low - value).max(0.0) + (value - high).max(0.0)).sum()
}

/// legged_gym's feet_air_time term, one policy step: the state is each foot's time in the air (s) and
/// its contact of the last step. A foot counts as in contact when it or its last contact is (contact
/// filtering); at a touch-down it pays air time - 0.5 s; nothing is paid when the planar command is
/// below 0.1 m/s. Updates the state and returns the unweighted term.
pub fn feet_air_time(
    air_time: &mut [f32; 4],
    last_contacts: &mut [bool; 4],
    contacts: [bool; 4],
    command_xy: [f32; 2],
    dt: f32,
) -> f32 {
    let mut reward = 0.0;
    for foot in 0..4 {
        let filtered = contacts[foot] || last_contacts[foot];
        let first_contact = air_time[foot] > 0.0 && filtered;
        air_time[foot] += dt;
        if first_contact {
            reward += air_time[foot] - 0.5;
        }
        if filtered {
            air_time[foot] = 0.0;
        }
    }
    *last_contacts = contacts;
    if command_xy[0].hypot(command_xy[1]) > 0.1 {
        reward
    } else {
        0.0
    }
}

/// ||a_t - a_{t-1}||^2 of the raw policy outputs.
pub fn action_rate(action: &[f32], last_action: &[f32]) -> f32 {
    action.iter().zip(last_action).map(|(now, last)| (now - last).powi(2)).sum()
}

/// ||a_t - 2 a_{t-1} + a_{t-2}||^2 of the raw policy outputs.
pub fn smoothness(action: &[f32], last_action: &[f32], last_last_action: &[f32]) -> f32 {
    action
        .iter()
        .zip(last_action)
        .zip(last_last_action)
        .map(|((now, last), before)| (now - 2.0 * last + before).powi(2))
        .sum()
}

/// Everything Table I needs about one step, base-frame quantities in SI units.
pub struct StepQuantities<'a> {
    /// Velocity command (vx, vy, yaw rate).
    pub commands: [f32; 3],
    /// Base linear velocity, m/s.
    pub lin_vel: [f32; 3],
    /// Base angular velocity, rad/s.
    pub ang_vel: [f32; 3],
    /// Projected gravity.
    pub gravity: [f32; 3],
    /// Joint velocities now and one policy step ago, rad/s.
    pub dq: &'a [f32],
    /// Joint velocities one policy step ago, rad/s.
    pub dq_last: &'a [f32],
    /// Base z minus the mean terrain height of the scan is computed from these, m.
    pub base_z: f32,
    /// Mean terrain height under the base scan, m.
    pub mean_terrain_height: f32,
    /// Foot z in the base frame, m.
    pub foot_z: [f32; 4],
    /// Foot horizontal speed in the base frame, m/s.
    pub foot_speed: [f32; 4],
    /// Actions the action terms apply to (nominal in stage 1, residual in stage 2): now, t-1, t-2.
    pub actions: [&'a [f32]; 3],
}

/// Number of Table I terms (the first entries of [`REWARD_TERMS`]).
pub const NUM_NOMINAL_TERMS: usize = 10;
/// Number of reward terms an episode report sums.
pub const NUM_REWARD_TERMS: usize = 14;
/// The reward terms an episode report sums, each weighted and times dt: Table I's in its order,
/// legged_gym's extra terms together, R_th and R_reg (zero outside their stages), termination.
pub const REWARD_TERMS: [&str; NUM_REWARD_TERMS] = [
    "tracking_lin_vel",
    "tracking_ang_vel",
    "lin_vel_z",
    "ang_vel_xy",
    "orientation",
    "dof_acc",
    "base_height",
    "foot_clearance",
    "action_rate",
    "smoothness",
    "legged_gym_extra",
    "thermal",
    "residual_regularisation",
    "termination",
];

/// Table I's terms of one step, each weighted, without the dt factor, in [`REWARD_TERMS`]' order.
pub fn nominal_terms(
    weights: &crate::config::RewardConfig,
    step: &StepQuantities,
    dt: f32,
) -> [f32; NUM_NOMINAL_TERMS] {
    let sigma = weights.tracking_sigma;
    let [action, last, before] = step.actions;
    [
        weights.tracking_lin_vel
            * tracking_lin_vel([step.commands[0], step.commands[1]], [step.lin_vel[0], step.lin_vel[1]], sigma),
        weights.tracking_ang_vel * tracking_ang_vel(step.commands[2], step.ang_vel[2], sigma),
        weights.lin_vel_z * lin_vel_z(step.lin_vel[2]),
        weights.ang_vel_xy * ang_vel_xy(step.ang_vel),
        weights.orientation * orientation(step.gravity),
        weights.dof_acc * dof_acc(step.dq, step.dq_last, dt),
        weights.base_height * base_height(step.base_z, step.mean_terrain_height, weights.base_height_target),
        weights.foot_clearance * foot_clearance(step.foot_z, step.foot_speed, weights.foot_clearance_target),
        weights.action_rate * action_rate(action, last),
        weights.smoothness * smoothness(action, last, before),
    ]
}

/// The weighted sum of Table I (R_nom) without the dt factor and without the termination term (added
/// by the caller after the optional clipping at zero, as legged_gym does), and its two tracking
/// terms, from [`nominal_terms`]: (tracking + tracking) + penalties summed in order.
pub fn nominal_reward(terms: &[f32; NUM_NOMINAL_TERMS]) -> (f32, f32, f32) {
    let penalties = terms[3..].iter().fold(terms[2], |sum, term| sum + term);
    (terms[0] + terms[1] + penalties, terms[0], terms[1])
}

/// R_reg of eq. 8 without the dt factor: w_reg ||a_res||^2.
pub fn residual_regularisation(weight: f32, residual: &[f32]) -> f32 {
    weight * residual.iter().map(|value| value * value).sum::<f32>()
}

/// The weight of motor temperature `temperature` (C) in R_th.
pub fn thermal_weight(weighting: ThermalWeighting, sigma: f32, max_temperature: f32, temperature: f32) -> f32 {
    let margin = sigma * (max_temperature - temperature);
    match weighting {
        ThermalWeighting::Printed => (-margin.min(0.0)).exp(),
        ThermalWeighting::Clipped => (-margin.max(0.0)).exp(),
        ThermalWeighting::Unclipped => (-margin).exp(),
    }
}

/// R_th of eq. 7 without the dt factor: w_th sum_i dT_i/dt weight(T_i).
pub fn thermal_reward(
    weighting: ThermalWeighting,
    weight: f32,
    sigma: f32,
    max_temperature: f32,
    rates: &[f32; NUM_MOTORS],
    temperatures: &[f32; NUM_MOTORS],
) -> f32 {
    let sum: f32 = rates
        .iter()
        .zip(temperatures)
        .map(|(rate, temperature)| rate * thermal_weight(weighting, sigma, max_temperature, *temperature))
        .sum();
    weight * sum
}

/// R_res of eq. 6, the residual stage's reward: R_th + R_reg + R_nom (each already weighted, without
/// the dt factor), summed as (R_nom + R_th) + R_reg so that it rounds as it always has.
pub fn residual_reward(thermal: f32, regularisation: f32, nominal: f32) -> f32 {
    nominal + thermal + regularisation
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(actual: f32, expected: f32) {
        assert!((actual - expected).abs() < 1e-6 * expected.abs().max(1.0), "{actual} != {expected}");
    }

    #[test]
    fn tracking_terms_by_hand() {
        // error^2 = 0.3^2 + 0.4^2 = 0.25 -> exp(-1)
        close(tracking_lin_vel([1.0, 0.5], [0.7, 0.1], 0.25), (-1.0f32).exp());
        close(tracking_lin_vel([0.5, 0.0], [0.5, 0.0], 0.25), 1.0);
        // (1 - 0.5)^2 / 0.25 = 1
        close(tracking_ang_vel(1.0, 0.5, 0.25), (-1.0f32).exp());
    }

    #[test]
    fn penalty_terms_by_hand() {
        close(lin_vel_z(-0.3), 0.09);
        close(ang_vel_xy([0.1, -0.2, 5.0]), 0.05);
        // gravity tilted: only the xy part counts; upright gives 0 although ||g|| = 1.
        close(orientation([0.0, 0.0, -1.0]), 0.0);
        close(orientation([0.6, 0.0, -0.8]), 0.36);
        close(dof_acc(&[1.0, 0.0], &[0.0, 0.02], 0.02), 2500.0 + 1.0);
        // base 0.40 above mean terrain 0.05 -> h = 0.35, target 0.38 -> 0.0009
        close(base_height(0.40, 0.05, 0.38), 0.0009);
        // one foot at -0.25 moving at 2 m/s -> 0.05^2 * 2; a foot at the target costs nothing
        close(foot_clearance([-0.25, -0.2, -0.1, -0.2], [2.0, 3.0, 0.0, 0.0], -0.2), 0.005);
        close(action_rate(&[1.0, 2.0], &[0.5, 2.5]), 0.5);
        // 1 - 2*0.5 + 0 = 0; 3 - 2*1 + 1 = 2 -> 4
        close(smoothness(&[1.0, 3.0], &[0.5, 1.0], &[0.0, 1.0]), 4.0);
        close(torques(&[3.0, -4.0]), 25.0);
        // soft limits [-1, 1] and [0, 2]: 1.5 is 0.5 over, -0.5 is 0.5 under
        close(dof_pos_limits(&[1.5, -0.5, 0.3], &[[-1.0, 1.0], [0.0, 2.0], [0.0, 2.0]]), 1.0);
    }

    #[test]
    fn feet_air_time_pays_at_touch_down_as_legged_gym() {
        let dt = 0.02;
        let (mut air, mut last) = ([0.0f32; 4], [true; 4]);
        let moving = [0.5, 0.0];
        // Foot 0 lifts for 40 steps (0.8 s); the others stay down.
        let mut total = 0.0;
        for step in 0..41 {
            let contact = [step == 40, true, true, true];
            total += feet_air_time(&mut air, &mut last, contact, moving, dt);
        }
        // Step 0 still counts as contact (filtered with the last contact); the air time then grows for
        // steps 1..=39 and is paid at step 40 (39 + 1 steps of 0.02 s = 0.8 s).
        close(total, 0.8 - 0.5);
        assert_eq!(air, [0.0; 4]);
        // No pay without a planar command.
        let (mut air, mut last) = ([0.3f32, 0.0, 0.0, 0.0], [false; 4]);
        close(feet_air_time(&mut air, &mut last, [true; 4], [0.05, 0.0], dt), 0.0);
    }
    #[test]
    fn the_three_readings_of_eq_7_by_hand() {
        let weight = |reading, t| thermal_weight(reading, 0.35, 60.0, t);
        // As printed: 1 below T_max; exp(0.35 * 5) above.
        assert_eq!(weight(ThermalWeighting::Printed, 30.0), 1.0);
        assert!((weight(ThermalWeighting::Printed, 65.0) - 1.75f32.exp()).abs() < 1e-5);
        // Clipped: exp(-0.35 * 30) = 2.75e-5 at 30 C, exp(-3.5) = 0.0302 at 50 C, 1 above.
        assert!((weight(ThermalWeighting::Clipped, 30.0) - (-10.5f32).exp()).abs() < 1e-9);
        assert!((weight(ThermalWeighting::Clipped, 50.0) - 0.030197).abs() < 1e-5);
        assert_eq!(weight(ThermalWeighting::Clipped, 70.0), 1.0);
        // Unclipped: same below, exp(3.5) = 33.1 at 70 C.
        assert!((weight(ThermalWeighting::Unclipped, 50.0) - 0.030197).abs() < 1e-5);
        assert!((weight(ThermalWeighting::Unclipped, 70.0) - 33.115).abs() < 1e-2);
    }

    #[test]
    fn thermal_reward_penalises_heating_of_hot_motors() {
        let mut rates = [0.0f32; NUM_MOTORS];
        let mut temperatures = [30.0f32; NUM_MOTORS];
        rates[2] = 0.1;
        temperatures[2] = 60.0;
        // -1000 * 0.1 C/s * 1
        let reward = thermal_reward(ThermalWeighting::Clipped, -1000.0, 0.35, 60.0, &rates, &temperatures);
        assert!((reward + 100.0).abs() < 1e-3, "{reward}");
        // a cooling hot motor is rewarded
        rates[2] = -0.1;
        assert!(thermal_reward(ThermalWeighting::Clipped, -1000.0, 0.35, 60.0, &rates, &temperatures) > 99.9);
    }

    #[test]
    fn eq_6_adds_the_three_terms() {
        assert_eq!(residual_reward(-0.5, -0.25, 1.0), 0.25);
    }
}
