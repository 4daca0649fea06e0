//! Sim2sim: the shipped policies, exported to ONNX, walk the MuJoCo Menagerie A1 with
//! deploy/mujoco/deploy_mujoco.py (mujoco and onnxruntime from target/py-venv, `make python-client`)
//! at 0.5 m/s for 20 s, and the script reports the walking check's figures.

use std::process::Command;

use thermoloco_tests::{export_onnx, python, workspace};

#[test]
fn the_shipped_policies_walk_in_mujoco_from_their_onnx_export() {
    for policy in ["default", "nlp"] {
        let out = export_onnx(policy, "sim2sim");
        let run = Command::new(python())
            .arg(workspace().join("deploy/mujoco/deploy_mujoco.py"))
            .arg("--policy")
            .arg(&out)
            .args(["--speed", "0.5", "--duration", "20"])
            .output()
            .unwrap();
        assert!(run.status.success(), "{policy}: {}", String::from_utf8_lossy(&run.stderr));
        let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        // Measured (RESULTS.md, section 10): both walk the 20 s without a fall, slower than
        // commanded (0.33 and 0.36 m/s): the Menagerie joints have the losses rapier's training lacked.
        assert!(report["fell_s"].is_null(), "{policy} fell in MuJoCo: {report}");
        let speed = report["mean_speed"].as_f64().unwrap();
        assert!(speed > 0.2 && speed < 0.7, "{policy}: {report}");
        for figure in ["mean_speed_error", "mean_lateral_speed", "mean_yaw_rate", "heading_drift_deg"] {
            assert!(report[figure].as_f64().unwrap().is_finite(), "{policy}: {figure} in {report}");
        }
        let _ = std::fs::remove_dir_all(&out);
    }
}
