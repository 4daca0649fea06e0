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

/// A nominal policy's graph on the input `history`: the name of its means [N, 12] and, with the
/// estimator, of its velocity estimate [N, 3] and unit latent [N, 16].
fn nominal_graph(
    graph: &mut Graph,
    shape: &thermoloco_actor::PolicyShape,
    tensors: &NamedTensors,
) -> anyhow::Result<(String, Option<(String, String)>)> {
    let frame = graph.columns("history", 0, shape.frame_size, "frame");
    if !shape.estimator {
        return Ok((graph.mlp(tensors, "actor", &shape.actor_sizes(), &frame)?, None));
    }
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
    let actor_input = graph.node("Concat", &[&frame, &velocity, &unit], "actor_input", vec![int_attribute("axis", 1)]);
    let mean = graph.mlp(tensors, "actor", &shape.actor_sizes(), &actor_input)?;
    Ok((mean, Some((velocity, unit))))
}

/// The serialised model of `graph` with these inputs and outputs.
fn model_bytes(graph: Graph, inputs: Vec<ValueInfoProto>, outputs: Vec<ValueInfoProto>) -> Vec<u8> {
    let model = ModelProto {
        ir_version: Some(8),
        opset_import: vec![OperatorSetIdProto { domain: Some(String::new()), version: Some(OPSET) }],
        producer_name: Some("thermoloco".to_string()),
        producer_version: Some(env!("CARGO_PKG_VERSION").to_string()),
        graph: Some(GraphProto {
            name: Some("thermoloco_policy".to_string()),
            node: graph.nodes,
            initializer: graph.initializers,
            input: inputs,
            output: outputs,
            ..Default::default()
        }),
        ..Default::default()
    };
    model.encode_to_vec()
}

/// The ONNX model of a nominal or MTP policy of `shape` from its unprefixed acting `tensors`.
pub fn nominal_model(shape: &thermoloco_actor::PolicyShape, tensors: &NamedTensors) -> anyhow::Result<Vec<u8>> {
    if tensors.keys().any(|name| name.starts_with("residual")) {
        bail!("a residual policy exports with `residual_model`");
    }
    let mut graph = Graph::default();
    let (mean, estimates) = nominal_graph(&mut graph, shape, tensors)?;
    graph.node("Identity", &[&mean], "actions", vec![]);
    let mut outputs = vec![value_info("actions", NUM_JOINTS)];
    if estimates.is_some() {
        outputs.push(value_info("velocity_estimate", ESTIMATE_SIZE));
    }
    Ok(model_bytes(graph, vec![value_info("history", shape.history_size)], outputs))
}

/// The sizes and clip of a residual policy's graph.
pub struct ResidualShape {
    /// The frozen nominal's shape (it has the HIM encoder).
    pub frozen: thermoloco_actor::PolicyShape,
    /// Residual MLP layer sizes, eq. 5's observation (73) to 12.
    pub residual_sizes: Vec<usize>,
    /// Offset of the latent block in eq. 5's observation (45).
    pub latent_offset: usize,
    /// Each action's clip before the two are added (`control.clip_actions`).
    pub clip_actions: f32,
}

