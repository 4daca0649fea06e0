//! The 14-node whole-body motor thermal model (paper eq. 3-4), discretised by zero-order hold.
//!
//! Nodes: 0..12 the motors in joint order, 12 the onboard computer, 13 ambient. Continuous model:
//! C_i dT_i/dt = -(T_i - T_E) G_iE(v) - sum_j (T_i - T_j) G_ij + Q_i. Ambient is a state with a zero
//! row, so A_c is singular; A and B come together as blocks of exp([[A_c, B_c], [0, 0]] dt). Both
//! depend on the body speed v through G_iE(v) = G_nat + G_forced (v / v_ref)^n, so they are
//! precomputed on bins uniform in sqrt(v) and interpolated linearly.

pub mod fit;
pub mod log;
mod params;
mod state;

use nalgebra::{SMatrix, SVector};

pub use params::{ComputerParams, CouplingParams, JointLossCalibration, MotorParams, ThermalParams, A1_THERMAL_TOML};
pub use state::{InitialMotorDraw, MotorThermalState, OverheatEvent, Protection, ThermalConfig, ThermalWeighting};

/// Number of thermal nodes.
pub const NUM_NODES: usize = 14;
/// Number of motor nodes.
pub const NUM_MOTORS: usize = 12;
/// Index of the computer node.
pub const COMPUTER: usize = 12;
/// Index of the ambient node.
pub const AMBIENT: usize = 13;

/// A 14 x 14 matrix.
pub type NodeMatrix = SMatrix<f64, NUM_NODES, NUM_NODES>;
/// A 14-vector of node temperatures (C) or heat inputs (W).
pub type NodeVector = SVector<f64, NUM_NODES>;

/// Motor names in joint order, as the paper's hardware names them by leg and joint.
pub const MOTOR_NAMES: [&str; NUM_MOTORS] = [
    "FL_hip", "FL_thigh", "FL_calf", "FR_hip", "FR_thigh", "FR_calf", "RL_hip", "RL_thigh", "RL_calf", "RR_hip",
    "RR_thigh", "RR_calf",
];

/// Highest speed of the precomputed bins, m/s (above it the last bin is used).
pub const MAX_BIN_SPEED: f64 = 3.0;
/// Number of speed bins (uniform in sqrt(v)).
pub const NUM_BINS: usize = 64;

/// The discretised model: A(v) and B(v) on speed bins.
#[derive(Debug, Clone)]
pub struct ThermalModel {
    /// The parameters it was built from.
    pub params: ThermalParams,
    a: Vec<NodeMatrix>,
    b: Vec<NodeMatrix>,
}

/// Conductances between nodes (W/K) at body speed `speed` (m/s): the symmetric matrix G with
/// G[i][j] = conductance of edge i-j, ambient edges included.
pub fn conductances(params: &ThermalParams, speed: f64) -> NodeMatrix {
    let mut g = NodeMatrix::zeros();
    let forced = params.motor.forced_conductance_w_per_k
        * (speed.max(0.0) / params.motor.reference_speed_m_s).powf(params.motor.speed_exponent);
    let mut connect = |i: usize, j: usize, value: f64| {
        g[(i, j)] += value;
        g[(j, i)] += value;
    };
    for leg in 0..4 {
        let (hip, thigh, calf) = (3 * leg, 3 * leg + 1, 3 * leg + 2);
        connect(hip, thigh, params.coupling.hip_thigh_w_per_k);
        connect(thigh, calf, params.coupling.thigh_calf_w_per_k);
        connect(hip, COMPUTER, params.coupling.hip_computer_w_per_k);
    }
    for motor in 0..NUM_MOTORS {
        connect(motor, AMBIENT, params.motor.ambient_conductance_w_per_k + forced);
    }
    connect(COMPUTER, AMBIENT, params.computer.ambient_conductance_w_per_k);
    g
}

/// Heat capacities, J/K, shape [14] (ambient: infinite, represented by 0 in the inverse).
fn inverse_capacitances(params: &ThermalParams) -> NodeVector {
    let mut inverse = NodeVector::zeros();
    for motor in 0..NUM_MOTORS {
        inverse[motor] = 1.0 / params.motor.capacitance_j_per_k;
    }
    inverse[COMPUTER] = 1.0 / params.computer.capacitance_j_per_k;
    inverse
}

/// Continuous-time matrices (A_c, B_c) at body speed `speed`: dT/dt = A_c T + B_c u.
pub fn continuous(params: &ThermalParams, speed: f64) -> (NodeMatrix, NodeMatrix) {
    let g = conductances(params, speed);
    let inverse = inverse_capacitances(params);
    let mut a = NodeMatrix::zeros();
    let mut b = NodeMatrix::zeros();
    for i in 0..NUM_NODES {
        let total: f64 = (0..NUM_NODES).map(|j| g[(i, j)]).sum();
        for j in 0..NUM_NODES {
            a[(i, j)] = inverse[i] * (g[(i, j)] - if i == j { total } else { 0.0 });
        }
        b[(i, i)] = inverse[i];
    }
    (a, b)
}

