//! Robots in rapier worlds: impulse joints, explicit PD torques, contact read-out.
//!
//! A world holds the ground and one or more robots (`SimConfig::robots_per_world`), which collide
//! with the ground only (collision groups), never with each other. Sharing a world lets rapier
//! solve the joints of many robots together: it SIMD-packs a joint colour only from 64 joints on, so
//! a lone 12-joint robot is always solved one joint at a time. [`Robot`] is one robot's handles and
//! its read-outs and inputs, each taking the world it lives in; [`RobotWorld`] is a robot borrowed
//! with its (locked) world, for tests and tools.
//!
//! Joint type: impulse joints driven by explicit torques (see ARCHITECTURE.md for the measurement
//! that chose them over multibody joints). Every link frame is parallel to the trunk at q = 0, so a
//! joint angle is the rotation of the child relative to the parent about the joint axis.

pub use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::prelude::*;

use crate::config::SimConfig;
use crate::robot::{ColliderShape, RobotDescription};

const ROBOT_GROUP: Group = Group::GROUP_1;
const GROUND_GROUP: Group = Group::GROUP_2;

/// Kinematic state of the floating base, world frame.
#[derive(Debug, Clone, Copy)]
pub struct BaseState {
    /// Position of the base frame origin, m.
    pub position: Vector,
    /// Orientation of the base frame.
    pub rotation: Rotation,
    /// Linear velocity of the base frame origin, m/s.
    pub linear_velocity: Vector,
    /// Angular velocity, rad/s.
    pub angular_velocity: Vector,
}

/// A world shared by the robots of one group of envs; each env holds a clone of the handle and
/// locks it only for tools and tests (stepping locks it once per group).
pub type SharedWorld = std::sync::Arc<std::sync::Mutex<PhysicsWorld>>;

/// Locks a shared world (a poisoned lock still holds a consistent world: nothing panics mid-step).
pub fn lock(world: &SharedWorld) -> std::sync::MutexGuard<'_, PhysicsWorld> {
    world.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A rapier world with the ground in it and no robot yet.
pub fn new_world(ground: ColliderBuilder, sim: &SimConfig) -> PhysicsWorld {
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, 0.0, -9.81);
    world.integration_parameters.dt = sim.dt;
    world.integration_parameters.num_solver_iterations = sim.solver_iterations;
    // One CCD pass per step when on (rapier's default), none when off.
    world.integration_parameters.max_ccd_substeps = usize::from(sim.continuous_collision);
    let ground_groups = InteractionGroups::new(GROUND_GROUP, ROBOT_GROUP, InteractionTestMode::And);
    let ground_body = world.insert_body(RigidBodyBuilder::fixed());
    world.insert_collider(ground.collision_groups(ground_groups), Some(ground_body));
    world
}

/// One robot's bodies, joints and colliders in a world (handles; the world is passed to each call).
#[derive(Debug, Clone)]
pub struct Robot {
    base: RigidBodyHandle,
    links: Vec<RigidBodyHandle>,
    parents: Vec<Option<usize>>,
    axes: Vec<Vector>,
    origins: Vec<Vector>,
    torque_limits: Vec<f32>,
    /// The joint of each link.
    joints: Vec<ImpulseJointHandle>,
    /// Whether each joint has a damping motor (the robot file gives it damping).
    damped: Vec<bool>,
    trunk_collider: ColliderHandle,
    foot_colliders: Vec<ColliderHandle>,
    foot_links: Vec<usize>,
    foot_offsets: Vec<Vector>,
    robot_colliders: Vec<ColliderHandle>,
    link_colliders: Vec<Vec<ColliderHandle>>,
    base_mass: MassProperties,
}

fn vec3(values: [f32; 3]) -> Vector {
    Vector::new(values[0], values[1], values[2])
}

