//! TensorBoard event files of a real training run, read back with the `tensorboard` package
//! (installed into target/py-venv by `make python-client`): every figure of an iteration's
//! metrics line is a scalar tag at step = iteration.

use std::process::Command;

use thermoloco_tests::{binary, python};

const READ_BACK: &str = r#"
import json, sys
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
accumulator = EventAccumulator(sys.argv[1], size_guidance={"scalars": 0})
accumulator.Reload()
tags = accumulator.Tags()["scalars"]
print(json.dumps({tag: [[event.step, event.value] for event in accumulator.Scalars(tag)] for tag in tags}))
"#;

#[test]
fn a_training_run_writes_every_metric_as_a_tensorboard_scalar() {
    let run = std::env::temp_dir().join(format!("thermoloco-tensorboard-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&run);
    let output = Command::new(binary("thermoloco"))
        .args(["train", "--preset", "smoke", "--iterations", "2", "--in-process", "--run-dir"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let events: Vec<_> = std::fs::read_dir(&run)
        .unwrap()
        .filter_map(|entry| entry.ok().map(|entry| entry.file_name().to_string_lossy().into_owned()))
        .filter(|name| name.starts_with("events.out.tfevents."))
        .collect();
    assert_eq!(events.len(), 1, "{events:?}");
    let read = Command::new(python()).args(["-c", READ_BACK]).arg(&run).output().unwrap();
    assert!(read.status.success(), "{}", String::from_utf8_lossy(&read.stderr));
    let scalars: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();
    // Every number of the last metrics line is a tag of the nominal stage, at steps 1 and 2.
    let lines = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let last: serde_json::Value = serde_json::from_str(lines.lines().last().unwrap()).unwrap();
    for (key, expected) in [
        ("update/kl", &last["update"]["kl"]),
        ("update/clip_fraction", &last["update"]["clip_fraction"]),
        ("update/explained_variance", &last["update"]["explained_variance"]),
        ("update/learning_rate", &last["update"]["learning_rate"]),
        ("update/value_loss", &last["update"]["value_loss"]),
        ("update/estimation_loss", &last["update"]["estimation_loss"]),
        ("samples_per_s", &last["samples_per_s"]),
        ("collect_s", &last["collect_s"]),
        ("mean_terrain_level", &last["mean_terrain_level"]),
        ("lin_vel_x/1", &last["lin_vel_x"][1]),
        ("action_std", &last["action_std"]),
        ("gather/wait_s", &last["gather"]["wait_s"]),
    ] {
        let series = scalars[format!("nominal/{key}")].as_array().unwrap_or_else(|| panic!("no tag {key}: {scalars}"));
        assert_eq!(series.len(), 2, "{key}");
        let [step, value] = [&series[1][0], &series[1][1]];
        assert_eq!(step.as_i64(), Some(2), "{key}");
        let expected = expected.as_f64().unwrap();
        let value = value.as_f64().unwrap();
        assert!((value - expected).abs() <= 1e-6 * expected.abs().max(1.0), "{key}: {value} vs {expected}");
    }
    // Every reward term of the episodes that ended in the last iteration (the smoke run's seeds
    // end one there), as legged_gym's Episode/rew_* scalars.
    let terms = last["reward_terms"].as_object().unwrap();
    assert_eq!(terms.len(), 14, "{last}");
    for (term, expected) in terms {
        let key = format!("nominal/reward_terms/{term}");
        let series = scalars[&key].as_array().unwrap_or_else(|| panic!("no tag {key}: {scalars}"));
        let [step, value] = [&series.last().unwrap()[0], &series.last().unwrap()[1]];
        assert_eq!(step.as_i64(), Some(2), "{key}");
        let (value, expected) = (value.as_f64().unwrap(), expected.as_f64().unwrap());
        assert!((value - expected).abs() <= 1e-6 * expected.abs().max(1.0), "{key}: {value} vs {expected}");
    }
    let _ = std::fs::remove_dir_all(&run);
}
