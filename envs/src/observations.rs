//! Observation frames, histories and critic inputs with legged_gym's scales and noise.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::ObservationConfig;
use crate::layout::{HISTORY_LENGTH, NUM_JOINTS};

/// Raw quantities a frame is built from (base frame, SI units).
pub struct FrameInputs<'a> {
    /// Base linear velocity in the base frame, m/s (written only when the config observes it).
    pub lin_vel: [f32; 3],
    /// Velocity command: vx, vy (m/s), yaw rate (rad/s).
    pub commands: [f32; 3],
    /// Base angular velocity, rad/s.
    pub ang_vel: [f32; 3],
    /// Projected gravity (unit vector).
    pub gravity: [f32; 3],
    /// Joint positions, rad, shape [12].
    pub q: &'a [f32],
    /// Joint velocities, rad/s, shape [12].
    pub dq: &'a [f32],
    /// Default joint positions, rad, shape [12].
    pub q0: &'a [f32],
    /// Raw policy output of the last step, shape [12].
    pub last_action: &'a [f32],
}

/// Command scales of legged_gym: (lin_vel, lin_vel, ang_vel) = (2, 2, 0.25).
pub fn command_scales(config: &ObservationConfig) -> [f32; 3] {
    [config.lin_vel_scale, config.lin_vel_scale, config.ang_vel_scale]
}

fn noise(rng: &mut Option<&mut ChaCha8Rng>, amplitude: f32) -> f32 {
    match rng {
        Some(rng) if amplitude != 0.0 => amplitude * (2.0 * rng.random::<f32>() - 1.0),
        _ => 0.0,
    }
}

/// Writes the 45-value proprioceptive frame (plus 12 temperatures when given; headed by the base
/// linear velocity when `config.base_lin_vel`), noisy when configured.
///
/// Noise is uniform, amplitude = noise scale x noise level x observation scale (legged_gym), drawn
/// from `rng` when given and enabled in the config.
pub fn write_frame(
    inputs: &FrameInputs,
    config: &ObservationConfig,
    temperatures: Option<&[f32]>,
    out: &mut [f32],
    rng: Option<&mut ChaCha8Rng>,
) {
    let level = config.noise_level;
    let mut rng = if config.noise { rng } else { None };
    let mut cursor = 0;
    let mut put = |value: f32, out: &mut [f32]| {
        out[cursor] = value.clamp(-config.clip, config.clip);
        cursor += 1;
    };
    if config.base_lin_vel {
        for axis in 0..3 {
            let amplitude = config.noise_lin_vel * level * config.lin_vel_scale;
            put(inputs.lin_vel[axis] * config.lin_vel_scale + noise(&mut rng, amplitude), out);
        }
    }
    let scales = command_scales(config);
    for axis in 0..3 {
        put(inputs.commands[axis] * scales[axis], out);
    }
    for axis in 0..3 {
        let amplitude = config.noise_ang_vel * level * config.ang_vel_scale;
        put(inputs.ang_vel[axis] * config.ang_vel_scale + noise(&mut rng, amplitude), out);
    }
    for axis in 0..3 {
        put(inputs.gravity[axis] + noise(&mut rng, config.noise_gravity * level), out);
    }
    for joint in 0..NUM_JOINTS {
        put(inputs.q[joint] - inputs.q0[joint] + noise(&mut rng, config.noise_dof_pos * level), out);
    }
    for joint in 0..NUM_JOINTS {
        let amplitude = config.noise_dof_vel * level * config.dof_vel_scale;
        put(inputs.dq[joint] * config.dof_vel_scale + noise(&mut rng, amplitude), out);
    }
    for joint in 0..NUM_JOINTS {
        put(inputs.last_action[joint], out);
    }
    if let Some(temperatures) = temperatures {
        for value in temperatures {
            put((value - config.temperature_offset) / config.temperature_scale, out);
        }
    }
    debug_assert_eq!(cursor, out.len(), "frame layout and writer disagree");
}

/// Shifts the history by one frame and puts `frame` first (newest first).
///
/// The history rule after a reset (shared by actor and learner): when `fresh` is set, every slot
/// holds a copy of the first frame of the new episode.
pub fn push_history(history: &mut [f32], frame: &[f32], fresh: bool) {
    let size = frame.len();
    debug_assert_eq!(history.len(), HISTORY_LENGTH * size);
    if fresh {
        for slot in history.chunks_exact_mut(size) {
            slot.copy_from_slice(frame);
        }
        return;
    }
    history.copy_within(0..(HISTORY_LENGTH - 1) * size, size);
    history[..size].copy_from_slice(frame);
}

/// Size of the privileged tail of every critic input: lin vel 3 + force 3 + heights 187.
pub const PRIVILEGED_SIZE: usize = 3 + 3 + crate::layout::NUM_HEIGHT_POINTS;