fn collider_for(shape: &ColliderShape) -> ColliderBuilder {
    let groups = InteractionGroups::new(ROBOT_GROUP, GROUND_GROUP, InteractionTestMode::And);
    let builder = match shape {
        ColliderShape::Box { half_extents, offset } => {
            ColliderBuilder::cuboid(half_extents[0], half_extents[1], half_extents[2]).translation(vec3(*offset))
        }
        ColliderShape::Cylinder { axis, radius, half_length, offset } => {
            // parry cylinders run along local y.
            let rotation = match axis.as_str() {
                "x" => Rotation::from_rotation_z(std::f32::consts::FRAC_PI_2),
                "z" => Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2),
                _ => Rotation::IDENTITY,
            };
            ColliderBuilder::cylinder(*half_length, *radius).position(Pose::from_parts(vec3(*offset), rotation))
        }
        ColliderShape::Capsule { axis, radius, half_length, offset } => {
            let builder = match axis.as_str() {
                "x" => ColliderBuilder::capsule_x(*half_length, *radius),
                "y" => ColliderBuilder::capsule_y(*half_length, *radius),
                _ => ColliderBuilder::capsule_z(*half_length, *radius),
            };
            builder.translation(vec3(*offset))
        }
        ColliderShape::Sphere { radius, offset } => ColliderBuilder::ball(*radius).translation(vec3(*offset)),
    };
    builder.density(0.0).collision_groups(groups).friction_combine_rule(CoefficientCombineRule::Multiply)
}

impl Robot {
    /// Inserts `robot` into `world` in its default pose at the origin.
    pub fn insert(world: &mut PhysicsWorld, robot: &RobotDescription) -> Self {
        let base_mass = MassProperties::new(vec3(robot.base.com), robot.base.mass, vec3(robot.base.inertia));
        let base =
            world.insert_body(RigidBodyBuilder::dynamic().can_sleep(false).additional_mass_properties(base_mass));
        let mut robot_colliders = Vec::new();
        let mut trunk_collider = None;
        for shape in &robot.base.colliders {
            let handle = world.insert_collider(collider_for(shape), Some(base));
            trunk_collider.get_or_insert(handle);
            robot_colliders.push(handle);
        }

        let mut links = Vec::new();
        let mut joint_handles = Vec::new();
        let mut parents = Vec::new();
        let mut link_colliders = Vec::new();
        for (index, link) in robot.links.iter().enumerate() {
            // The rotor's reflected inertia about the joint axis (massless, so where the axis passes
            // does not matter; exact for the A1, whose joint axes are principal axes of the link).
            let armature = link.joint.armature;
            let axis = link.joint.axis;
            let inertia =
                [0, 1, 2].map(|component| link.inertia[component] + armature * axis[component] * axis[component]);
            let mut mass = MassProperties::new(vec3(link.com), link.mass, vec3(inertia));
            for foot in robot.feet.iter().filter(|foot| foot.link == link.name) {
                let inertia = 0.4 * foot.mass * foot.radius * foot.radius;
                mass += MassProperties::new(vec3(foot.offset), foot.mass, Vector::splat(inertia));
            }
            let body = world.insert_body(RigidBodyBuilder::dynamic().can_sleep(false).additional_mass_properties(mass));
            let mut own = Vec::new();
            for shape in &link.colliders {
                let handle = world.insert_collider(collider_for(shape), Some(body));
                robot_colliders.push(handle);
                own.push(handle);
            }
            link_colliders.push(own);
            let parent = robot.parent_index(index);
            let parent_body = parent.map_or(base, |parent_index: usize| links[parent_index]);
            let mut joint = RevoluteJointBuilder::new(vec3(link.joint.axis))
                .local_anchor1(vec3(link.joint.origin))
                .local_anchor2(Vector::ZERO)
                .limits([link.joint.lower, link.joint.upper])
                .contacts_enabled(false);
            if link.joint.damping > 0.0 {
                // Viscous damping as a velocity motor (target 0) in the constraint solver, which
                // integrates it implicitly, as MuJoCo does: explicit damping torques of 2 N m s/rad
                // on top of the PD's kd make the hip oscillate at the 5 ms step (measured).
                joint = joint.motor_model(MotorModel::ForceBased).motor_velocity(0.0, link.joint.damping);
            }
            joint_handles.push(world.insert_impulse_joint(parent_body, body, joint));
            links.push(body);
            parents.push(parent);
        }
        let mut foot_colliders = Vec::new();
        let mut foot_links = Vec::new();
        let mut foot_offsets = Vec::new();
        for (foot_index, foot) in robot.feet.iter().enumerate() {
            let link_index = robot.foot_link_index(foot_index);
            let shape = ColliderShape::Sphere { radius: foot.radius, offset: foot.offset };
            let handle = world.insert_collider(collider_for(&shape), Some(links[link_index]));
            robot_colliders.push(handle);
            foot_colliders.push(handle);
            foot_links.push(link_index);
            foot_offsets.push(vec3(foot.offset));
        }
        let inserted = Self {
            base,
            links,
            damped: robot.links.iter().map(|link| link.joint.damping > 0.0).collect(),
            joints: joint_handles,
            parents,
            axes: robot.links.iter().map(|link| vec3(link.joint.axis)).collect(),
            origins: robot.links.iter().map(|link| vec3(link.joint.origin)).collect(),
            torque_limits: robot.links.iter().map(|link| link.joint.torque_limit).collect(),
            trunk_collider: trunk_collider.expect("the base has a collider"),
            foot_colliders,
            foot_links,
            foot_offsets,
            robot_colliders,
            link_colliders,
            base_mass,
        };
        let q0 = robot.default_joint_positions();
        inserted.set_state(
            world,
            Vector::new(0.0, 0.0, robot.spawn_height),
            Rotation::IDENTITY,
            &q0,
            Vector::ZERO,
            Vector::ZERO,
        );
        inserted
    }

