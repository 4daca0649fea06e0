//! The robot description: links, joints, actuator limits and collision primitives, loaded from TOML.
//!
//! The project ships its own A1 file (`envs/robots/a1.toml`, embedded at build time); any quadruped
//! described the same way loads through [`RobotDescription::from_toml_str`].

use serde::Deserialize;

use crate::error::{EnvError, Result};

/// The embedded Unitree A1 description.
pub const A1_TOML: &str = include_str!("../robots/a1.toml");

/// A collision primitive attached to a link, in the link frame.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum ColliderShape {
    /// Axis-aligned box.
    Box {
        /// Half sizes along x, y, z, m.
        half_extents: [f32; 3],
        /// Centre in the link frame, m.
        offset: [f32; 3],
    },
    /// Cylinder along one link axis.
    Cylinder {
        /// `x`, `y` or `z`.
        axis: String,
        /// Radius, m.
        radius: f32,
        /// Half of the length, m.
        half_length: f32,
        /// Centre in the link frame, m.
        offset: [f32; 3],
    },
    /// Capsule along one link axis (a segment of length 2 half_length, dilated by radius).
    Capsule {
        /// `x`, `y` or `z`.
        axis: String,
        /// Radius, m.
        radius: f32,
        /// Half of the segment length (without the caps), m.
        half_length: f32,
        /// Centre in the link frame, m.
        offset: [f32; 3],
    },
    /// Sphere.
    Sphere {
        /// Radius, m.
        radius: f32,
        /// Centre in the link frame, m.
        offset: [f32; 3],
    },
}

/// A revolute joint between a link and its parent.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointDescription {
    /// Joint name, e.g. `FL_calf_joint`.
    pub name: String,
    /// Joint position in the parent frame, m.
    pub origin: [f32; 3],
    /// Unit rotation axis in the parent frame.
    pub axis: [f32; 3],
    /// Lower position limit, rad.
    pub lower: f32,
    /// Upper position limit, rad.
    pub upper: f32,
    /// Default (standing) position q0, rad.
    pub default: f32,
    /// Torque limit, N m.
    pub torque_limit: f32,
    /// Velocity limit, rad/s (recorded for evaluations and the thermal model's friction heat).
    pub velocity_limit: f32,
    /// Viscous joint damping, N m s/rad (0 when the file gives none).
    #[serde(default)]
    pub damping: f32,
    /// Rotor inertia reflected through the gearbox, kg m^2, added to the link about the joint axis.
    #[serde(default)]
    pub armature: f32,
    /// Coulomb joint friction, N m (0 when the file gives none).
    #[serde(default)]
    pub friction: f32,
}

/// Mass properties and collision shapes of the floating base.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BaseDescription {
    /// Link name.
    pub name: String,
    /// Mass, kg.
    pub mass: f32,
    /// Centre of mass in the link frame, m.
    pub com: [f32; 3],
    /// Principal inertia about the CoM along the link axes, kg m^2.
    pub inertia: [f32; 3],
    /// Collision primitives.
    pub colliders: Vec<ColliderShape>,
}

/// A moving link with its joint to the parent.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LinkDescription {
    /// Link name.
    pub name: String,
    /// Name of the parent link (the base or an earlier link).
    pub parent: String,
    /// Mass, kg.
    pub mass: f32,
    /// Centre of mass in the link frame, m.
    pub com: [f32; 3],
    /// Principal inertia about the CoM along the link axes, kg m^2.
    pub inertia: [f32; 3],
    /// Collision primitives.
    pub colliders: Vec<ColliderShape>,
    /// The joint that moves this link relative to its parent.
    pub joint: JointDescription,
}

/// A foot sphere rigidly attached to a link (lumped into that link's body).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FootDescription {
    /// Foot name, e.g. `FL_foot`.
    pub name: String,
    /// The link the foot is fixed to.
    pub link: String,
    /// Sphere centre in the link frame, m.
    pub offset: [f32; 3],
    /// Sphere radius, m.
    pub radius: f32,
    /// Foot mass, kg (a point mass at the sphere centre plus a solid-sphere inertia).
    pub mass: f32,
}