/// Writes the critic's privileged tail: base lin vel x 2, force x force_scale, heights.
///
/// Heights are clip(base_z - 0.5 - h, -1, 1) x height_scale (legged_gym).
pub fn write_privileged(
    config: &ObservationConfig,
    lin_vel: [f32; 3],
    external_force: [f32; 3],
    base_z: f32,
    heights: &[f32],
    out: &mut [f32],
) {
    debug_assert_eq!(out.len(), PRIVILEGED_SIZE);
    for axis in 0..3 {
        out[axis] = lin_vel[axis] * config.lin_vel_scale;
        out[3 + axis] = external_force[axis] * config.force_scale;
    }
    for (slot, height) in out[6..].iter_mut().zip(heights) {
        *slot = (base_z - 0.5 - height).clamp(-1.0, 1.0) * config.height_scale;
    }
}

/// Writes the residual observation of eq. 5: cmd, ang vel, gravity, q - q0, dq, temperatures,
/// latent (left at zero at `latent`: the frozen encoder fills it), last residual action.
#[allow(clippy::too_many_arguments)]
pub fn write_residual(
    inputs: &FrameInputs,
    config: &ObservationConfig,
    temperatures: &[f32],
    last_residual: &[f32],
    latent: (usize, usize),
    out: &mut [f32],
    rng: Option<&mut ChaCha8Rng>,
) {
    // The first 33 values are the frame's without its last action.
    let mut frame = [0.0f32; 45];
    write_frame(inputs, config, None, &mut frame, rng);
    out[..33].copy_from_slice(&frame[..33]);
    for (slot, value) in out[33..45].iter_mut().zip(temperatures) {
        *slot = ((value - config.temperature_offset) / config.temperature_scale).clamp(-config.clip, config.clip);
    }
    let (offset, size) = latent;
    out[offset..offset + size].fill(0.0);
    out[offset + size..].copy_from_slice(last_residual);
    debug_assert_eq!(out.len(), offset + size + last_residual.len());
}

/// The 187 scan points, x = -0.8..0.8 (17) by y = -0.5..0.5 (11), m; x outer, as legged_gym's meshgrid.
pub fn scan_points() -> Vec<[f32; 2]> {
    let mut points = Vec::with_capacity(187);
    for ix in 0..17 {
        for iy in 0..11 {
            points.push([-0.8 + 0.1 * ix as f32, -0.5 + 0.1 * iy as f32]);
        }
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn history_is_newest_first_and_fresh_fills_every_slot() {
        let mut history = vec![0.0; HISTORY_LENGTH * 2];
        push_history(&mut history, &[1.0, 1.5], true);
        assert_eq!(history, vec![1.0, 1.5, 1.0, 1.5, 1.0, 1.5, 1.0, 1.5, 1.0, 1.5, 1.0, 1.5]);
        push_history(&mut history, &[2.0, 2.5], false);
        push_history(&mut history, &[3.0, 3.5], false);
        assert_eq!(&history[..6], &[3.0, 3.5, 2.0, 2.5, 1.0, 1.5]);
        assert_eq!(&history[10..], &[1.0, 1.5]);
    }

    #[test]
    fn frame_scales_without_noise() {
        let q0 = [0.1; 12];
        let q = [0.3; 12];
        let dq = [2.0; 12];
        let last = [0.5; 12];
        let inputs = FrameInputs {
            lin_vel: [0.25, 0.0, -0.1],
            commands: [1.0, -0.5, 2.0],
            ang_vel: [4.0, 0.0, -4.0],
            gravity: [0.0, 0.0, -1.0],
            q: &q,
            dq: &dq,
            q0: &q0,
            last_action: &last,
        };
        let config = ObservationConfig { noise: false, ..ObservationConfig::default() };
        let mut out = vec![0.0; 57];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        write_frame(&inputs, &config, Some(&[60.0; 12]), &mut out, Some(&mut rng));
        assert_eq!(&out[..9], &[2.0, -1.0, 0.5, 1.0, 0.0, -1.0, 0.0, 0.0, -1.0]);
        assert!((out[9] - 0.2).abs() < 1e-6);
        assert!((out[21] - 0.1).abs() < 1e-6);
        assert_eq!(out[33], 0.5);
        assert_eq!(out[45], 1.0); // (60 - 40) / 20
        let observed = ObservationConfig { base_lin_vel: true, ..config };
        let mut out = vec![0.0; 48];
        write_frame(&inputs, &observed, None, &mut out, None);
        assert_eq!(&out[..6], &[0.5, 0.0, -0.2, 2.0, -1.0, 0.5]);
    }

    #[test]
    fn scan_grid_is_17_by_11() {
        let points = scan_points();
        assert_eq!(points.len(), 187);
        assert_eq!(points[0], [-0.8, -0.5]);
        assert!((points[186][0] - 0.8).abs() < 1e-6 && (points[186][1] - 0.5).abs() < 1e-6);
    }
}