    /// Number of joints.
    pub fn num_joints(&self) -> usize {
        self.links.len()
    }

    fn rotation_of(&self, world: &PhysicsWorld, body: Option<usize>) -> Rotation {
        let handle = body.map_or(self.base, |index| self.links[index]);
        *world.bodies[handle].rotation()
    }

    /// Places the robot: base pose and velocity, joint positions (rad), joints at rest relative to the base.
    pub fn set_state(
        &self,
        world: &mut PhysicsWorld,
        position: Vector,
        rotation: Rotation,
        q: &[f32],
        linvel: Vector,
        angvel: Vector,
    ) {
        debug_assert_eq!(q.len(), self.links.len());
        let mut poses: Vec<Pose> = Vec::with_capacity(self.links.len());
        let base_pose = Pose::from_parts(position, rotation);
        for index in 0..self.links.len() {
            let parent_pose = self.parents[index].map_or(base_pose, |parent| poses[parent]);
            let translation = parent_pose.translation + parent_pose.rotation * self.origins[index];
            let rotation = parent_pose.rotation * Rotation::from_axis_angle(self.axes[index], q[index]);
            poses.push(Pose::from_parts(translation, rotation));
        }
        let handles: Vec<(RigidBodyHandle, Pose)> =
            std::iter::once((self.base, base_pose)).chain(self.links.iter().copied().zip(poses)).collect();
        for (handle, pose) in handles {
            let body = &mut world.bodies[handle];
            body.set_position(pose, true);
            let com = pose.transform_point(body.mass_properties().local_mprops.local_com);
            body.set_linvel(linvel + angvel.cross(com - position), true);
            body.set_angvel(angvel, true);
            body.reset_forces(false);
            body.reset_torques(false);
        }
    }

    /// Joint positions (rad) and velocities (rad/s), each shape [num_joints].
    pub fn joint_state(&self, world: &PhysicsWorld, q: &mut [f32], dq: &mut [f32]) {
        for index in 0..self.links.len() {
            let parent_handle = self.parents[index].map_or(self.base, |parent| self.links[parent]);
            let parent = &world.bodies[parent_handle];
            let child = &world.bodies[self.links[index]];
            let relative = parent.rotation().inverse() * *child.rotation();
            let relative = if relative.w < 0.0 { -relative } else { relative };
            let sine =
                relative.x * self.axes[index].x + relative.y * self.axes[index].y + relative.z * self.axes[index].z;
            q[index] = 2.0 * sine.atan2(relative.w);
            let axis_world = *parent.rotation() * self.axes[index];
            dq[index] = (child.angvel() - parent.angvel()).dot(axis_world);
        }
    }

    /// Sets each damped joint's viscous damping, N m s/rad, shape [12] (joints without damping in
    /// the robot file keep none).
    pub fn set_joint_damping(&self, world: &mut PhysicsWorld, damping: &[f32]) {
        for ((handle, damped), value) in self.joints.iter().zip(&self.damped).zip(damping) {
            if !*damped {
                continue;
            }
            if let Some(joint) = world.impulse_joints.get_mut(*handle, false) {
                joint.data.set_motor_velocity(JointAxis::AngX, 0.0, *value);
            }
        }
    }

