//! `thermoloco bench ingest`: how fast the learner takes in rollouts over loopback gRPC from N
//! synthetic actors (pre-made valid chunks, no physics): samples/s and MB/s of decode, checks,
//! gathering and assembly, the learner's side of every iteration.

use std::sync::Arc;
use std::time::{Duration, Instant};

use prost::Message;
use serde::Serialize;
use thermoloco_actor::client;
use thermoloco_actor::wire::{self, ChunkHeader};
use thermoloco_actor::Rollout;
use thermoloco_envs::layout::NUM_JOINTS;
use thermoloco_proto::v1::{RegisterRequest, RolloutChunk};

use crate::{assemble, server, Hub, HubSlot, Published};
use crate::{RemoteError, Result};
use thermoloco_core::TrainConfig;

/// What the ingestion benchmark measured.
#[derive(Debug, Clone, Serialize)]
pub struct IngestReport {
    /// Synthetic actors.
    pub actors: usize,
    /// Envs per actor.
    pub envs_per_actor: usize,
    /// Rollouts (policy versions) timed.
    pub rounds: usize,
    /// Samples per second the learner took in.
    pub samples_per_s: f64,
    /// Megabytes (1e6) of messages per second.
    pub megabytes_per_s: f64,
    /// Bytes on the wire per sample.
    pub bytes_per_sample: f64,
}

/// A rollout of `envs` envs with finite made-up values in every buffer.
fn synthetic_rollout(config: &TrainConfig, envs: usize) -> Rollout {
    let layout = config.env.layout();
    let steps = config.ppo.steps_per_env;
    let count = steps * envs;
    let values = |size: usize| (0..size).map(|index| ((index % 97) as f32 - 48.0) * 0.01).collect::<Vec<f32>>();
    Rollout {
        steps,
        envs,
        histories: values(count * layout.history_size),
        critic: values(count * layout.critic_size),
        next_critic: values(count * layout.critic_size),
        actions: values(count * NUM_JOINTS),
        means: values(count * NUM_JOINTS),
        log_probs: values(count),
        rewards: values(count),
        dones: vec![0; count],
        time_outs: vec![0; count],
        last_critic: values(envs * layout.critic_size),
        std: vec![1.0; NUM_JOINTS],
        reports: Vec::new(),
    }
}

/// Runs `rounds` rollouts of `actors` actors with `envs_per_actor` envs each through a real server.
pub fn run(config: &TrainConfig, actors: usize, envs_per_actor: usize, rounds: usize) -> Result<IngestReport> {
    let transport = |error: &dyn std::fmt::Display| RemoteError::Transport(error.to_string());
    let mut config = config.clone();
    config.env.num_envs = actors * envs_per_actor;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|error| transport(&error))?;
    let hub = Hub::for_stage(&config);
    let slot = Arc::new(HubSlot::default());
    slot.install(hub.clone());
    let listener = runtime.block_on(tokio::net::TcpListener::bind("127.0.0.1:0")).map_err(|error| transport(&error))?;
    let url = format!("http://{}", listener.local_addr().map_err(|error| transport(&error))?);
    let limit = config.remote.max_message_bytes;
    runtime.spawn(server::serve(listener, slot, "bench".to_string(), limit, std::future::pending()));
    let layout = config.env.layout();
    let rollout = synthetic_rollout(&config, envs_per_actor);
    let mut senders = Vec::new();
    let mut bytes_per_round = 0;
    for index in 0..actors {
        let mut client =
            runtime.block_on(client::connect(&url, "bench", 64 << 20)).map_err(|error| transport(&error))?;
        let request = RegisterRequest {
            actor_name: format!("synthetic-{index}"),
            build_version: env!("CARGO_PKG_VERSION").into(),
            num_envs: envs_per_actor as u32,
        };
        let reply = runtime.block_on(client.register(request)).map_err(|error| transport(&error))?.into_inner();
        let header =
            ChunkHeader { session: reply.session, policy_version: 0, send_histories: true, env_ids: reply.env_ids };
        let chunks: Vec<RolloutChunk> = wire::encode(&rollout, &layout, &header, limit);
        bytes_per_round += chunks.iter().map(|chunk| chunk.encoded_len()).sum::<usize>();
        senders.push((client, chunks));
    }
    // Every round: publish a version, every actor sends its rollout under that version, the learner gathers and assembles.
    let started = Instant::now();
    for round in 0..rounds {
        hub.publish(Published { version: round as u64, std: vec![1.0; NUM_JOINTS], ..Published::default() });
        for (client, chunks) in &senders {
            let mut client = client.clone();
            let chunks: Vec<RolloutChunk> =
                chunks.iter().cloned().map(|chunk| RolloutChunk { policy_version: round as u64, ..chunk }).collect();
            runtime.spawn(async move { client.rollouts(tokio_stream::iter(chunks)).await });
        }
        let gathered = hub.gather();
        if gathered.parts.len() != actors {
            return Err(RemoteError::Transport(format!("only {} of {actors} rollouts arrived", gathered.parts.len())));
        }
        let _rollout = hub.with_continuations(|continuations| {
            assemble::assemble(&gathered.parts, &layout, &[1.0; NUM_JOINTS], continuations)
        });
    }
    let elapsed = started.elapsed().as_secs_f64();
    runtime.shutdown_timeout(Duration::from_secs(1));
    let samples = (rounds * actors * envs_per_actor * config.ppo.steps_per_env) as f64;
    Ok(IngestReport {
        actors,
        envs_per_actor,
        rounds,
        samples_per_s: samples / elapsed,
        megabytes_per_s: (bytes_per_round * rounds) as f64 / elapsed / 1e6,
        bytes_per_sample: bytes_per_round as f64 / (actors * envs_per_actor * config.ppo.steps_per_env) as f64,
    })
}
