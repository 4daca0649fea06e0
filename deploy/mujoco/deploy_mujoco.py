"""Sim2sim: a policy exported by `thermoloco export --format onnx` walks the MuJoCo Menagerie A1.

Driven by the exported model (policy.onnx) and its metadata (policy.json) alone, as a robot's
deploy script is: the observation frame built as the envs build it (newest frame first in the
history), the policy at 50 Hz, PD in torque at 200 Hz clipped at the torque limits, joints mapped
by name. The motors heat by the project's thermal model (thermal.py, its parameters from
policy.json), which feeds a residual policy's eq. 5 temperatures (or `--constant-temperature C`
holds them). Reports the walking check's figures and the hottest motor as one JSON line.

    python deploy/mujoco/deploy_mujoco.py --policy DIR --speed 0.5 --duration 20
    python deploy/mujoco/deploy_mujoco.py --policy DIR --schedule "0:0.5,0,0;10:1.0,0,0"
    python deploy/mujoco/deploy_mujoco.py --policy RESIDUAL_DIR --motor-c 50 --ambient-c 25
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import mujoco
import numpy as np
import onnxruntime as ort

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from thermal import MotorTemperatures, ThermalModel  # noqa: E402


def quat_rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v in the frame of the unit quaternion q = (w, x, y, z)."""
    w, xyz = q[0], q[1:]
    return v * (2.0 * w * w - 1.0) - np.cross(xyz, v) * w * 2.0 + xyz * np.dot(xyz, v) * 2.0


def yaw_of(q: np.ndarray) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def parse_schedule(text: str | None, speed: float) -> list[tuple[float, np.ndarray]]:
    """`t:vx,vy,yaw;t:...` (seconds from the start), or a constant forward speed."""
    if not text:
        return [(0.0, np.array([speed, 0.0, 0.0], dtype=np.float32))]
    schedule = []
    for item in text.split(";"):
        start, command = item.split(":")
        schedule.append((float(start), np.array([float(value) for value in command.split(",")], dtype=np.float32)))
    return sorted(schedule, key=lambda entry: entry[0])