    /// Applies joint motor torques (N m, clipped at the limits, written back clipped), the joints'
    /// passive loss torques (N m, not clipped: they are not the motor's) and a base force (N) for
    /// the next step.
    pub fn apply_torques(&self, world: &mut PhysicsWorld, torques: &mut [f32], losses: &[f32], base_force: Vector) {
        debug_assert_eq!(torques.len(), losses.len());
        for body in [self.base].iter().chain(self.links.iter()) {
            let body = &mut world.bodies[*body];
            body.reset_forces(false);
            body.reset_torques(false);
        }
        world.bodies[self.base].add_force(base_force, false);
        for index in 0..self.links.len() {
            let limit = self.torque_limits[index];
            torques[index] = torques[index].clamp(-limit, limit);
            let parent_index = self.parents[index];
            let axis_world = self.rotation_of(world, parent_index) * self.axes[index];
            let torque = axis_world * (torques[index] + losses[index]);
            world.bodies[self.links[index]].add_torque(torque, false);
            let parent_handle = parent_index.map_or(self.base, |parent| self.links[parent]);
            world.bodies[parent_handle].add_torque(-torque, false);
        }
    }

    /// State of the base frame.
    pub fn base_state(&self, world: &PhysicsWorld) -> BaseState {
        let body = &world.bodies[self.base];
        let position = body.position().translation;
        BaseState {
            position,
            rotation: *body.rotation(),
            linear_velocity: body.velocity_at_point(position),
            angular_velocity: body.angvel(),
        }
    }

    /// World poses (position m, orientation) of the base, then of each link in joint order: 13.
    pub fn link_poses(&self, world: &PhysicsWorld) -> Vec<(Vector, Rotation)> {
        std::iter::once(self.base)
            .chain(self.links.iter().copied())
            .map(|handle| {
                let pose = world.bodies[handle].position();
                (pose.translation, pose.rotation)
            })
            .collect()
    }

    /// World positions (m) and velocities (m/s) of the foot sphere centres.
    pub fn foot_kinematics(&self, world: &PhysicsWorld) -> ([Vector; 4], [Vector; 4]) {
        let mut positions = [Vector::ZERO; 4];
        let mut velocities = [Vector::ZERO; 4];
        for foot in 0..4.min(self.foot_links.len()) {
            let body = &world.bodies[self.links[self.foot_links[foot]]];
            positions[foot] = body.position().transform_point(self.foot_offsets[foot]);
            velocities[foot] = body.velocity_at_point(positions[foot]);
        }
        (positions, velocities)
    }

    /// Normal contact force on each foot from the last step, N.
    pub fn foot_contact_forces(&self, world: &PhysicsWorld, dt: f32) -> [f32; 4] {
        let mut forces = [0.0; 4];
        for (foot, handle) in self.foot_colliders.iter().enumerate().take(4) {
            let impulse: f32 =
                world.narrow_phase.contact_pairs_with(*handle).map(|pair| pair.total_impulse_magnitude()).sum();
            forces[foot] = impulse / dt;
        }
        forces
    }

    /// Normal contact force on link `link`'s own colliders (its foot excluded) from the last step, N.
    pub fn link_contact_force(&self, world: &PhysicsWorld, link: usize, dt: f32) -> f32 {
        let impulse: f32 = self.link_colliders[link]
            .iter()
            .map(|handle| {
                world.narrow_phase.contact_pairs_with(*handle).map(|pair| pair.total_impulse_magnitude()).sum::<f32>()
            })
            .sum();
        impulse / dt
    }

    /// Whether the trunk touches the ground.
    pub fn trunk_in_contact(&self, world: &PhysicsWorld) -> bool {
        world.narrow_phase.contact_pairs_with(self.trunk_collider).any(|pair| pair.has_any_active_contact())
    }

