"""The project's 14-node motor thermal model (paper eq. 3-4), ported from envs/src/thermal/mod.rs.

Nodes 0..12 are the motors in joint order, 12 the onboard computer, 13 ambient. C_i dT_i/dt =
-(T_i - T_E) G_iE(v) - sum_j (T_i - T_j) G_ij + Q_i, with G_iE(v) = G_nat + G_forced (v / v_ref)^n;
discretised by zero-order hold over `interval_s` on speed bins uniform in sqrt(v), interpolated
linearly; heat Q = 1.5 R(T) I^2 + driver heat + friction from each interval's RMS torque and mean
|joint speed|. The parameters come from an export's policy.json (`thermal`). The export suite checks
this port against the Rust model on check.json's `thermal` sequence.
"""

from __future__ import annotations

import numpy as np

NUM_MOTORS, COMPUTER, AMBIENT, NUM_NODES = 12, 12, 13, 14
MAX_BIN_SPEED, NUM_BINS = 3.0, 64


def expm(matrix: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a 20-term Taylor series (numpy only)."""
    norm = np.abs(matrix).sum(axis=1).max()
    squarings = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.5 else 0
    scaled = matrix / (2.0**squarings)
    result, term = np.eye(matrix.shape[0]), np.eye(matrix.shape[0])
    for k in range(1, 21):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


class ThermalModel:
    """A(v) and B(v) on the speed bins, as the Rust `ThermalModel` precomputes them."""

    def __init__(self, params: dict):
        self.params = params
        self.a, self.b = [], []
        for index in range(NUM_BINS):
            a, b = self.discretise(*self.continuous(self.bin_speed(index)))
            self.a.append(a)
            self.b.append(b)

    @staticmethod
    def bin_speed(index: int) -> float:
        fraction = index / (NUM_BINS - 1)
        return fraction * fraction * MAX_BIN_SPEED

    def conductances(self, speed: float) -> np.ndarray:
        motor, coupling = self.params["motor"], self.params["coupling"]
        forced = motor["forced_conductance_w_per_k"] * (max(speed, 0.0) / motor["reference_speed_m_s"]) ** motor["speed_exponent"]
        g = np.zeros((NUM_NODES, NUM_NODES))

        def connect(i: int, j: int, value: float):
            g[i, j] += value
            g[j, i] += value

        for leg in range(4):
            hip, thigh, calf = 3 * leg, 3 * leg + 1, 3 * leg + 2
            connect(hip, thigh, coupling["hip_thigh_w_per_k"])
            connect(thigh, calf, coupling["thigh_calf_w_per_k"])
            connect(hip, COMPUTER, coupling["hip_computer_w_per_k"])
        for index in range(NUM_MOTORS):
            connect(index, AMBIENT, motor["ambient_conductance_w_per_k"] + forced)
        connect(COMPUTER, AMBIENT, self.params["computer"]["ambient_conductance_w_per_k"])
        return g

    def continuous(self, speed: float) -> tuple[np.ndarray, np.ndarray]:
        g = self.conductances(speed)
        inverse = np.zeros(NUM_NODES)
        inverse[:NUM_MOTORS] = 1.0 / self.params["motor"]["capacitance_j_per_k"]
        inverse[COMPUTER] = 1.0 / self.params["computer"]["capacitance_j_per_k"]
        a = inverse[:, None] * (g - np.diag(g.sum(axis=1)))
        return a, np.diag(inverse)

    def discretise(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dt = self.params["interval_s"]
        block = np.zeros((2 * NUM_NODES, 2 * NUM_NODES))
        block[:NUM_NODES, :NUM_NODES] = a * dt
        block[:NUM_NODES, NUM_NODES:] = b * dt
        exponential = expm(block)
        return exponential[:NUM_NODES, :NUM_NODES], exponential[:NUM_NODES, NUM_NODES:]

    def bin(self, speed: float) -> tuple[int, float]:
        position = min(np.sqrt(max(speed, 0.0) / MAX_BIN_SPEED), 1.0) * (NUM_BINS - 1)
        low = min(int(np.floor(position)), NUM_BINS - 2)
        return low, float(np.clip(position - low, 0.0, 1.0))

    def step(self, temperatures: np.ndarray, heat: np.ndarray, speed: float) -> np.ndarray:
        low, weight = self.bin(speed)
        high = min(low + 1, NUM_BINS - 1)
        from_low = self.a[low] @ temperatures + self.b[low] @ heat
        from_high = self.a[high] @ temperatures + self.b[high] @ heat
        return from_low * (1.0 - weight) + from_high * weight

    def heat_inputs(self, torque_rms: np.ndarray, joint_speed: np.ndarray, temperatures: np.ndarray) -> np.ndarray:
        motor = self.params["motor"]
        current = torque_rms / motor["gear_ratio"] / motor["torque_constant_nm_per_a"]
        resistance = motor["phase_resistance_ohm"] * (
            1.0 + motor["copper_coefficient_per_k"] * (temperatures[:NUM_MOTORS] - motor["reference_temperature_c"]))
        speed = np.abs(joint_speed)
        friction = (motor["friction_coulomb_w_per_rad_s"] + motor["friction_viscous_w_per_rad2_s2"] * speed) * speed
        heat = np.zeros(NUM_NODES)
        heat[:NUM_MOTORS] = 1.5 * resistance * current * current + motor["driver_heat_w"] + friction
        heat[COMPUTER] = self.params["computer"]["heat_w"]
        return heat

    def initial(self, motors_c: float, ambient_c: float) -> np.ndarray:
        """Every motor at `motors_c`, the computer at its steady offset above ambient."""
        computer = self.params["computer"]
        temperatures = np.full(NUM_NODES, float(motors_c))
        temperatures[COMPUTER] = ambient_c + computer["heat_w"] / computer["ambient_conductance_w_per_k"]
        temperatures[AMBIENT] = ambient_c
        return temperatures


class MotorTemperatures:
    """The model in the loop: torques and joint speeds each physics step, one model step per interval."""

    def __init__(self, model: ThermalModel, motors_c: float, ambient_c: float):
        self.model = model
        self.temperatures = model.initial(motors_c, ambient_c)
        self.torque_squares = np.zeros(NUM_MOTORS)
        self.speed_sums = np.zeros(NUM_MOTORS)
        self.samples = 0

    def accumulate(self, torques: np.ndarray, joint_speeds: np.ndarray):
        self.torque_squares += np.asarray(torques, dtype=np.float64) ** 2
        self.speed_sums += np.abs(joint_speeds)
        self.samples += 1

    def advance(self, body_speed: float):
        samples = max(self.samples, 1)
        heat = self.model.heat_inputs(np.sqrt(self.torque_squares / samples), self.speed_sums / samples, self.temperatures)
        self.temperatures = self.model.step(self.temperatures, heat, body_speed)
        self.torque_squares[:] = 0.0
        self.speed_sums[:] = 0.0
        self.samples = 0

    def motors(self) -> np.ndarray:
        return self.temperatures[:NUM_MOTORS].astype(np.float32)
