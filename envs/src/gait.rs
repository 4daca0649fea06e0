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
}

impl Default for TrotGait {
    fn default() -> Self {
        Self { frequency_hz: 2.0, thigh_sweep: 0.15, knee_lift: 0.35 }
    }
}

impl TrotGait {
    /// Raw policy actions at time `t` (s) for the given action scale, shape [12].
    pub fn actions(&self, time_s: f32, action_scale: f32) -> [f32; NUM_JOINTS] {
        let mut actions = [0.0; NUM_JOINTS];
        let phase = 2.0 * std::f32::consts::PI * self.frequency_hz * time_s;
        // Legs in order FL, FR, RL, RR: FL and RR share a phase.
        let leg_phase = [0.0, std::f32::consts::PI, std::f32::consts::PI, 0.0];
        for leg in 0..4 {
            let angle = phase + leg_phase[leg];
            let swing = angle.sin().max(0.0);
            let thigh = -self.thigh_sweep * angle.cos() + 0.6 * self.knee_lift * swing;
            let calf = -self.knee_lift * swing * 2.0;
            actions[3 * leg + 1] = thigh / action_scale;
            actions[3 * leg + 2] = calf / action_scale;
        }
        actions
    }
}