/// The deployable residual policy as one ONNX graph: the frozen nominal on `history` and the
/// residual on `residual_observation` [N, 73] whose latent block the graph fills with the frozen
/// encoder's latent (the input's values there are ignored). Outputs: `actions` = clip(nominal) +
/// clip(residual) (the joint target is `default_joint_angles + action_scale * actions`, as the envs
/// apply them), `nominal_actions`, `residual_actions` (raw) and `velocity_estimate`. `tensors`:
/// the frozen nominal's acting tensors and the residual's, unprefixed.
pub fn residual_model(shape: &ResidualShape, tensors: &NamedTensors) -> anyhow::Result<Vec<u8>> {
    let mut graph = Graph::default();
    let (nominal, estimates) = nominal_graph(&mut graph, &shape.frozen, tensors)?;
    let Some((_, latent)) = estimates else { bail!("a residual's frozen nominal has the HIM encoder") };
    let observation_size = shape.residual_sizes[0];
    let (offset, end) = (shape.latent_offset, shape.latent_offset + LATENT_SIZE);
    let before = graph.columns("residual_observation", 0, offset, "observation_before_latent");
    let after = graph.columns("residual_observation", end, observation_size, "observation_after_latent");
    let input = graph.node("Concat", &[&before, &latent, &after], "residual_input", vec![int_attribute("axis", 1)]);
    let residual = graph.mlp(tensors, "residual", &shape.residual_sizes, &input)?;
    let low = graph.floats("clip_low", &[], &[-shape.clip_actions]);
    let high = graph.floats("clip_high", &[], &[shape.clip_actions]);
    let nominal_clipped = graph.node("Clip", &[&nominal, &low, &high], "nominal_clipped", vec![]);
    let residual_clipped = graph.node("Clip", &[&residual, &low, &high], "residual_clipped", vec![]);
    graph.node("Add", &[&nominal_clipped, &residual_clipped], "actions", vec![]);
    graph.node("Identity", &[&nominal], "nominal_actions", vec![]);
    graph.node("Identity", &[&residual], "residual_actions", vec![]);
    let inputs =
        vec![value_info("history", shape.frozen.history_size), value_info("residual_observation", observation_size)];
    let outputs = ["actions", "nominal_actions", "residual_actions"]
        .into_iter()
        .map(|name| value_info(name, NUM_JOINTS))
        .chain(std::iter::once(value_info("velocity_estimate", ESTIMATE_SIZE)))
        .collect();
    Ok(model_bytes(graph, inputs, outputs))
}

/// What a deploy script needs beside the model (`policy.json`).
pub fn metadata(trained: &thermoloco_core::TrainConfig, shape: &thermoloco_actor::PolicyShape) -> serde_json::Value {
    let robot = thermoloco_envs::RobotDescription::a1();
    let layout = trained.env.layout();
    let blocks = block_offsets(&layout.frame);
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
        "thermal": crate::export_thermal::params_of(trained),
    })
}

/// Writes `policy.onnx` and `policy.json` of the checkpoint `source` (any stage) into `out`.
pub fn export(source: &thermoloco_core::checkpoint::Checkpoint, out: &std::path::Path) -> anyhow::Result<()> {
    use thermoloco_actor::acting::{acting_tensors, with_prefix, FROZEN_PREFIX, NET_PREFIX};
    let trained = &source.meta.config;
    let layout = trained.env.layout();
    let residual = trained.env.stage == thermoloco_envs::Stage::Residual;
    let shape =
        thermoloco_core::trained::policy_shape(trained, &layout, residual || layout.actor_block("v_hat").is_some());
    let model = if residual {
        // The frozen nominal's acting tensors and the residual's, in one unprefixed map.
        let mut tensors: NamedTensors = with_prefix(&source.tensors, FROZEN_PREFIX)
            .into_iter()
            .filter(|(name, _)| thermoloco_actor::acting::is_acting_variable(name))
            .collect();
        tensors.extend(
            with_prefix(&source.tensors, NET_PREFIX).into_iter().filter(|(name, _)| name.starts_with("residual")),
        );
        let (latent_offset, _) = layout.actor_block("latent").context("the residual layout has a latent block")?;
        let mut residual_sizes = vec![layout.actor_size];
        residual_sizes.extend(&trained.residual.actor_hidden);
        residual_sizes.push(NUM_JOINTS);
        let residual_shape = ResidualShape {
            frozen: shape.clone(),
            residual_sizes,
            latent_offset,
            clip_actions: trained.env.control.clip_actions,
        };
        residual_model(&residual_shape, &tensors)?
    } else {
        nominal_model(&shape, &acting_tensors(&source.tensors))?
    };
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::write(out.join("policy.onnx"), model).context("cannot write policy.onnx")?;
    write_metadata(source, out, "ONNX")
}

