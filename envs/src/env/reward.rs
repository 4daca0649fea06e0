//! The reward of one step: Table I (R_nom) and legged_gym's extra terms, plus R_th and R_reg in
//! stage 2 (eq. 6) and R_th in the MTP fine-tuning.

use super::{BaseState, Env, EnvShared, Kinematics, Stage, StepQuantities, NUM_HEIGHT_POINTS};
use rapier3d::prelude::PhysicsWorld;

use crate::rewards::{self, NUM_NOMINAL_TERMS, NUM_REWARD_TERMS};

/// One step's reward and its terms.
#[derive(Default)]
pub(super) struct StepReward {
    /// The reward, times dt.
    pub total: f32,
    /// Each of [`rewards::REWARD_TERMS`], weighted, times dt (before any clipping at zero).
    pub terms: [f32; NUM_REWARD_TERMS],
}

/// An episode's running sums.
#[derive(Default, Clone)]
pub(super) struct EpisodeSums {
    pub steps: u32,
    pub total: f32,
    pub command_speed: f32,
    /// Each of [`rewards::REWARD_TERMS`] (the two tracking terms first).
    pub terms: [f32; NUM_REWARD_TERMS],
}

impl EpisodeSums {
    /// Adds one step's reward and commanded planar speed (m/s).
    pub fn add(&mut self, reward: &StepReward, command_speed: f32) {
        self.steps += 1;
        self.total += reward.total;
        self.command_speed += command_speed;
        for (sum, term) in self.terms.iter_mut().zip(reward.terms) {
            *sum += term;
        }
    }
}

impl Env {
    /// Reward of the step (times dt) and its terms: Table I (R_nom) in every stage,
    /// with the action terms on the residual actions plus R_th and R_reg in stage 2 (eq. 6), and R_th
    /// in the MTP stage when configured (its fine-tuning phase); legged_gym's extra terms where their
    /// weights are set; the total clipped at zero before the termination term when `only_positive`.
    pub(super) fn reward(
        &mut self,
        shared: &EnvShared,
        world: &PhysicsWorld,
        kinematics: &Kinematics,
        terminated: bool,
    ) -> StepReward {
        let config = &shared.config;
        let dt = config.policy_dt();
        let (foot_z, foot_speed) = self.feet_in_base_frame(world, &kinematics.base);
        let residual_stage = config.stage == Stage::Residual;
        let actions = if residual_stage {
            [&self.residual_actions[..], &self.last_residual[..], &self.last_last_residual[..]]
        } else {
            [&self.actions[..], &self.last_actions[..], &self.last_last_actions[..]]
        };
        let step = StepQuantities {
            commands: self.commands,
            lin_vel: kinematics.lin_vel,
            ang_vel: kinematics.ang_vel,
            gravity: kinematics.gravity,
            dq: &self.dq,
            dq_last: &self.dq_last,
            base_z: kinematics.base.position.z,
            mean_terrain_height: kinematics.heights.iter().sum::<f32>() / NUM_HEIGHT_POINTS as f32,
            foot_z,
            foot_speed,
            actions,
        };
        let table = rewards::nominal_terms(&config.rewards, &step, dt);
        let (nominal, _, _) = rewards::nominal_reward(&table);
        let extra = self.legged_gym_terms(shared, world);
        let nominal = nominal + extra;
        let (mut thermal_term, mut regularisation_term) = (0.0, 0.0);
        let thermal_config = &config.thermal;
        let thermal_reward = || {
            rewards::thermal_reward(
                thermal_config.weighting,
                thermal_config.reward_weight,
                thermal_config.sigma,
                shared.thermal_model.params.max_temperature_c as f32,
                &self.thermal.rates,
                &self.thermal.motor_temperatures(),
            )
        };
        let mut total = if residual_stage {
            let regularisation =
                rewards::residual_regularisation(thermal_config.residual_regularisation, &self.residual_actions);
            let thermal = thermal_reward();
            (thermal_term, regularisation_term) = (thermal, regularisation);
            rewards::residual_reward(thermal, regularisation, nominal)
        } else if config.stage == Stage::Mtp && thermal_config.reward_in_mtp {
            thermal_term = thermal_reward();
            nominal + thermal_term
        } else {
            nominal
        };
        if config.rewards.only_positive {
            total = total.max(0.0);
        }
        if terminated {
            total += config.rewards.termination;
        }
        let mut terms = [0.0; NUM_REWARD_TERMS];
        terms[..NUM_NOMINAL_TERMS].copy_from_slice(&table);
        terms[NUM_NOMINAL_TERMS..].copy_from_slice(&[
            extra,
            thermal_term,
            regularisation_term,
            if terminated { config.rewards.termination } else { 0.0 },
        ]);
        StepReward { total: total * dt, terms: terms.map(|term| term * dt) }
    }

    /// legged_gym's terms that Table I lacks (torques, feet air time, collisions, soft joint limits),
    /// weighted, without the dt factor; each is skipped when its weight is zero.
    fn legged_gym_terms(&mut self, shared: &EnvShared, world: &PhysicsWorld) -> f32 {
        let weights = &shared.config.rewards;
        let physics_dt = shared.config.sim.dt;
        let mut total = 0.0;
        if weights.torques != 0.0 {
            total += weights.torques * rewards::torques(&self.torques);
        }
        if weights.dof_pos_limits != 0.0 {
            total += weights.dof_pos_limits * rewards::dof_pos_limits(&self.q, &shared.soft_limits);
        }
        if weights.collision != 0.0 {
            let touching = shared
                .collision_links
                .iter()
                .filter(|link| self.robot.link_contact_force(world, **link, physics_dt) > 0.1)
                .count();
            total += weights.collision * touching as f32;
        }
        if weights.feet_air_time != 0.0 {
            let forces = self.robot.foot_contact_forces(world, physics_dt);
            let contacts = forces.map(|force| force > 1.0);
            let command = [self.commands[0], self.commands[1]];
            let air = rewards::feet_air_time(
                &mut self.feet_air_time,
                &mut self.last_foot_contacts,
                contacts,
                command,
                shared.config.policy_dt(),
            );
            total += weights.feet_air_time * air;
        }
        total
    }

    pub(super) fn feet_in_base_frame(&self, world: &PhysicsWorld, base: &BaseState) -> ([f32; 4], [f32; 4]) {
        let (positions, velocities) = self.robot.foot_kinematics(world);
        let inverse = base.rotation.inverse();
        let mut z = [0.0; 4];
        let mut speed = [0.0; 4];
        for foot in 0..4 {
            z[foot] = (inverse * (positions[foot] - base.position)).z;
            let relative = inverse * (velocities[foot] - base.linear_velocity);
            speed[foot] = (relative.x * relative.x + relative.y * relative.y).sqrt();
        }
        (z, speed)
    }
}
