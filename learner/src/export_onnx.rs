//! `thermoloco export --format onnx`: a nominal or MTP policy (HIM encoder + actor) as an ONNX
//! graph, written with prost from the official `onnx.proto` (no Rust crate exports ONNX), with the
//! metadata a deploy script needs beside it.
//!
//! Graph (opset 17): input `history` [N, H] (the newest frame first); the actor's frame is its
//! first F values; the encoder MLP gives v_hat [N, 3] and z [N, 16], z is divided by
//! max(||z||, 1e-12); the actor MLP on [frame, v_hat, z/||z||] gives `actions` [N, 12], the raw
//! policy means (joint targets are `default_joint_angles + action_scale * actions`, from the
//! metadata); `velocity_estimate` [N, 3] is v_hat. Hidden layers are Gemm + Elu(1), as the
//! pure-Rust forward pass (`thermoloco_actor::mlp`).

use std::collections::BTreeMap;

use anyhow::{bail, Context};
use prost::Message;
use thermoloco_actor::NamedTensors;
use thermoloco_envs::layout::{ESTIMATE_SIZE, LATENT_SIZE, NUM_JOINTS};
use thermoloco_proto::onnx::{
    attribute_proto::AttributeType, tensor_proto::DataType, tensor_shape_proto, type_proto, AttributeProto, GraphProto,
    ModelProto, NodeProto, OperatorSetIdProto, TensorProto, TensorShapeProto, TypeProto, ValueInfoProto,
};

/// The opset the graph is written for.
pub const OPSET: i64 = 17;

/// A graph under construction.
#[derive(Default)]
struct Graph {
    nodes: Vec<NodeProto>,
    initializers: Vec<TensorProto>,
}

impl Graph {
    fn node(&mut self, op: &str, inputs: &[&str], output: &str, attributes: Vec<AttributeProto>) -> String {
        self.nodes.push(NodeProto {
            input: inputs.iter().map(|name| name.to_string()).collect(),
            output: vec![output.to_string()],
            name: Some(format!("{op}_{}", self.nodes.len())),
            op_type: Some(op.to_string()),
            attribute: attributes,
            ..Default::default()
        });
        output.to_string()
    }

    fn floats(&mut self, name: &str, dims: &[usize], values: &[f32]) -> String {
        debug_assert_eq!(dims.iter().product::<usize>(), values.len());
        self.initializers.push(TensorProto {
            name: Some(name.to_string()),
            dims: dims.iter().map(|dim| *dim as i64).collect(),
            data_type: Some(DataType::Float as i32),
            float_data: values.to_vec(),
            ..Default::default()
        });
        name.to_string()
    }

    fn ints(&mut self, name: &str, values: &[i64]) -> String {
        self.initializers.push(TensorProto {
            name: Some(name.to_string()),
            dims: vec![values.len() as i64],
            data_type: Some(DataType::Int64 as i32),
            int64_data: values.to_vec(),
            ..Default::default()
        });
        name.to_string()
    }

    /// Columns [start, end) of `input` [N, C].
    fn columns(&mut self, input: &str, start: usize, end: usize, output: &str) -> String {
        let starts = self.ints(&format!("{output}_starts"), &[start as i64]);
        let ends = self.ints(&format!("{output}_ends"), &[end as i64]);
        let axes = self.ints(&format!("{output}_axes"), &[1]);
        self.node("Slice", &[input, &starts, &ends, &axes], output, vec![])
    }

    /// The MLP `prefix` (`prefix.{i}.weight` [out, in], `prefix.{i}.bias` [out]) of `sizes` on `input`.
    fn mlp(&mut self, tensors: &NamedTensors, prefix: &str, sizes: &[usize], input: &str) -> anyhow::Result<String> {
        let mut current = input.to_string();
        let layers = sizes.len() - 1;
        for (index, pair) in sizes.windows(2).enumerate() {
            let (inputs, outputs) = (pair[0], pair[1]);
            let weight_name = format!("{prefix}.{index}.weight");
            let bias_name = format!("{prefix}.{index}.bias");
            let weight = thermoloco_actor::mlp::fetch(tensors, &weight_name, &[outputs, inputs])?;
            let bias = thermoloco_actor::mlp::fetch(tensors, &bias_name, &[outputs])?;
            let weight = self.floats(&weight_name, &[outputs, inputs], &weight);
            let bias = self.floats(&bias_name, &[outputs], &bias);
            let linear = format!("{prefix}_{index}_linear");
            self.node("Gemm", &[&current, &weight, &bias], &linear, vec![int_attribute("transB", 1)]);
            current = if index + 1 < layers {
                self.node("Elu", &[&linear], &format!("{prefix}_{index}_elu"), vec![float_attribute("alpha", 1.0)])
            } else {
                linear
            };
        }
        Ok(current)
    }
}