/// A whole quadruped description.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RobotDescription {
    /// Robot name.
    pub name: String,
    /// Base height above the terrain origin at spawn, m.
    pub spawn_height: f32,
    /// The floating base.
    pub base: BaseDescription,
    /// Moving links in joint order (parents before children).
    pub links: Vec<LinkDescription>,
    /// Feet, one per leg.
    pub feet: Vec<FootDescription>,
}

impl RobotDescription {
    /// The embedded Unitree A1.
    pub fn a1() -> Self {
        Self::from_toml_str(A1_TOML).expect("the embedded A1 description is valid")
    }

    /// Parses and validates a description.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let robot: Self =
            toml::from_str(text).map_err(|source| EnvError::Toml { what: "robot file".into(), source })?;
        robot.validate()?;
        Ok(robot)
    }

    /// Number of actuated joints.
    pub fn num_joints(&self) -> usize {
        self.links.len()
    }

    /// Default joint positions q0, rad, shape [num_joints].
    pub fn default_joint_positions(&self) -> Vec<f32> {
        self.links.iter().map(|link| link.joint.default).collect()
    }

    /// Total mass of the robot, kg.
    pub fn total_mass(&self) -> f32 {
        self.base.mass
            + self.links.iter().map(|link| link.mass).sum::<f32>()
            + self.feet.iter().map(|foot| foot.mass).sum::<f32>()
    }

    /// Index of the parent link of link `index` (`None` for the base).
    pub fn parent_index(&self, index: usize) -> Option<usize> {
        let parent = &self.links[index].parent;
        self.links.iter().position(|link| &link.name == parent)
    }

    /// Base height above flat ground at which the robot, level and in its default pose q0, has its
    /// lowest foot just touching the ground, m (forward kinematics of q0). A1: 0.302.
    pub fn standing_height(&self) -> f32 {
        use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
        let mut frames: Vec<Isometry3<f32>> = Vec::with_capacity(self.links.len());
        for (index, link) in self.links.iter().enumerate() {
            let parent = self.parent_index(index).map_or_else(Isometry3::identity, |parent| frames[parent]);
            let joint = &link.joint;
            let axis = Unit::new_normalize(Vector3::from(joint.axis));
            let local = Isometry3::from_parts(
                Translation3::from(Vector3::from(joint.origin)),
                UnitQuaternion::from_axis_angle(&axis, joint.default),
            );
            frames.push(parent * local);
        }
        let lowest_point = |foot_index: usize| {
            let foot = &self.feet[foot_index];
            let centre = frames[self.foot_link_index(foot_index)] * Point3::from(Vector3::from(foot.offset));
            -centre.z + foot.radius
        };
        (0..self.feet.len()).map(lowest_point).fold(0.0, f32::max)
    }

    /// The same robot with frictionless, undamped joints and no rotor inertia (`sim.joint_losses = false`).
    pub fn without_joint_losses(mut self) -> Self {
        for link in &mut self.links {
            link.joint.damping = 0.0;
            link.joint.armature = 0.0;
            link.joint.friction = 0.0;
        }
        self
    }

    /// Index of the link that carries foot `foot_index`.
    pub fn foot_link_index(&self, foot_index: usize) -> usize {
        let link = &self.feet[foot_index].link;
        self.links.iter().position(|candidate| &candidate.name == link).expect("validated")
    }

    fn validate(&self) -> Result<()> {
        if !(self.base.mass > 0.0) {
            return Err(EnvError::InvalidRobot("base.mass must be positive".into()));
        }
        for (index, link) in self.links.iter().enumerate() {
            let parent_known =
                link.parent == self.base.name || self.links[..index].iter().any(|earlier| earlier.name == link.parent);
            if !parent_known {
                return Err(EnvError::InvalidRobot(format!(
                    "link `{}` names parent `{}`, which is neither the base nor an earlier link",
                    link.name, link.parent
                )));
            }
            let axis_norm = link.joint.axis.iter().map(|value| value * value).sum::<f32>().sqrt();
            if (axis_norm - 1.0).abs() > 1e-4 {
                return Err(EnvError::InvalidRobot(format!(
                    "joint `{}` axis must be a unit vector (norm {axis_norm})",
                    link.joint.name
                )));
            }
            if !(link.joint.lower < link.joint.upper) {
                return Err(EnvError::InvalidRobot(format!("joint `{}` has lower >= upper", link.joint.name)));
            }
            let losses = [link.joint.damping, link.joint.armature, link.joint.friction];
            if losses.iter().any(|value| !(value.is_finite() && *value >= 0.0)) {
                return Err(EnvError::InvalidRobot(format!(
                    "joint `{}` needs non-negative damping, armature and friction",
                    link.joint.name
                )));
            }
            if !(link.mass > 0.0) || !(link.joint.torque_limit > 0.0) {
                return Err(EnvError::InvalidRobot(format!(
                    "link `{}` needs a positive mass and torque limit",
                    link.name
                )));
            }
        }
        if self.feet.len() != 4 {
            return Err(EnvError::InvalidRobot(format!("a quadruped needs 4 feet, found {}", self.feet.len())));
        }
        for foot in &self.feet {
            if !self.links.iter().any(|link| link.name == foot.link) {
                return Err(EnvError::InvalidRobot(format!(
                    "foot `{}` is fixed to unknown link `{}`",
                    foot.name, foot.link
                )));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a1_matches_the_published_numbers() {
        let robot = RobotDescription::a1();
        assert_eq!(robot.num_joints(), 12);
        // Sagittal leg height h = 0.2 cos(0.8) + 0.2 cos(0.8 - 1.5) (thigh, calf), rolled by the
        // hip's 0.1 rad about x with the thigh 0.08505 m off the hip axis, plus the foot radius.
        let sagittal = 0.2 * 0.8f32.cos() + 0.2 * 0.7f32.cos();
        let expected = sagittal * 0.1f32.cos() - 0.08505 * 0.1f32.sin() + 0.02;
        assert!((robot.standing_height() - expected).abs() < 1e-4, "standing {}", robot.standing_height());
        assert!((robot.total_mass() - 12.453).abs() < 1e-3, "total {}", robot.total_mass());
        for link in &robot.links {
            assert_eq!(link.joint.torque_limit, 33.5);
            assert_eq!(link.joint.velocity_limit, 21.0);
            // Menagerie's joint losses: damping 2 (abduction 1), armature 0.01, frictionloss 0.2.
            let damping = if link.joint.name.ends_with("hip_joint") { 1.0 } else { 2.0 };
            assert_eq!((link.joint.damping, link.joint.armature, link.joint.friction), (damping, 0.01, 0.2));
        }
        let lossless = robot.clone().without_joint_losses();
        assert!(lossless
            .links
            .iter()
            .all(|link| { (link.joint.damping, link.joint.armature, link.joint.friction) == (0.0, 0.0, 0.0) }));
        let q0 = robot.default_joint_positions();
        assert_eq!(&q0[0..3], &[0.1, 0.8, -1.5]);
        assert_eq!(&q0[3..6], &[-0.1, 0.8, -1.5]);
        assert_eq!(&q0[6..9], &[0.1, 1.0, -1.5]);
        assert_eq!(robot.parent_index(2), Some(1));
        assert_eq!(robot.parent_index(0), None);
    }

    #[test]
    fn negative_joint_losses_are_refused_with_the_joint_named() {
        let text = A1_TOML.replacen("friction = 0.2", "friction = -0.2", 1);
        let error = RobotDescription::from_toml_str(&text).unwrap_err().to_string();
        assert!(error.contains("FL_hip_joint") && error.contains("friction"), "{error}");
    }

    #[test]
    fn unknown_parent_is_named() {
        let text = A1_TOML.replacen("parent = \"FL_hip\"", "parent = \"nowhere\"", 1);
        let error = RobotDescription::from_toml_str(&text).unwrap_err().to_string();
        assert!(error.contains("nowhere"), "{error}");
    }

    #[test]
    fn unknown_field_is_rejected_with_location() {
        let text = A1_TOML.replacen("spawn_height = 0.42", "spawn_height = 0.42\nspawn_hieght = 1", 1);
        let error = RobotDescription::from_toml_str(&text).unwrap_err().to_string();
        assert!(error.contains("spawn_hieght"), "{error}");
    }
}
