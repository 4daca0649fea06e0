"""MuJoCo side of `envs-bench`: the same A1 protocol in MuJoCo's C rollout, one thread.

Usage: python3 mujoco_rollout.py --model mujoco_a1.xml [--hfield FILE] [--lite] [--joint-losses] --nbatch 64 --steps 200

Model edits (as the issue asks): meshes, textures and visual geoms stripped; joint damping and
frictionloss zeroed (kept as Menagerie has them with --joint-losses); position actuators become the explicit PD law tau = 40 (q* - q) - 1.0 qdot clipped at
33.5 N m; dt 0.005; self-collisions off. --lite switches to the peer's contacts (pyramidal cone, no impratio,
foot condim 3); without it Menagerie's (elliptic cone, impratio 100). The heightfield file holds
u32 nx, u32 ny, f32 scale, then nx*ny f32 heights (index ix + iy*nx), the exact grid rapier collides with.
Random-action protocol: targets q0 + 0.25 N(0, 1), a new draw every 4 physics steps (one policy step).
Prints one JSON line: policy steps per second over nbatch robots.
"""
import argparse
import json
import struct
import time
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
from mujoco import rollout

KP, KD, TORQUE = 40.0, 1.0, 33.5
# Menagerie actuator order FR, FL, RR, RL (hip, thigh, calf).
Q0 = np.array([-0.1, 0.8, -1.5, 0.1, 0.8, -1.5, -0.1, 1.0, -1.5, 0.1, 1.0, -1.5])


def build_xml(path, lite, hfield, joint_losses=False):
    root = ET.parse(path).getroot()
    compiler = root.find("compiler")
    compiler.attrib.pop("meshdir", None)
    compiler.attrib.pop("texturedir", None)
    option = root.find("option")
    if option is None:
        option = ET.SubElement(root, "option")
    option.set("timestep", "0.005")
    if lite:
        option.set("cone", "pyramidal")
        option.attrib.pop("impratio", None)
    asset = root.find("asset")
    for element in list(asset):
        if element.tag in ("mesh", "texture") or element.get("name") == "carbonfibre":
            asset.remove(element)
    for parent in root.iter():
        for geom in list(parent):
            if geom.tag == "geom" and geom.get("class") == "visual":
                parent.remove(geom)
    for default in root.iter("default"):
        joint = default.find("joint")
        if joint is not None and not joint_losses:
            joint.set("damping", "0")
            joint.set("frictionloss", "0")
        position = default.find("position")
        if position is not None:
            position.attrib.pop("ctrlrange", None)
            position.set("kp", str(KP))
            position.set("kv", str(KD))
            position.set("forcerange", f"{-TORQUE} {TORQUE}")
        geom = default.find("geom")
        if geom is not None and default.get("class") == "foot" and lite:
            geom.set("condim", "3")
    for actuator in root.find("actuator"):
        actuator.set("ctrllimited", "false")
    for geom in root.find(".//body[@name='trunk']").iter("geom"):
        geom.set("contype", "1")
        geom.set("conaffinity", "0")
    world = root.find("worldbody")
    if hfield is None:
        ET.SubElement(world, "geom", name="floor", type="plane", size="0 0 0.05", contype="1", conaffinity="1")
    else:
        nx, ny, scale, heights = hfield
        low, high = float(heights.min()), float(heights.max())
        elevation = max(high - low, 1e-3)
        ET.SubElement(asset, "hfield", name="terrain", nrow=str(ny), ncol=str(nx),
                      size=f"{(nx - 1) * scale / 2} {(ny - 1) * scale / 2} {elevation} 0.1")
        ET.SubElement(world, "geom", name="floor", type="hfield", hfield="terrain",
                      pos=f"{(nx - 1) * scale / 2} {(ny - 1) * scale / 2} {low}", contype="1", conaffinity="1")
    return ET.tostring(root, encoding="unicode")


def read_hfield(path):
    with open(path, "rb") as handle:
        nx, ny, scale = struct.unpack("<IIf", handle.read(12))
        heights = np.frombuffer(handle.read(), dtype="<f4").astype(np.float64)
    return nx, ny, scale, heights


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--model", required=True)
    parser.add_argument("--hfield")
    parser.add_argument("--lite", action="store_true")
    parser.add_argument("--joint-losses", action="store_true", help="keep Menagerie's damping and frictionloss")
    parser.add_argument("--nbatch", type=int, default=64)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--origins", help="comma-separated x:y:z spawn origins")
    args = parser.parse_args()
    hfield = read_hfield(args.hfield) if args.hfield else None
    model = mujoco.MjModel.from_xml_string(build_xml(args.model, args.lite, hfield, args.joint_losses))
    if hfield is not None:
        nx, ny, scale, heights = hfield
        low, high = heights.min(), heights.max()
        model.hfield_data[:] = ((heights - low) / max(high - low, 1e-3)).astype(np.float32)
    data = mujoco.MjData(model)
    origins = [[0.0, 0.0, 0.0]]
    if args.origins:
        origins = [[float(value) for value in item.split(":")] for item in args.origins.split(",")]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    states = []
    for index in range(args.nbatch):
        mujoco.mj_resetData(model, data)
        origin = origins[index % len(origins)]
        data.qpos[0:3] = [origin[0], origin[1], origin[2] + 0.42]
        data.qpos[3:7] = [1, 0, 0, 0]
        data.qpos[7:19] = Q0
        mujoco.mj_forward(model, data)
        state = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, data, state, spec)
        states.append(state)
    states = np.array(states)
    rng = np.random.default_rng(0)
    targets = Q0 + 0.25 * rng.standard_normal((args.nbatch, args.steps, 12))
    control = np.repeat(targets, 4, axis=1)
    rollout.rollout(model, data, states, control[:, :20])  # warm-up
    start = time.perf_counter()
    rollout.rollout(model, data, states, control)
    elapsed = time.perf_counter() - start
    print(json.dumps({"policy_steps_per_s": args.nbatch * args.steps / elapsed, "lite": args.lite,
                      "heightfield": hfield is not None, "nbatch": args.nbatch, "steps": args.steps,
                      "mujoco": mujoco.__version__}))


if __name__ == "__main__":
    main()