fn int_attribute(name: &str, value: i64) -> AttributeProto {
    AttributeProto {
        name: Some(name.to_string()),
        r#type: Some(AttributeType::Int as i32),
        i: Some(value),
        ..Default::default()
    }
}

fn ints_attribute(name: &str, values: &[i64]) -> AttributeProto {
    AttributeProto {
        name: Some(name.to_string()),
        r#type: Some(AttributeType::Ints as i32),
        ints: values.to_vec(),
        ..Default::default()
    }
}

fn float_attribute(name: &str, value: f32) -> AttributeProto {
    AttributeProto {
        name: Some(name.to_string()),
        r#type: Some(AttributeType::Float as i32),
        f: Some(value),
        ..Default::default()
    }
}

/// A float tensor input or output of shape [batch, width] (the batch named `N`).
fn value_info(name: &str, width: usize) -> ValueInfoProto {
    let dimension = |value| tensor_shape_proto::Dimension { value: Some(value), ..Default::default() };
    ValueInfoProto {
        name: Some(name.to_string()),
        r#type: Some(TypeProto {
            value: Some(type_proto::Value::TensorType(type_proto::Tensor {
                elem_type: Some(DataType::Float as i32),
                shape: Some(TensorShapeProto {
                    dim: vec![
                        dimension(tensor_shape_proto::dimension::Value::DimParam("N".to_string())),
                        dimension(tensor_shape_proto::dimension::Value::DimValue(width as i64)),
                    ],
                }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The ONNX model of a nominal or MTP policy of `shape` from its unprefixed acting `tensors`.
pub fn nominal_model(shape: &thermoloco_actor::PolicyShape, tensors: &NamedTensors) -> anyhow::Result<Vec<u8>> {
    if tensors.keys().any(|name| name.starts_with("residual")) {
        bail!("only nominal and MTP policies export to ONNX yet (a residual policy does not)");
    }
    let mut graph = Graph::default();
    let frame = graph.columns("history", 0, shape.frame_size, "frame");
    let mut outputs = vec![value_info("actions", NUM_JOINTS)];
    let actor_input = if shape.estimator {
        let raw = graph.mlp(tensors, "encoder", &shape.encoder_sizes(), "history")?;
        let velocity = graph.columns(&raw, 0, ESTIMATE_SIZE, "velocity_estimate");
        let latent = graph.columns(&raw, ESTIMATE_SIZE, ESTIMATE_SIZE + LATENT_SIZE, "latent_raw");
        let norm = graph.node(
            "ReduceL2",
            &[&latent],
            "latent_norm",
            vec![ints_attribute("axes", &[1]), int_attribute("keepdims", 1)],
        );
        let epsilon = graph.floats("epsilon", &[1], &[1e-12]);
        let floor = graph.node("Max", &[&norm, &epsilon], "latent_norm_floor", vec![]);
        let unit = graph.node("Div", &[&latent, &floor], "latent", vec![]);
        outputs.push(value_info("velocity_estimate", ESTIMATE_SIZE));
        graph.node("Concat", &[&frame, &velocity, &unit], "actor_input", vec![int_attribute("axis", 1)])
    } else {
        frame
    };
    let mean = graph.mlp(tensors, "actor", &shape.actor_sizes(), &actor_input)?;
    graph.node("Identity", &[&mean], "actions", vec![]);
    let model = ModelProto {
        ir_version: Some(8),
        opset_import: vec![OperatorSetIdProto { domain: Some(String::new()), version: Some(OPSET) }],
        producer_name: Some("thermoloco".to_string()),
        producer_version: Some(env!("CARGO_PKG_VERSION").to_string()),
        graph: Some(GraphProto {
            name: Some("thermoloco_policy".to_string()),
            node: graph.nodes,
            initializer: graph.initializers,
            input: vec![value_info("history", shape.history_size)],
            output: outputs,
            ..Default::default()
        }),
        ..Default::default()
    };
    Ok(model.encode_to_vec())
}

/// What a deploy script needs beside the model (`policy.json`).
pub fn metadata(trained: &thermoloco_core::TrainConfig, shape: &thermoloco_actor::PolicyShape) -> serde_json::Value {
    let robot = thermoloco_envs::RobotDescription::a1();
    let layout = trained.env.layout();
    let blocks: Vec<serde_json::Value> = layout
        .frame
        .iter()
        .scan(0usize, |offset, block| {
            let entry = serde_json::json!({"name": block.name, "offset": *offset, "size": block.size});
            *offset += block.size;
            Some(entry)
        })
        .collect();
    let observations = &trained.env.observations;
    serde_json::json!({
        "format": "thermoloco-policy-1",
        "stage": trained.env.stage,
        "inputs": {"history": {"shape": ["N", shape.history_size], "frames": shape.history_size / shape.frame_size,
            "order": "newest frame first", "frame_size": shape.frame_size, "frame": blocks}},
        "outputs": {"actions": {"shape": ["N", NUM_JOINTS], "meaning": "raw policy means; joint target = default_joint_angles + action_scale * actions"},
            "velocity_estimate": {"shape": ["N", ESTIMATE_SIZE], "meaning": "the HIM encoder's base velocity estimate, m/s (when the policy has the encoder)"}},
        "joint_names": robot.links.iter().map(|link| link.joint.name.clone()).collect::<Vec<_>>(),
        "default_joint_angles": robot.default_joint_positions(),
        "torque_limits": robot.links.iter().map(|link| link.joint.torque_limit).collect::<Vec<_>>(),
        "kp": trained.env.control.kp,
        "kd": trained.env.control.kd,
        "action_scale": trained.env.control.action_scale,
        "clip_actions": trained.env.control.clip_actions,
        "physics_dt": trained.env.sim.dt,
        "decimation": trained.env.sim.decimation,
        "observation_scales": {"lin_vel": observations.lin_vel_scale, "ang_vel": observations.ang_vel_scale,
            "dof_pos": 1.0, "dof_vel": observations.dof_vel_scale,
            "commands": thermoloco_envs::observations::command_scales(observations),
            "temperature_offset": observations.temperature_offset, "temperature_scale": observations.temperature_scale},
        "observation_clip": observations.clip,
        "trained_with_joint_losses": trained.env.sim.joint_losses,
    })
}

/// Writes `policy.onnx` and `policy.json` of the checkpoint `source` into `out`.
pub fn export(source: &thermoloco_core::checkpoint::Checkpoint, out: &std::path::Path) -> anyhow::Result<()> {
    let trained = &source.meta.config;
    let layout = trained.env.layout();
    let shape = thermoloco_core::trained::policy_shape(trained, &layout, layout.actor_block("v_hat").is_some());
    let tensors = thermoloco_actor::acting::with_prefix(&source.tensors, thermoloco_actor::acting::NET_PREFIX);
    let model = nominal_model(&shape, &tensors)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::write(out.join("policy.onnx"), model).context("cannot write policy.onnx")?;
    let mut meta = metadata(trained, &shape);
    meta["iteration"] = source.meta.iteration.into();
    meta["samples"] = source.meta.samples.into();
    meta["weights_sha256"] = source.meta.weights_sha256.clone().into();
    std::fs::write(out.join("policy.json"), serde_json::to_vec_pretty(&meta)?).context("cannot write policy.json")?;
    Ok(())
}

/// Histories and the pure-Rust forward pass's actions for them, the check an exported model must
/// reproduce (`check.json`: `{"history": [[...]], "actions": [[...]]}`): `count` seeded random
/// ones, then `count` recorded from the policy walking on flat ground in the envs it was trained
/// with (noise off), one every 10 steps.
pub fn check_examples(
    source: &thermoloco_core::checkpoint::Checkpoint,
    count: usize,
) -> anyhow::Result<serde_json::Value> {
    use rand::{Rng, SeedableRng};
    let (policy, _) = thermoloco_core::trained_of(source)?;
    let trained = &source.meta.config;
    let history = trained.env.layout().history_size;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut histories: Vec<f32> = (0..count * history).map(|_| rng.random_range(-1.5f32..1.5)).collect();
    let mut env = thermoloco_envs::EnvConfig {
        num_envs: 1,
        terrain: thermoloco_envs::terrain::TerrainConfig::flat(),
        randomization: thermoloco_envs::config::RandomizationConfig::none(),
        ..trained.env.clone()
    };
    env.observations.noise = false;
    env.commands.lin_vel_x = [0.5, 0.5];
    let mut envs = thermoloco_envs::VecEnv::new(env, 1)?;
    for step in 1..=count * 10 {
        let buffers = envs.buffers();
        let acted = policy.act(&buffers.histories, &buffers.residual, 1);
        if step % 10 == 0 {
            histories.extend_from_slice(&buffers.histories);
        }
        envs.step(&acted.mean, None)?;
    }
    let count = histories.len() / history;
    let acted = policy.act(&histories, &[], count);
    let rows = |values: &[f32], width: usize| -> Vec<Vec<f32>> { values.chunks(width).map(<[f32]>::to_vec).collect() };
    let mut check = BTreeMap::new();
    check.insert("history", rows(&histories, history));
    check.insert("actions", rows(&acted.mean, NUM_JOINTS));
    Ok(serde_json::to_value(check)?)
}