class Deployment:
    """The exported policy acting on a MuJoCo model of the robot."""

    def __init__(self, folder: str, model_path: str, motor_c: float, ambient_c: float, constant_c: float | None):
        self.meta = json.load(open(os.path.join(folder, "policy.json")))
        self.session = ort.InferenceSession(os.path.join(folder, "policy.onnx"))
        self.model = mujoco.MjModel.from_xml_path(model_path)
        self.data = mujoco.MjData(self.model)
        names = self.meta["joint_names"]
        self.qpos_index = np.array([self.model.jnt_qposadr[self.model.joint(name).id] for name in names])
        self.qvel_index = np.array([self.model.jnt_dofadr[self.model.joint(name).id] for name in names])
        self.actuator_index = np.array(
            [next(a for a in range(self.model.nu) if self.model.actuator_trnid[a, 0] == self.model.joint(name).id)
             for name in names])
        self.default = np.array(self.meta["default_joint_angles"], dtype=np.float32)
        self.limits = np.array(self.meta["torque_limits"], dtype=np.float32)
        history = self.meta["inputs"]["history"]
        self.frame_size = history["frame_size"]
        self.frames = history["frames"]
        self.blocks = [block["name"] for block in history["frame"]]
        unknown = set(self.blocks) - {"commands", "ang_vel", "projected_gravity", "dof_pos", "dof_vel", "last_action"}
        if unknown:
            raise SystemExit(f"this script builds no {sorted(unknown)} block (a policy with temperatures or observed velocity)")
        self.history = None
        self.actions = np.zeros(len(names), dtype=np.float32)
        self.residual = "residual_observation" in self.meta["inputs"]
        self.last_residual = np.zeros(len(names), dtype=np.float32)
        self.start_c, self.ambient_c, self.constant_c = motor_c, ambient_c, constant_c
        self.thermal_model = ThermalModel(self.meta["thermal"])
        self.thermal = MotorTemperatures(self.thermal_model, motor_c, ambient_c)

    def temperatures(self) -> np.ndarray:
        """Motor temperatures, C: the model's, or the constant the user gave."""
        if self.constant_c is not None:
            return np.full(len(self.default), self.constant_c, dtype=np.float32)
        return self.thermal.motors()

    def residual_observation(self, frame: np.ndarray) -> np.ndarray:
        """Eq. 5's observation as the envs write it: the frame without its last action, the scaled
        temperatures, the latent (filled by the graph) and the last residual action."""
        scales, clip = self.meta["observation_scales"], self.meta["observation_clip"]
        scaled = np.clip((self.temperatures() - scales["temperature_offset"]) / scales["temperature_scale"], -clip, clip)
        return np.concatenate([frame[:33], scaled, np.zeros(16, dtype=np.float32), self.last_residual]).astype(np.float32)

    def reset(self, height: float):
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:3] = [0.0, 0.0, height]
        self.data.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
        self.data.qpos[self.qpos_index] = self.default
        mujoco.mj_forward(self.model, self.data)
        self.history = None
        self.actions[:] = 0.0
        self.last_residual[:] = 0.0
        self.thermal = MotorTemperatures(self.thermal_model, self.start_c, self.ambient_c)

    def frame(self, command: np.ndarray) -> np.ndarray:
        scales, clip = self.meta["observation_scales"], self.meta["observation_clip"]
        quat = self.data.qpos[3:7].copy()
        values = {
            "commands": command * np.array(scales["commands"], dtype=np.float32),
            "ang_vel": self.data.qvel[3:6] * scales["ang_vel"],  # free joint angular velocity, body frame
            "projected_gravity": quat_rotate_inverse(quat, np.array([0.0, 0.0, -1.0])),
            "dof_pos": self.data.qpos[self.qpos_index] - self.default,
            "dof_vel": self.data.qvel[self.qvel_index] * scales["dof_vel"],
            "last_action": self.actions,
        }
        frame = np.concatenate([np.asarray(values[name], dtype=np.float32) for name in self.blocks])
        assert frame.size == self.frame_size
        return np.clip(frame, -clip, clip)

    def act(self, command: np.ndarray):
        frame = self.frame(command)
        if self.history is None:
            self.history = np.tile(frame, self.frames)
        else:
            self.history = np.concatenate([frame, self.history[: -self.frame_size]])
        clip = self.meta["clip_actions"]
        feeds = {"history": self.history[None, :].astype(np.float32)}
        if not self.residual:
            actions = self.session.run(["actions"], feeds)[0][0]
            self.actions = np.clip(actions, -clip, clip).astype(np.float32)
            return self.default + self.meta["action_scale"] * self.actions
        feeds["residual_observation"] = self.residual_observation(frame)[None, :]
        total, nominal, residual = self.session.run(["actions", "nominal_actions", "residual_actions"], feeds)
        # The frame's last action is the nominal's; eq. 5's is the residual's (both clipped, as applied).
        self.actions = np.clip(nominal[0], -clip, clip).astype(np.float32)
        self.last_residual = np.clip(residual[0], -clip, clip).astype(np.float32)
        return self.default + self.meta["action_scale"] * total[0]

    def pd_steps(self, targets: np.ndarray):
        kp, kd = self.meta["kp"], self.meta["kd"]
        for _ in range(self.meta["decimation"]):
            q = self.data.qpos[self.qpos_index]
            dq = self.data.qvel[self.qvel_index]
            torques = np.clip(kp * (targets - q) - kd * dq, -self.limits, self.limits)
            self.data.ctrl[self.actuator_index] = torques
            mujoco.mj_step(self.model, self.data)
            self.thermal.accumulate(torques, self.data.qvel[self.qvel_index])
        self.thermal.advance(float(np.hypot(self.data.qvel[0], self.data.qvel[1])))


