//! `thermoloco export --format onnx` of the shipped policies and of a residual checkpoint, run with onnxruntime (installed into
//! target/py-venv by `make python-client`) against the pure-Rust forward pass's actions on seeded
//! random and on recorded histories, within 1e-5; and the thermal model's Python port
//! (deploy/mujoco/thermal.py) against the Rust model's reference run in check.json.

use std::process::Command;

use thermoloco_tests::{export_onnx, python};

const RUN: &str = r#"
import json, sys
import numpy as np, onnxruntime as ort
folder = sys.argv[1]
session = ort.InferenceSession(folder + "/policy.onnx")
check = json.load(open(folder + "/check.json"))
meta = json.load(open(folder + "/policy.json"))
feeds = {"history": np.array(check["history"], dtype=np.float32)}
if "residual_observation" in check:
    feeds["residual_observation"] = np.array(check["residual_observation"], dtype=np.float32)
for given in session.get_inputs():
    assert given.shape[1] == meta["inputs"][given.name]["shape"][1], given
assert sorted(feeds) == sorted(given.name for given in session.get_inputs())
actions = session.run(["actions"], feeds)[0]
expected = np.array(check["actions"], dtype=np.float32)
sys.path.insert(0, sys.argv[2])
from thermal import ThermalModel
reference = check["thermal"]
model = ThermalModel(meta["thermal"])
temperatures = model.initial(reference["motors_c"], reference["ambient_c"])
thermal_error = 0.0
for interval, after in zip(reference["intervals"], reference["temperatures"]):
    heat = model.heat_inputs(np.array(interval["torque_rms"]), np.array(interval["joint_speed"]), temperatures)
    temperatures = model.step(temperatures, heat, interval["body_speed"])
    thermal_error = max(thermal_error, float(np.abs(temperatures - np.array(after)).max()))
print(json.dumps({"rows": int(actions.shape[0]), "max_error": float(np.abs(actions - expected).max()),
                  "thermal_error": thermal_error, "thermal_intervals": len(reference["intervals"]),
                  "thermal_rise": float(temperatures[:12].max() - reference["motors_c"]),
                  "largest_action": float(np.abs(expected).max()), "joints": len(meta["joint_names"]),
                  "inputs": sorted(feeds)}))
"#;

/// A residual checkpoint the repository ships (the capped run B of RESULTS.md, section 4).
const RESIDUAL: &str = "learner/checkpoints/residual-per-robot-lr1e-3/iter_0000300";

#[test]
fn exported_onnx_policies_act_as_the_rust_forward_pass() {
    let residual = thermoloco_tests::workspace().join(RESIDUAL).display().to_string();
    for policy in ["default", "nlp", residual.as_str()] {
        let out = export_onnx(policy, "export");
        let port = thermoloco_tests::workspace().join("deploy/mujoco");
        let run = Command::new(python()).args(["-c", RUN]).arg(&out).arg(&port).output().unwrap();
        assert!(run.status.success(), "{policy}: {}", String::from_utf8_lossy(&run.stderr));
        let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        // 8 random and 8 recorded histories; actions of order 1, so an error below 1e-5 is the
        // same graph, not a near miss.
        assert_eq!(report["rows"], 16, "{policy}: {report}");
        assert_eq!(report["joints"], 12, "{policy}: {report}");
        // The residual graph reads eq. 5's observation beside the history; its actions are
        // clip(nominal) + clip(residual), computed by the Rust side from both forward passes.
        let inputs = if policy == residual { 2 } else { 1 };
        assert_eq!(report["inputs"].as_array().unwrap().len(), inputs, "{policy}: {report}");
        assert!(report["largest_action"].as_f64().unwrap() > 0.1, "{policy}: {report}");
        assert!(report["max_error"].as_f64().unwrap() < 1e-5, "{policy}: {report}");
        // The Python port of the thermal model (deploy/mujoco/thermal.py) against the Rust model
        // on 5 s of seeded load: the same temperatures to rounding, and the load heats the motors.
        assert_eq!(report["thermal_intervals"], 250, "{policy}: {report}");
        assert!(report["thermal_error"].as_f64().unwrap() < 1e-9, "{policy}: {report}");
        assert!(report["thermal_rise"].as_f64().unwrap() > 0.1, "{policy}: {report}");
        let _ = std::fs::remove_dir_all(&out);
    }
}

const LOAD_TORCHSCRIPT: &str = r#"
import json, sys
import numpy as np, torch
folder = sys.argv[1]
module = torch.jit.load(folder + "/policy.pt")
check = json.load(open(folder + "/check.json"))
inputs = [torch.tensor(check["history"], dtype=torch.float32)]
if "residual_observation" in check:
    inputs.append(torch.tensor(check["residual_observation"], dtype=torch.float32))
actions = module(*inputs).detach().numpy()
expected = np.array(check["actions"], dtype=np.float32)
print(json.dumps({"rows": int(actions.shape[0]), "max_error": float(np.abs(actions - expected).max()),
                  "largest_action": float(np.abs(expected).max()), "inputs": len(inputs)}))
"#;

#[test]
fn exported_torchscript_policies_load_in_torch_and_act_as_the_rust_forward_pass() {
    // The torch wheel `make setup` installed (what .libtorch links to) is the interpreter's torch.
    let torch_site = std::fs::canonicalize(thermoloco_tests::workspace().join(".libtorch")).unwrap();
    let torch_site = torch_site.parent().unwrap().to_path_buf();
    let residual = thermoloco_tests::workspace().join(RESIDUAL).display().to_string();
    for (index, policy) in ["default", "nlp", residual.as_str()].into_iter().enumerate() {
        let out = std::env::temp_dir().join(format!("thermoloco-torchscript-{index}-{}", std::process::id()));
        let exported = Command::new(thermoloco_tests::binary("thermoloco"))
            .args(["export", "--policy", policy, "--format", "torchscript", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(exported.status.success(), "{policy}: {}", String::from_utf8_lossy(&exported.stderr));
        let run = Command::new(python())
            .env("PYTHONPATH", &torch_site)
            .args(["-c", LOAD_TORCHSCRIPT])
            .arg(&out)
            .output()
            .unwrap();
        assert!(run.status.success(), "{policy}: {}", String::from_utf8_lossy(&run.stderr));
        let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        // Traced on one history, run on 16: the batch size is not baked into the module. A residual
        // module also reads eq. 5's observation, and acts clip(nominal) + clip(residual).
        assert_eq!(report["rows"], 16, "{policy}: {report}");
        assert_eq!(report["inputs"], if policy == residual { 2 } else { 1 }, "{policy}: {report}");
        assert!(report["largest_action"].as_f64().unwrap() > 0.1, "{policy}: {report}");
        assert!(report["max_error"].as_f64().unwrap() < 1e-5, "{policy}: {report}");
        let _ = std::fs::remove_dir_all(&out);
    }
}
