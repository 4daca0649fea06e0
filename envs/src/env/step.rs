//! One policy step of an env: the actions in, physics and the thermal model, the termination
//! rules, the reward, and at an episode's end its report and the reset.

use rapier3d::prelude::PhysicsWorld;

use super::{sample, EndReason, Env, EnvShared, EnvSlices, EpisodeReport, Kinematics, NUM_JOINTS};

impl EpisodeReport {
    /// Whether the episode began at a random step (an env's first one): it ran fewer steps than its length.
    pub fn started_mid_episode(&self) -> bool {
        self.steps_run < self.length_steps
    }
}

impl EndReason {
    /// The reason's name in reports and on the wire (`time_out`, `base_contact`, `link_contact`,
    /// `tilt`, `blow_up`).
    pub fn name(self) -> &'static str {
        match self {
            EndReason::TimeOut => "time_out",
            EndReason::BaseContact => "base_contact",
            EndReason::LinkContact => "link_contact",
            EndReason::Tilt => "tilt",
            EndReason::BlowUp => "blow_up",
        }
    }
}

impl Env {
    /// Starts one policy step with the raw nominal actions (and residual actions in stage 2): the
    /// actions in, the PD targets set. The physics steps follow (`apply_pd`, then the world's step,
    /// `decimation` times), then [`Self::finish_step`].
    pub(crate) fn begin_step(&mut self, shared: &EnvShared, nominal: &[f32], residual: Option<&[f32]>) {
        self.apply_actions(shared.config.control.clip_actions, nominal, residual);
        self.begin_pd(shared);
    }

    /// Ends the policy step after its physics steps: the thermal model, the termination rules, the
    /// reward, the observations, and at an episode's end its report and the reset.
    pub(crate) fn finish_step(
        &mut self,
        shared: &EnvShared,
        world: &mut PhysicsWorld,
        mut out: EnvSlices,
        reports: &mut Vec<EpisodeReport>,
    ) {
        self.robot.joint_state(world, &mut self.q, &mut self.dq);
        self.episode_step += 1;
        self.steps_since_push += 1;
        let config = &shared.config;
        let kinematics = self.kinematics(shared, world);
        let planar_speed = kinematics.base.linear_velocity.x.hypot(kinematics.base.linear_velocity.y);
        let episode_time = self.episode_step as f32 * config.policy_dt();
        self.thermal.advance(&shared.thermal_model, planar_speed, episode_time);
        let blow_up = self.blown_up(&kinematics);
        let reason = self.termination(shared, world, &kinematics, blow_up);
        let terminated = matches!(reason, Some(EndReason::BaseContact | EndReason::LinkContact | EndReason::Tilt));
        let reward = if blow_up { Default::default() } else { self.reward(shared, world, &kinematics, terminated) };
        *out.reward = reward.total;
        self.sums.add(&reward, (self.commands[0].powi(2) + self.commands[1].powi(2)).sqrt());

        let Some(reason) = reason else {
            *out.done = 0;
            *out.time_out = 0;
            self.timers(shared, world, super::yaw_of(kinematics.base.rotation));
            self.write_observations(shared, &kinematics, &mut out, false);
            return;
        };
        *out.done = 1;
        *out.time_out = u8::from(reason == EndReason::TimeOut);
        reports.push(self.episode_report(&kinematics, reason, blow_up));
        if blow_up {
            self.blow_ups += 1;
        } else {
            // The terminal critic observation, for time-out bootstrapping and the HIM target.
            self.write_observations(shared, &kinematics, &mut out, false);
            out.terminal_critic.copy_from_slice(out.critic);
            out.terminal_history.copy_from_slice(out.history);
        }
        self.reset_in(shared, world);
        self.observe_reset(shared, world, &mut out);
        if blow_up {
            out.terminal_critic.copy_from_slice(out.critic);
            out.terminal_history.copy_from_slice(out.history);
        }
    }

