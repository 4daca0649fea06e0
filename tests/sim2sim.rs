//! Sim2sim: the shipped policies, exported to ONNX, walk the MuJoCo Menagerie A1 with
//! deploy/mujoco/deploy_mujoco.py (mujoco and onnxruntime from target/py-venv, `make python-client`)
//! at 0.5 m/s for 20 s, and so does a residual checkpoint with its temperatures from the thermal
//! model's port in the loop; the script reports the walking check's figures and the hottest motor.

use std::process::Command;

use thermoloco_tests::{export_onnx, python, workspace};

/// A residual checkpoint the repository ships (the capped run B of RESULTS.md, section 4).
const RESIDUAL: &str = "learner/checkpoints/residual-per-robot-lr1e-3/iter_0000300";

#[test]
fn the_shipped_policies_and_a_residual_walk_in_mujoco_from_their_onnx_export() {
    let residual = workspace().join(RESIDUAL).display().to_string();
    for policy in ["default", "nlp", residual.as_str()] {
        let out = export_onnx(policy, "sim2sim");
        let run = Command::new(python())
            .arg(workspace().join("deploy/mujoco/deploy_mujoco.py"))
            .arg("--policy")
            .arg(&out)
            .args(["--speed", "0.5", "--duration", "20", "--motor-c", "50"])
            .output()
            .unwrap();
        assert!(run.status.success(), "{policy}: {}", String::from_utf8_lossy(&run.stderr));
        let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        // Measured (RESULTS.md, section 10): both walk the 20 s without a fall, slower than
        // commanded (0.33 and 0.36 m/s): the Menagerie joints have the losses rapier's training lacked.
        assert!(report["fell_s"].is_null(), "{policy} fell in MuJoCo: {report}");
        let speed = report["mean_speed"].as_f64().unwrap();
        assert!(speed > 0.2 && speed < 0.7, "{policy}: {report}");
        // The motors heat by the thermal model's port in the loop (a residual reads them): from 50 C
        // in 25 C ambient, 20 s of walking moves the hottest by well under 5 C either way.
        let hottest = report["hottest_motor_c"].as_f64().unwrap();
        assert!((45.0..55.0).contains(&hottest) && hottest != 50.0, "{policy}: {report}");
        let stage = if policy == residual { "residual" } else { "nominal" };
        assert_eq!(report["stage"], stage, "{policy}: {report}");
        for figure in ["mean_speed_error", "mean_lateral_speed", "mean_yaw_rate", "heading_drift_deg"] {
            assert!(report[figure].as_f64().unwrap().is_finite(), "{policy}: {figure} in {report}");
        }
        let _ = std::fs::remove_dir_all(&out);
    }
}
