//! The joints' explicit loss torque: smoothed Coulomb friction (the damping is a joint motor,
//! `Robot::set_joint_damping`; the armature is in the link inertia).

/// Joint speed below which Coulomb friction is smoothed, rad/s: friction torque f tanh(dq / this).
/// MuJoCo solves `frictionloss` as a constraint; an explicit torque needs a smooth law, and this
/// width keeps its slope near rest (f / 0.2 = 1 N m s/rad at the A1's 0.2 N m) at the PD's kd,
/// which the explicit 5 ms step integrates stably.
pub const FRICTION_SMOOTHING_RAD_S: f32 = 0.2;

/// The smoothed Coulomb friction torque of a joint at joint speed `dq` (rad/s) with `friction`
/// (N m), opposing the motion, N m (the viscous damping is a joint motor, `Robot::set_joint_damping`).
pub fn joint_friction_torque(dq: f32, friction: f32) -> f32 {
    -friction * (dq / FRICTION_SMOOTHING_RAD_S).tanh()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_friction_opposes_the_motion_and_is_smoothed_near_rest() {
        assert_eq!(joint_friction_torque(0.0, 0.2), 0.0);
        // Fast: nearly the whole 0.2 N m (tanh(15)), against the motion.
        assert!((joint_friction_torque(3.0, 0.2) + 0.2).abs() < 1e-6);
        assert!((joint_friction_torque(-3.0, 0.2) - 0.2).abs() < 1e-6);
        // At the smoothing speed, tanh(1) of it.
        let at_width = joint_friction_torque(FRICTION_SMOOTHING_RAD_S, 0.2);
        assert!((at_width + 0.2 * 1f32.tanh()).abs() < 1e-6);
    }
}
