//! The observations of an env: frame, history, residual observation and critic rows.

use rapier3d::prelude::PhysicsWorld;

use super::*;

impl Env {
    /// Writes the frame, history, residual observation and critic rows of the current state
    /// (`fresh_history`: the history filled with this frame, as after a reset).
    pub(super) fn write_observations(
        &mut self,
        shared: &EnvShared,
        kinematics: &Kinematics,
        out: &mut EnvSlices,
        fresh_history: bool,
    ) {
        let inputs = FrameInputs {
            lin_vel: kinematics.lin_vel,
            commands: self.commands,
            ang_vel: kinematics.ang_vel,
            gravity: kinematics.gravity,
            q: &self.q,
            dq: &self.dq,
            q0: &shared.q0,
            last_action: &self.actions,
        };
        let observation = &shared.config.observations;
        let temperatures = self.thermal.motor_temperatures();
        out.temperatures.copy_from_slice(&temperatures);
        let stage = shared.config.stage;
        let frame_temperatures = (stage == Stage::Mtp).then_some(&temperatures[..]);
        observations::write_frame(&inputs, observation, frame_temperatures, out.frame, Some(&mut self.rng));
        observations::push_history(out.history, out.frame, fresh_history);
        let proprio_size = shared.layout.critic_size - shared.layout.privileged_size;
        let (proprio, privileged) = out.critic.split_at_mut(proprio_size);
        if stage == Stage::Residual {
            let latent = shared.layout.actor_block("latent").expect("the residual layout has a latent block");
            observations::write_residual(
                &inputs,
                observation,
                &temperatures,
                &self.residual_actions,
                latent,
                out.residual,
                Some(&mut self.rng),
            );
            observations::write_residual(
                &inputs,
                observation,
                &temperatures,
                &self.residual_actions,
                latent,
                proprio,
                None,
            );
        } else {
            observations::write_frame(&inputs, observation, frame_temperatures, proprio, None);
        }
        if privileged.is_empty() {
            return;
        }
        let force = to_array(self.external_force);
        observations::write_privileged(
            observation,
            kinematics.lin_vel,
            force,
            kinematics.base.position.z,
            &kinematics.heights,
            privileged,
        );
    }

    /// Writes the observations of the freshly reset state (history filled with the first frame).
    pub fn observe_reset(&mut self, shared: &EnvShared, world: &PhysicsWorld, out: &mut EnvSlices) {
        let kinematics = self.kinematics(shared, world);
        self.write_observations(shared, &kinematics, out, true);
    }
}