def run(args) -> dict:
    deployment = Deployment(args.policy, args.model, args.motor_c, args.ambient_c, args.constant_temperature)
    schedule = parse_schedule(args.schedule, args.speed)
    policy_dt = deployment.meta["physics_dt"] * deployment.meta["decimation"]
    if abs(deployment.model.opt.timestep - deployment.meta["physics_dt"]) > 1e-9:
        raise SystemExit(f"the model's timestep {deployment.model.opt.timestep} is not the policy's {deployment.meta['physics_dt']}")
    deployment.reset(args.spawn_height)
    start_yaw = yaw_of(deployment.data.qpos[3:7])
    steps = int(round(args.duration / policy_dt))
    errors, forward, lateral, yaw_rates = [], [], [], []
    fell_s, first_overheat_s = None, None
    max_c = deployment.meta["thermal"]["max_temperature_c"]
    for step in range(steps):
        time_s = step * policy_dt
        command = [entry[1] for entry in schedule if entry[0] <= time_s][-1]
        deployment.pd_steps(deployment.act(command))
        if first_overheat_s is None and deployment.thermal.motors().max() > max_c:
            first_overheat_s = (step + 1) * policy_dt
        quat = deployment.data.qpos[3:7]
        velocity = quat_rotate_inverse(quat, deployment.data.qvel[:3])
        gravity = quat_rotate_inverse(quat, np.array([0.0, 0.0, -1.0]))
        if deployment.data.qpos[2] < args.fall_height or -gravity[2] < math.cos(math.radians(60.0)):
            fell_s = (step + 1) * policy_dt
            break
        if time_s >= 2.0:
            errors.append(abs(velocity[0] - command[0]))
            forward.append(velocity[0])
            lateral.append(velocity[1])
            yaw_rates.append(deployment.data.qvel[5])
    turn = (yaw_of(deployment.data.qpos[3:7]) - start_yaw + math.pi) % (2.0 * math.pi) - math.pi
    mean = lambda values: float(np.mean(values)) if values else float("nan")
    report = {
        "policy": args.policy,
        "simulator": f"mujoco {mujoco.__version__}",
        "duration_s": args.duration,
        "mean_speed": mean(forward),
        "mean_speed_error": mean(errors),
        "mean_lateral_speed": abs(mean(lateral)),
        "mean_yaw_rate": abs(mean(yaw_rates)),
        "heading_drift_deg": abs(math.degrees(turn)),
        "fell_s": fell_s,
        "stage": deployment.meta["stage"],
        "hottest_motor_c": float(deployment.thermal.motors().max()),
        "hottest_motor": deployment.meta["joint_names"][int(np.argmax(deployment.thermal.motors()))],
        "first_overheat_s": first_overheat_s,
    }
    report["passed"] = (fell_s is None and report["mean_speed_error"] < 0.1 and report["mean_yaw_rate"] < 0.05)
    return report


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, help="folder of thermoloco export --format onnx")
    parser.add_argument("--model", default=os.path.join(HERE, "a1.xml"), help="MJCF of the robot")
    parser.add_argument("--speed", type=float, default=0.5, help="forward command, m/s (without --schedule)")
    parser.add_argument("--schedule", help="commands over time: 't:vx,vy,yaw;t:...'")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds")
    parser.add_argument("--spawn-height", type=float, default=0.31, help="base height at the start, m (feet on the ground in the default pose)")
    parser.add_argument("--fall-height", type=float, default=0.15, help="a base below this has fallen, m")
    parser.add_argument("--motor-c", type=float, default=30.0, help="every motor's start temperature, C")
    parser.add_argument("--ambient-c", type=float, default=25.0, help="ambient temperature, C")
    parser.add_argument("--constant-temperature", type=float, help="hold the residual's temperature inputs at this, C (no model)")
    args = parser.parse_args()
    print(json.dumps(run(args)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