    /// Shifts the action histories and takes the new actions, each clipped to `clip` (the residual
    /// ones zero outside stage 2).
    fn apply_actions(&mut self, clip: f32, nominal: &[f32], residual: Option<&[f32]>) {
        self.last_last_actions = self.last_actions;
        self.last_actions = self.actions;
        for (action, value) in self.actions.iter_mut().zip(nominal) {
            *action = value.clamp(-clip, clip);
        }
        self.last_last_residual = self.last_residual;
        self.last_residual = self.residual_actions;
        match residual {
            Some(values) => {
                for (action, value) in self.residual_actions.iter_mut().zip(values) {
                    *action = value.clamp(-clip, clip);
                }
            }
            None => self.residual_actions = [0.0; NUM_JOINTS],
        }
    }

    /// Why the episode ends after this step, if it does: a blow-up, the trunk or a termination link
    /// touching, the tilt limit, or the time-out.
    fn termination(
        &self,
        shared: &EnvShared,
        world: &PhysicsWorld,
        kinematics: &Kinematics,
        blow_up: bool,
    ) -> Option<EndReason> {
        let config = &shared.config;
        let tilt = (-kinematics.gravity[2]).clamp(-1.0, 1.0).acos();
        if blow_up {
            Some(EndReason::BlowUp)
        } else if config.termination.base_contact && self.robot.trunk_in_contact(world) {
            Some(EndReason::BaseContact)
        } else if shared
            .termination_links
            .iter()
            .any(|link| self.robot.link_contact_force(world, *link, config.sim.dt) > 1.0)
        {
            Some(EndReason::LinkContact)
        } else if tilt > config.termination.max_tilt_rad {
            Some(EndReason::Tilt)
        } else if self.episode_step >= config.max_episode_steps() {
            Some(EndReason::TimeOut)
        } else {
            None
        }
    }

    /// The report of the episode that ends with `reason` (distance 0 after a blow-up).
    fn episode_report(&self, kinematics: &Kinematics, reason: EndReason, blow_up: bool) -> EpisodeReport {
        let position = kinematics.base.position;
        EpisodeReport {
            env_id: self.id,
            length_steps: self.episode_step,
            steps_run: self.sums.steps,
            distance_m: if blow_up {
                0.0
            } else {
                ((position.x - self.spawn_xy[0]).powi(2) + (position.y - self.spawn_xy[1]).powi(2)).sqrt()
            },
            mean_command_speed: self.sums.command_speed / self.sums.steps.max(1) as f32,
            tracking_lin_vel_sum: self.sums.terms[0],
            tracking_ang_vel_sum: self.sums.terms[1],
            return_sum: self.sums.total,
            reward_terms: self.sums.terms,
            reason,
            terrain_level: self.level,
            terrain_column: self.column,
            first_overheat: self.thermal.first_overheat,
            peak_motor_temperature_c: self.thermal.peak_c,
        }
    }

    /// The command's resample (and in heading mode its steering; `yaw`, the base's heading now, rad)
    /// and the pushes.
    fn timers(&mut self, shared: &EnvShared, world: &mut PhysicsWorld, yaw: f32) {
        let config = &shared.config;
        let dt = config.policy_dt();
        let resample_steps = (config.commands.resample_interval_s / dt).round().max(1.0) as u32;
        if self.episode_step % resample_steps == 0 {
            self.sample_commands(shared, yaw);
        } else {
            self.steer_to_heading(shared, yaw);
        }
        let randomization = &config.randomization;
        let push_steps = (randomization.push_interval_s / dt).round().max(1.0) as u32;
        if randomization.pushes && self.steps_since_push >= push_steps {
            self.steps_since_push = 0;
            let speed = randomization.push_velocity;
            let push = [sample(&mut self.rng, [-speed, speed]), sample(&mut self.rng, [-speed, speed])];
            self.robot.push_base(world, push);
        }
    }
}