    /// Sets the base's extra mass (kg) and CoM shift (m) on top of the nominal base; as in
    /// legged_gym/HIMLoco, the inertia tensor is left at its nominal value.
    pub fn set_base_payload(&self, world: &mut PhysicsWorld, added_mass: f32, com_shift: Vector) {
        let nominal = self.base_mass;
        let mut props = MassProperties::new(
            nominal.local_com + com_shift,
            nominal.mass() + added_mass,
            nominal.principal_inertia(),
        );
        props.principal_inertia_local_frame = nominal.principal_inertia_local_frame;
        world.bodies[self.base].set_additional_mass_properties(props, true);
    }

    /// A legged_gym push: sets the base's horizontal velocity, m/s.
    pub fn push_base(&self, world: &mut PhysicsWorld, velocity_xy: [f32; 2]) {
        let body = &mut world.bodies[self.base];
        let current = body.linvel();
        body.set_linvel(Vector::new(velocity_xy[0], velocity_xy[1], current.z), true);
    }

    /// Sets the friction coefficient of every robot collider.
    pub fn set_friction(&self, world: &mut PhysicsWorld, friction: f32) {
        for handle in &self.robot_colliders {
            if let Some(collider) = world.colliders.get_mut(*handle) {
                collider.set_friction(friction);
            }
        }
    }

    /// World positions of every joint's two anchors (parent side, child side), m: the constraint error.
    pub fn joint_separations(&self, world: &PhysicsWorld) -> Vec<f32> {
        (0..self.links.len())
            .map(|index| {
                let parent_handle = self.parents[index].map_or(self.base, |parent| self.links[parent]);
                let parent = world.bodies[parent_handle].position();
                let child = world.bodies[self.links[index]].position();
                (parent.transform_point(self.origins[index]) - child.translation).length()
            })
            .collect()
    }

    /// Total mass of all bodies, kg.
    pub fn total_mass(&self, world: &PhysicsWorld) -> f32 {
        std::iter::once(self.base).chain(self.links.iter().copied()).map(|handle| world.bodies[handle].mass()).sum()
    }
}

/// A robot borrowed with its world: the read-outs and inputs of [`Robot`] without the world
/// argument, each locking the world for its call (tests and tools; the env steps through [`Robot`]).
pub struct RobotWorld<'a> {
    world: &'a SharedWorld,
    robot: &'a Robot,
}

impl<'a> RobotWorld<'a> {
    /// `robot` in `world`.
    pub fn new(world: &'a SharedWorld, robot: &'a Robot) -> Self {
        Self { world, robot }
    }

    /// Number of joints.
    pub fn num_joints(&self) -> usize {
        self.robot.num_joints()
    }

    /// State of the base frame.
    pub fn base_state(&self) -> BaseState {
        self.robot.base_state(&lock(self.world))
    }

    /// Joint positions (rad) and velocities (rad/s), each shape [num_joints].
    pub fn joint_state(&self, q: &mut [f32], dq: &mut [f32]) {
        self.robot.joint_state(&lock(self.world), q, dq);
    }

    /// World poses of the base and then each link in joint order (13).
    pub fn link_poses(&self) -> Vec<(Vector, Rotation)> {
        self.robot.link_poses(&lock(self.world))
    }

    /// World positions (m) and velocities (m/s) of the foot sphere centres.
    pub fn foot_kinematics(&self) -> ([Vector; 4], [Vector; 4]) {
        self.robot.foot_kinematics(&lock(self.world))
    }

    /// Normal contact force on each foot from the last step, N.
    pub fn foot_contact_forces(&self, dt: f32) -> [f32; 4] {
        self.robot.foot_contact_forces(&lock(self.world), dt)
    }

    /// Whether the trunk touches the ground.
    pub fn trunk_in_contact(&self) -> bool {
        self.robot.trunk_in_contact(&lock(self.world))
    }

    /// Places the robot: base pose and velocity, joint positions (rad), joints at rest relative to the base.
    pub fn set_state(&self, position: Vector, rotation: Rotation, q: &[f32], linvel: Vector, angvel: Vector) {
        self.robot.set_state(&mut lock(self.world), position, rotation, q, linvel, angvel);
    }

    /// World distance between every joint's two anchors, m: the constraint error.
    pub fn joint_separations(&self) -> Vec<f32> {
        self.robot.joint_separations(&lock(self.world))
    }

    /// Total mass of all bodies, kg.
    pub fn total_mass(&self) -> f32 {
        self.robot.total_mass(&lock(self.world))
    }
}