/// Writes `policy.json` of `source` into `out`, naming the model's `format` (any stage): the
/// deploy metadata, a residual's second input and outputs, the checkpoint's provenance.
pub fn write_metadata(
    source: &thermoloco_core::checkpoint::Checkpoint,
    out: &std::path::Path,
    format: &str,
) -> anyhow::Result<()> {
    let trained = &source.meta.config;
    let layout = trained.env.layout();
    let residual = trained.env.stage == thermoloco_envs::Stage::Residual;
    let shape =
        thermoloco_core::trained::policy_shape(trained, &layout, residual || layout.actor_block("v_hat").is_some());
    let mut meta = metadata(trained, &shape);
    meta["model"] = format.into();
    if residual {
        meta["inputs"]["residual_observation"] = residual_input(&layout);
        meta["outputs"]["actions"]["meaning"] =
            "clip(nominal) + clip(residual); joint target = default_joint_angles + action_scale * actions".into();
        meta["outputs"]["nominal_actions"] =
            serde_json::json!({"shape": ["N", NUM_JOINTS], "meaning": "the frozen nominal's raw means"});
        meta["outputs"]["residual_actions"] = serde_json::json!({"shape": ["N", NUM_JOINTS], "meaning": "the residual's raw means (eq. 5's last_residual_action next step)"});
    }
    if format.starts_with("TorchScript") {
        // A TorchScript method returns one value: the actions.
        meta["outputs"] = serde_json::json!({"actions": meta["outputs"]["actions"].clone()});
    }
    meta["iteration"] = source.meta.iteration.into();
    meta["samples"] = source.meta.samples.into();
    meta["weights_sha256"] = source.meta.weights_sha256.clone().into();
    std::fs::write(out.join("policy.json"), serde_json::to_vec_pretty(&meta)?).context("cannot write policy.json")?;
    Ok(())
}

/// Offset and size of each block of `blocks`, as the metadata lists them.
fn block_offsets(blocks: &[thermoloco_envs::layout::Block]) -> Vec<serde_json::Value> {
    blocks
        .iter()
        .scan(0usize, |offset, block| {
            let entry = serde_json::json!({"name": block.name, "offset": *offset, "size": block.size});
            *offset += block.size;
            Some(entry)
        })
        .collect()
}

/// The metadata of a residual policy's second input (eq. 5's observation).
fn residual_input(layout: &thermoloco_envs::ObservationLayout) -> serde_json::Value {
    serde_json::json!({"shape": ["N", layout.actor_size], "blocks": block_offsets(&layout.actor),
        "latent": "filled by the graph from the frozen encoder (the input's values there are ignored)",
        "temperatures": "motor temperatures, C, as (T - temperature_offset) / temperature_scale"})
}

/// Inputs and the pure-Rust forward pass's actions for them, the check an exported model must
/// reproduce (`check.json`: `{"history": [[...]], "actions": [[...]]}`, and `residual_observation`
/// for a residual policy, whose `actions` are clip(nominal) + clip(residual)): `count` seeded random
/// ones, then `count` recorded from the policy walking on flat ground in the envs it was trained
/// with (noise off), one every 10 steps.
pub fn check_examples(
    source: &thermoloco_core::checkpoint::Checkpoint,
    count: usize,
) -> anyhow::Result<serde_json::Value> {
    use rand::{Rng, SeedableRng};
    let (policy, _) = thermoloco_core::trained_of(source)?;
    let trained = &source.meta.config;
    let layout = trained.env.layout();
    let (history, residual) = (layout.history_size, trained.env.stage == thermoloco_envs::Stage::Residual);
    let width = if residual { layout.actor_size } else { 0 };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut histories: Vec<f32> = (0..count * history).map(|_| rng.random_range(-1.5f32..1.5)).collect();
    let mut observations: Vec<f32> = (0..count * width).map(|_| rng.random_range(-1.5f32..1.5)).collect();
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
            observations.extend_from_slice(&buffers.residual);
        }
        match &acted.nominal {
            Some(nominal) => envs.step(nominal, Some(&acted.mean))?,
            None => envs.step(&acted.mean, None)?,
        };
    }
    let count = histories.len() / history;
    let acted = policy.act(&histories, &observations, count);
    let clip = trained.env.control.clip_actions;
    let actions: Vec<f32> = match &acted.nominal {
        Some(nominal) => {
            nominal.iter().zip(&acted.mean).map(|(a, b)| a.clamp(-clip, clip) + b.clamp(-clip, clip)).collect()
        }
        None => acted.mean.clone(),
    };
    let rows = |values: &[f32], width: usize| -> Vec<Vec<f32>> { values.chunks(width).map(<[f32]>::to_vec).collect() };
    let mut check = BTreeMap::new();
    check.insert("history", rows(&histories, history));
    check.insert("actions", rows(&actions, NUM_JOINTS));
    if residual {
        check.insert("residual_observation", rows(&observations, width));
    }
    let mut check = serde_json::to_value(check)?;
    check["thermal"] = crate::export_thermal::reference_run(&crate::export_thermal::params_of(trained));
    Ok(check)
}