/// Exact zero-order-hold discretisation over `dt` seconds, from one exponential of the block matrix.
pub fn discretise(a_continuous: &NodeMatrix, b_continuous: &NodeMatrix, dt: f64) -> (NodeMatrix, NodeMatrix) {
    let mut block = SMatrix::<f64, 28, 28>::zeros();
    block.fixed_view_mut::<NUM_NODES, NUM_NODES>(0, 0).copy_from(&(a_continuous * dt));
    block.fixed_view_mut::<NUM_NODES, NUM_NODES>(0, NUM_NODES).copy_from(&(b_continuous * dt));
    let exponential = block.exp();
    let a = exponential.fixed_view::<NUM_NODES, NUM_NODES>(0, 0).into_owned();
    let b = exponential.fixed_view::<NUM_NODES, NUM_NODES>(0, NUM_NODES).into_owned();
    (a, b)
}

fn bin_speed(index: usize) -> f64 {
    let fraction = index as f64 / (NUM_BINS - 1) as f64;
    fraction * fraction * MAX_BIN_SPEED
}

impl ThermalModel {
    /// Precomputes A(v) and B(v) on the speed bins.
    pub fn new(params: ThermalParams) -> Self {
        let dt = params.interval_s;
        let (a, b) = (0..NUM_BINS)
            .map(|index| {
                let (a_continuous, b_continuous) = continuous(&params, bin_speed(index));
                discretise(&a_continuous, &b_continuous, dt)
            })
            .unzip();
        Self { params, a, b }
    }

    /// The embedded A1 model.
    pub fn a1() -> Self {
        Self::new(ThermalParams::a1())
    }

    /// Interpolated (A, B) at speed `speed`, m/s.
    pub fn matrices(&self, speed: f64) -> (NodeMatrix, NodeMatrix) {
        let (low, weight) = self.bin(speed);
        let high = (low + 1).min(NUM_BINS - 1);
        (self.a[low] * (1.0 - weight) + self.a[high] * weight, self.b[low] * (1.0 - weight) + self.b[high] * weight)
    }

    fn bin(&self, speed: f64) -> (usize, f64) {
        let position = ((speed.max(0.0) / MAX_BIN_SPEED).sqrt().min(1.0)) * (NUM_BINS - 1) as f64;
        let low = (position.floor() as usize).min(NUM_BINS - 2);
        (low, (position - low as f64).clamp(0.0, 1.0))
    }

    /// Advances temperatures (C) by one interval with heat inputs `heat` (W) at body speed `speed` (m/s).
    ///
    /// Interpolates the two neighbouring bins' results rather than the matrices (same value, 2 matvecs
    /// per bin instead of a matrix blend).
    pub fn step(&self, temperatures: &mut NodeVector, heat: &NodeVector, speed: f64) {
        let (low, weight) = self.bin(speed);
        let high = (low + 1).min(NUM_BINS - 1);
        let from_low = self.a[low] * *temperatures + self.b[low] * heat;
        let from_high = self.a[high] * *temperatures + self.b[high] * heat;
        *temperatures = from_low * (1.0 - weight) + from_high * weight;
        debug_assert!(temperatures.iter().all(|value| value.is_finite()));
    }

    /// Heat inputs (W) of every node from the RMS joint torques (N m) and mean joint speeds (rad/s)
    /// over the interval, with the winding resistance at the current temperatures (C).
    pub fn heat_inputs(
        &self,
        torque_rms: &[f32; NUM_MOTORS],
        joint_speed: &[f32; NUM_MOTORS],
        temperatures: &NodeVector,
    ) -> NodeVector {
        let motor = &self.params.motor;
        let mut heat = NodeVector::zeros();
        for index in 0..NUM_MOTORS {
            let current = f64::from(torque_rms[index]) / motor.gear_ratio / motor.torque_constant_nm_per_a;
            let resistance = motor.phase_resistance_ohm
                * (1.0 + motor.copper_coefficient_per_k * (temperatures[index] - motor.reference_temperature_c));
            let speed = f64::from(joint_speed[index]).abs();
            let friction = (motor.friction_coulomb_w_per_rad_s + motor.friction_viscous_w_per_rad2_s2 * speed) * speed;
            heat[index] = 1.5 * resistance * current * current + motor.driver_heat_w + friction;
        }
        heat[COMPUTER] = self.params.computer.heat_w;
        heat
    }

    /// Steady temperature offset of the computer above ambient with no motor heat, C.
    pub fn computer_steady_offset(&self) -> f64 {
        self.params.computer.heat_w / self.params.computer.ambient_conductance_w_per_k
    }
}

#[cfg(test)]
mod tests;
