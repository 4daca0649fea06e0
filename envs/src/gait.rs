//! A scripted open-loop trot, used by the demo and the thermal calibration scenario.
//!
//! Diagonal pairs (FL+RR, FR+RL) alternate; in swing a leg flexes thigh and knee (lifting the foot)
//! and its thigh sweeps forward, in stance it sweeps back, which walks the robot forward.

use crate::layout::NUM_JOINTS;

/// Parameters of the trot, in joint offsets from the default pose (rad).
#[derive(Debug, Clone, Copy)]
pub struct TrotGait {
    /// Gait frequency, Hz.
    pub frequency_hz: f32,
    /// Thigh sweep amplitude, rad (forward/back).
    pub thigh_sweep: f32,
    /// Extra knee flexion at mid-swing, rad.
    pub knee_lift: f32,
    /// Thigh offset at mid-swing, rad (negative flexes the hip forward).
    pub hip_lift: f32,
}

impl Default for TrotGait {
    fn default() -> Self {
        Self { frequency_hz: 3.0, thigh_sweep: 0.3, knee_lift: 0.6, hip_lift: -0.4 }
    }
}

impl TrotGait {
    /// Raw policy actions at time `t` (s) for the given action scale, shape [12].
    pub fn actions(&self, time_s: f32, action_scale: f32) -> [f32; NUM_JOINTS] {
        self.steered_actions(time_s, action_scale, 0.0, 1.0)
    }

    /// As [`Self::actions`] with the sweep scaled by `gain` (speed control), and a turn term in [-1, 1]: positive sweeps the right legs further
    /// than the left ones, which turns the robot left (a heading controller closes the loop).
    pub fn steered_actions(&self, time_s: f32, action_scale: f32, turn: f32, gain: f32) -> [f32; NUM_JOINTS] {
        let mut actions = [0.0; NUM_JOINTS];
        let phase = 2.0 * std::f32::consts::PI * self.frequency_hz * time_s;
        // Legs in order FL, FR, RL, RR: FL and RR share a phase.
        let leg_phase = [0.0, std::f32::consts::PI, std::f32::consts::PI, 0.0];
        for leg in 0..4 {
            let angle = phase + leg_phase[leg];
            let swing = angle.sin().max(0.0);
            // Legs 0 and 2 are left (FL, RL), 1 and 3 right (FR, RR).
            let side = if leg % 2 == 0 { -1.0 } else { 1.0 };
            let sweep = gain * self.thigh_sweep * (1.0 + side * turn.clamp(-1.0, 1.0));
            let thigh = sweep * angle.cos() + self.hip_lift * swing;
            let calf = -self.knee_lift * swing * 2.0;
            actions[3 * leg + 1] = thigh / action_scale;
            actions[3 * leg + 2] = calf / action_scale;
        }
        actions
    }

    /// Turn term that holds heading `target_yaw` (rad) given the base yaw (rad) and yaw rate (rad/s).
    pub fn heading_turn(target_yaw: f32, yaw: f32, yaw_rate: f32) -> f32 {
        let error =
            (target_yaw - yaw + std::f32::consts::PI).rem_euclid(2.0 * std::f32::consts::PI) - std::f32::consts::PI;
        (2.0 * error - 0.3 * yaw_rate).clamp(-1.0, 1.0)
    }
}

/// A trot that holds a heading and a forward speed with two proportional loops around [`TrotGait`].
#[derive(Debug, Clone, Copy)]
pub struct TrotController {
    /// The open-loop gait.
    pub gait: TrotGait,
    /// Target forward speed, m/s.
    pub target_speed: f32,
    /// Target heading, rad.
    pub target_yaw: f32,
    gain: f32,
}

impl TrotController {
    /// A controller for `target_speed` (m/s) along heading 0.
    pub fn new(target_speed: f32) -> Self {
        Self { gait: TrotGait::default(), target_speed, target_yaw: 0.0, gain: 1.0 }
    }

    /// Actions at `time_s` from the base yaw (rad), yaw rate (rad/s) and the forward and lateral
    /// speeds (m/s, in the target heading's frame).
    pub fn actions(
        &mut self,
        time_s: f32,
        action_scale: f32,
        yaw: f32,
        yaw_rate: f32,
        forward_speed: f32,
        lateral_speed: f32,
    ) -> [f32; NUM_JOINTS] {
        // Integral-like adaptation of the sweep gain towards the target speed, bounded.
        self.gain = (self.gain + 0.01 * (self.target_speed - forward_speed)).clamp(0.3, 1.8);
        // Crabbing sideways is countered by heading slightly against it.
        let heading = self.target_yaw - (0.6 * lateral_speed).clamp(-0.3, 0.3);
        let turn = TrotGait::heading_turn(heading, yaw, yaw_rate);
        self.gait.steered_actions(time_s, action_scale, turn, self.gain)
    }
}
