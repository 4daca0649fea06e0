//! Replays: `thermoloco eval walk --record FILE` (the binary built with the `replay` feature, as
//! `make test-slow` builds it) writes a rerun recording, which rerun's own Python SDK
//! (`rerun-sdk`, in target/py-venv) reads back: every link of every recorded robot moves on the
//! `time` timeline for the whole walk, each link's shapes are there and recoloured as the motors
//! heat, and the ground and the scalar series are there.

use std::process::Command;

use thermoloco_tests::{binary, python};

const READ: &str = r#"
import json, sys
import pyarrow as pa
from rerun.experimental import RrdReader
entities = {}
for chunk in RrdReader(sys.argv[1]).stream():
    entry = entities.setdefault(chunk.entity_path, {"rows": 0, "static": False, "columns": [], "last_s": 0.0})
    entry["rows"] += chunk.num_rows
    entry["static"] = entry["static"] or chunk.is_static
    batch = chunk.to_record_batch()
    for name in batch.schema.names:
        if name not in entry["columns"]:
            entry["columns"].append(name)
    if "time" in batch.schema.names:
        times = batch.column(batch.schema.get_field_index("time")).cast(pa.int64()).to_pylist()
        entry["last_s"] = max([entry["last_s"]] + [value / 1e9 for value in times if value is not None])
print(json.dumps(entities))
"#;

#[test]
fn an_evaluation_replay_opens_in_rerun_with_every_link_moving_for_the_whole_walk() {
    let file = std::env::temp_dir().join(format!("thermoloco-replay-{}.rrd", std::process::id()));
    let out = std::env::temp_dir().join(format!("thermoloco-replay-{}", std::process::id()));
    let evaluated = Command::new(binary("thermoloco"))
        .args(["eval", "walk", "--policy", "default", "--robots", "3", "--record-robots", "2", "--record"])
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(evaluated.status.success(), "{}", String::from_utf8_lossy(&evaluated.stderr));
    assert!(out.join("replay.rrd").is_file(), "the results folder keeps the replay too");
    let read = Command::new(python()).args(["-c", READ]).arg(&file).output().unwrap();
    assert!(read.status.success(), "{}", String::from_utf8_lossy(&read.stderr));
    let entities: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();
    let entity = |path: &str| entities.get(path).unwrap_or_else(|| panic!("no {path} among {:?}", keys(&entities)));
    // The walking check is 20 s at a 50 Hz policy: 500 frames at 25 Hz.
    for robot in 0..2 {
        for link in ["trunk", "FL_hip", "FR_thigh", "RL_calf", "RR_calf"] {
            let moving = entity(&format!("/default/walk_0_5mps/robot_{robot}/{link}"));
            assert!(moving["rows"].as_u64().unwrap() >= 490, "{link}: {moving}");
            assert!((moving["last_s"].as_f64().unwrap() - 20.0).abs() < 0.1, "{link}: {moving}");
        }
        // The calf's capsule and foot sphere, coloured every frame by the knee motor's temperature.
        for shape in ["shape_0", "shape_1"] {
            let calf = entity(&format!("/default/walk_0_5mps/robot_{robot}/FL_calf/{shape}"));
            assert!(calf["static"].as_bool().unwrap(), "{calf}");
            assert!(calf["rows"].as_u64().unwrap() > 490, "{calf}");
        }
        let hottest = entity(&format!("/default/walk_0_5mps/robot_{robot}/hottest_motor_c"));
        assert!(hottest["rows"].as_u64().unwrap() >= 490, "{hottest}");
    }
    assert!(entities.get("/default/walk_0_5mps/robot_2/trunk").is_none(), "only the robots asked are recorded");
    let tiles =
        keys(&entities).into_iter().filter(|path| path.starts_with("/default/walk_0_5mps/terrain/tile_")).count();
    assert!(tiles >= 4, "the ground under the robots: {tiles} tiles");
    let _ = std::fs::remove_file(&file);
    let _ = std::fs::remove_dir_all(&out);
}

fn keys(value: &serde_json::Value) -> Vec<String> {
    value.as_object().map(|map| map.keys().cloned().collect()).unwrap_or_default()
}
