//! The velocity command of an env: drawn at each resample, and in heading mode steered every
//! policy step toward a drawn heading (legged_gym's and HIMLoco's `heading_command`).

use std::f32::consts::PI;

use super::{sample, Env, EnvShared};

/// legged_gym's heading-mode gain: yaw-rate command per radian of heading error, 1/s.
const HEADING_GAIN: f32 = 0.5;

/// The yaw-rate command, rad/s, that steers heading `yaw` (rad) toward `target` (rad):
/// `HEADING_GAIN` times the wrapped error, clipped to `range` (legged_gym
/// `clip(0.5 * wrap_to_pi(heading_cmd - heading), -2, 2)`).
pub(crate) fn heading_yaw_rate(target: f32, yaw: f32, range: [f32; 2]) -> f32 {
    let error = wrap_to_pi(target - yaw);
    (HEADING_GAIN * error).clamp(range[0], range[1].max(range[0]))
}

/// `angle` wrapped into [-pi, pi), rad.
fn wrap_to_pi(angle: f32) -> f32 {
    (angle + PI).rem_euclid(2.0 * PI) - PI
}

impl Env {
    /// Draws a new command; `yaw` is the base's heading now, rad. Without heading mode the yaw
    /// rate is drawn from its range; with it (in a `heading_share` of the resamples) a target
    /// heading is drawn from U[-pi, pi] and the yaw rate follows from [`heading_yaw_rate`].
    /// Planar commands under `zero_below` are zeroed.
    pub(super) fn sample_commands(&mut self, shared: &EnvShared, yaw: f32) {
        let commands = &shared.config.commands;
        let vx = sample(&mut self.rng, commands.lin_vel_x);
        let vy = sample(&mut self.rng, commands.lin_vel_y);
        // A share of 1 draws nothing, so the random stream of a heading-only run stays as it was.
        self.steering_to_heading = commands.heading_command
            && (commands.heading_share >= 1.0 || sample(&mut self.rng, [0.0, 1.0]) < commands.heading_share);
        let yaw_rate = if self.steering_to_heading {
            self.target_heading = sample(&mut self.rng, [-PI, PI]);
            heading_yaw_rate(self.target_heading, yaw, commands.ang_vel_yaw)
        } else {
            sample(&mut self.rng, commands.ang_vel_yaw)
        };
        let planar_small = (vx * vx + vy * vy).sqrt() < commands.zero_below;
        self.commands = if planar_small { [0.0, 0.0, yaw_rate] } else { [vx, vy, yaw_rate] };
    }

    /// When this resample steers to a heading, recomputes the yaw-rate command from the base's
    /// heading `yaw` (rad) now; otherwise leaves the command as drawn.
    pub(super) fn steer_to_heading(&mut self, shared: &EnvShared, yaw: f32) {
        if !self.steering_to_heading {
            return;
        }
        self.commands[2] = heading_yaw_rate(self.target_heading, yaw, shared.config.commands.ang_vel_yaw);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_heading_error_is_wrapped_and_the_rate_clipped_as_in_legged_gym() {
        let range = [-2.0, 2.0];
        // 0.5 rad to the left: 0.25 rad/s left.
        assert!((heading_yaw_rate(0.5, 0.0, range) - 0.25).abs() < 1e-6);
        // From 3 rad to -3 rad the short way is +0.283 rad (across pi), not -6 rad.
        let across = heading_yaw_rate(-3.0, 3.0, range);
        assert!((across - 0.5 * (2.0 * PI - 6.0)).abs() < 1e-5, "{across}");
        // At most half a turn of error: 0.5 pi < 2, so the paper's range never clips; a narrower one does.
        assert!((heading_yaw_rate(3.0, -0.1, range) - 0.5 * 3.1).abs() < 1e-5);
        assert_eq!(heading_yaw_rate(3.1, 0.0, [-1.0, 1.0]), 1.0);
        assert_eq!(heading_yaw_rate(-3.1, 0.0, [-1.0, 1.0]), -1.0);
        // On target: no turn.
        assert_eq!(heading_yaw_rate(1.2, 1.2, range), 0.0);
    }

    #[test]
    fn wrapping_keeps_angles_in_one_turn() {
        for angle in [-10.0f32, -PI, -1.0, 0.0, 1.0, PI - 1e-3, 7.0, 20.0] {
            let wrapped = wrap_to_pi(angle);
            assert!((-PI..PI).contains(&wrapped), "{angle} -> {wrapped}");
            let turns = (angle - wrapped) / (2.0 * PI);
            assert!((turns - turns.round()).abs() < 1e-4, "{angle} -> {wrapped}");
        }
    }
}
