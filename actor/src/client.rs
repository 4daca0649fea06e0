//! The actor process's loop: register with the learner, follow its policy stream, collect each
//! rollout with the pure-Rust policy on a blocking thread, stream it back in chunks; heartbeats on
//! the side. A lost learner is retried with exponential backoff and a fresh registration; a
//! shutdown request lets the rollout in progress finish and be sent first (drain).

use std::time::Duration;

use thermoloco_envs::{EnvConfig, ObservationLayout, Stage, VecEnv};
use thermoloco_proto::v1::learner_client::LearnerClient;
use thermoloco_proto::v1::{
    HeartbeatRequest, PolicyRequest, PolicyUpdate, RegisterReply, RegisterRequest, RolloutAck, RolloutChunk,
};
use thermoloco_proto::{decode_any_f32, transport, v1::Tensor as WireTensor};
use tokio::sync::watch;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

use crate::acting::ActingPolicy;
use crate::error::{ActorError, Result};
use crate::mlp::{NamedTensors, Tensor};
use crate::policy::{NominalPolicy, PolicyShape};
use crate::rollout::{Rollout, RolloutWorker};
use crate::wire::{self, ChunkHeader};

/// How an actor finds and talks to its learner.
#[derive(Debug, Clone)]
pub struct ActorOptions {
    /// Learner URL, e.g. `http://127.0.0.1:50051`.
    pub learner_url: String,
    /// Shared-secret bearer token.
    pub token: String,
    /// Name in the learner's logs.
    pub name: String,
    /// Envs to offer.
    pub num_envs: usize,
    /// Threads stepping the envs.
    pub threads: usize,
    /// Longest wait between reconnection attempts.
    pub max_backoff: Duration,
    /// TLS to the learner (an `https://` URL); `None` for plain HTTP/2.
    pub tls: Option<ClientTls>,
}

pub use thermoloco_proto::transport::{Bearer, ClientTls};

/// Chunks an actor encodes ahead of the network before its stepping waits (backpressure).
const CHUNKS_IN_FLIGHT: usize = 8;

type Client = LearnerClient<InterceptedService<Channel, Bearer>>;

/// Why a session ended.
enum SessionEnd {
    /// Shutdown was requested and the rollout in progress was sent.
    Shutdown,
    /// The learner went away or forgot the session; register again.
    Lost(String),
}

/// A plain HTTP/2 client for `url` that sends `token`; message limits of `max_bytes`.
pub async fn connect(url: &str, token: &str, max_bytes: usize) -> Result<Client> {
    connect_with_tls(url, token, None, max_bytes).await
}

/// A client for `url` that sends `token`, over TLS when `tls` is given; message limits of `max_bytes`.
pub async fn connect_with_tls(url: &str, token: &str, tls: Option<&ClientTls>, max_bytes: usize) -> Result<Client> {
    let channel = transport::connect_channel(url, tls).await.map_err(ActorError::Transport)?;
    let bearer = Bearer::new(token).map_err(ActorError::Transport)?;
    Ok(LearnerClient::with_interceptor(channel, bearer)
        .max_decoding_message_size(max_bytes)
        .max_encoding_message_size(max_bytes))
}

/// Runs the actor until `shutdown` turns true; reconnects and re-registers by itself.
pub async fn run(options: ActorOptions, mut shutdown: watch::Receiver<bool>) -> Result<()> {
    let mut backoff = Duration::from_millis(100);
    loop {
        if *shutdown.borrow() {
            return Ok(());
        }
        match session(&options, &mut shutdown, &mut backoff).await {
            Ok(SessionEnd::Shutdown) => return Ok(()),
            Ok(SessionEnd::Lost(reason)) => tracing::warn!(%reason, "lost the learner; registering again"),
            Err(error) => tracing::warn!(%error, backoff_ms = backoff.as_millis() as u64, "learner unavailable"),
        }
        tokio::select! {
            _ = tokio::time::sleep(backoff) => {}
            _ = shutdown.changed() => {}
        }
        backoff = (backoff * 2).min(options.max_backoff);
    }
}

fn named_tensors(tensors: &[WireTensor]) -> Result<NamedTensors> {
    let mut named = NamedTensors::new();
    for tensor in tensors {
        let (shape, values) = decode_any_f32(tensor)?;
        named.insert(tensor.name.clone(), Tensor { shape, values });
    }
    Ok(named)
}

fn sizes(values: &[u32]) -> Vec<usize> {
    values.iter().map(|value| *value as usize).collect()
}

fn build_policy(
    reply: &RegisterReply,
    layout: &ObservationLayout,
    update: &PolicyUpdate,
    frozen: &mut Option<NominalPolicy>,
) -> Result<ActingPolicy> {
    let shape = |estimator: bool| PolicyShape {
        frame_size: layout.frame_size,
        history_size: layout.history_size,
        encoder_hidden: sizes(&reply.encoder_hidden),
        actor_hidden: sizes(&reply.actor_hidden),
        estimator,
    };
    let tensors = named_tensors(&update.tensors)?;
    if layout.stage == Stage::Residual && !update.frozen.is_empty() {
        // The frozen nominal of stage 2 always has the HIM encoder (eq. 5 needs its latent).
        *frozen = Some(NominalPolicy::from_tensors(shape(true), &named_tensors(&update.frozen)?)?);
    }
    if layout.stage == Stage::Residual && frozen.is_none() {
        return Err(ActorError::BadReply {
            field: "frozen",
            reason: "the residual stage's first update carries no frozen nominal".into(),
        });
    }
    let estimator = layout.actor_block("v_hat").is_some();
    ActingPolicy::build(shape(estimator), layout, &sizes(&reply.residual_hidden), &tensors, frozen.clone())
}

fn apply_curriculum(envs: &mut VecEnv, update: &PolicyUpdate) -> Result<()> {
    let levels: Vec<usize> = update.terrain_levels.iter().map(|level| *level as usize).collect();
    if levels.len() != envs.num_envs() {
        return Err(ActorError::BadReply {
            field: "terrain_levels",
            reason: format!("{} levels for {} envs", levels.len(), envs.num_envs()),
        });
    }
    envs.set_terrain_levels(&levels)?;
    let commands = update.commands.unwrap_or_default();
    envs.set_command_ranges(
        [commands.lin_vel_x_low, commands.lin_vel_x_high],
        [commands.lin_vel_y_low, commands.lin_vel_y_high],
        [commands.ang_vel_yaw_low, commands.ang_vel_yaw_high],
    )?;
    Ok(())
}

async fn session(
    options: &ActorOptions,
    shutdown: &mut watch::Receiver<bool>,
    backoff: &mut Duration,
) -> Result<SessionEnd> {
    let limit = 64 * 1024 * 1024;
    let mut client = connect_with_tls(&options.learner_url, &options.token, options.tls.as_ref(), limit).await?;
    let request = RegisterRequest {
        actor_name: options.name.clone(),
        build_version: env!("CARGO_PKG_VERSION").to_string(),
        num_envs: options.num_envs as u32,
    };
    let reply = client.register(request).await?.into_inner();
    *backoff = Duration::from_millis(100);
    let env_config: EnvConfig = serde_json::from_str(&reply.env_config_json)
        .map_err(|error| ActorError::BadReply { field: "env_config_json", reason: error.to_string() })?;
    let layout = env_config.layout();
    let threads = options.threads;
    let envs = tokio::task::spawn_blocking(move || VecEnv::new(env_config, threads))
        .await
        .map_err(|error| ActorError::Transport(error.to_string()))??;
    let mut worker = Some(RolloutWorker::new(envs, reply.seed));
    tracing::info!(session = reply.session, envs = reply.env_ids.len(), stage = %reply.stage, "registered");
    let (lost_sender, mut lost) = watch::channel(None::<String>);
    let heartbeat = tokio::spawn(heartbeats(client.clone(), reply.session, reply.heartbeat_interval_ms, lost_sender));
    let end = follow_policies(&mut client, &reply, &layout, &mut worker, shutdown, &mut lost).await;
    heartbeat.abort();
    end
}

async fn heartbeats(mut client: Client, session: u64, interval_ms: u32, lost: watch::Sender<Option<String>>) {
    let mut ticker = tokio::time::interval(Duration::from_millis(u64::from(interval_ms.max(50))));
    loop {
        ticker.tick().await;
        if let Err(status) = client.heartbeat(HeartbeatRequest { session }).await {
            if status.code() == tonic::Code::NotFound || status.code() == tonic::Code::Unauthenticated {
                let _ = lost.send(Some(status.message().to_string()));
                return;
            }
            tracing::debug!(%status, "heartbeat failed");
        }
    }
}

async fn follow_policies(
    client: &mut Client,
    reply: &RegisterReply,
    layout: &ObservationLayout,
    worker: &mut Option<RolloutWorker>,
    shutdown: &mut watch::Receiver<bool>,
    lost: &mut watch::Receiver<Option<String>>,
) -> Result<SessionEnd> {
    let mut stream = client.policies(PolicyRequest { session: reply.session }).await?.into_inner();
    let mut frozen = None;
    loop {
        let update = tokio::select! {
            message = stream.message() => message?,
            _ = shutdown.changed() => return Ok(SessionEnd::Shutdown),
            _ = lost.changed() => return Ok(SessionEnd::Lost(lost.borrow().clone().unwrap_or_default())),
        };
        let Some(update) = update else {
            return Ok(SessionEnd::Lost("the policy stream ended".into()));
        };
        let policy = build_policy(reply, layout, &update, &mut frozen)?;
        let mut owned = worker.take().expect("the worker is back after each rollout");
        apply_curriculum(&mut owned.envs, &update)?;
        let header = ChunkHeader {
            session: reply.session,
            policy_version: update.version,
            send_histories: update.send_histories,
            env_ids: reply.env_ids.clone(),
        };
        let (mut owned, result) = collect_and_send(client, owned, policy, layout, header, reply).await?;
        match result {
            Ok(ack) => {
                tracing::debug!(version = update.version, accepted = ack.accepted, rejected = ack.rejected, reasons = ?ack.reasons, "rollout sent");
            }
            Err(status) => tracing::warn!(%status, version = update.version, "rollout refused"),
        }
        owned.envs.drain_reports();
        *worker = Some(owned);
        if *shutdown.borrow() {
            return Ok(SessionEnd::Shutdown);
        }
    }
}

/// Collects one rollout on a blocking thread and streams its chunks to the learner while the envs
/// are still stepping (each chunk leaves as soon as its steps are in), so that encoding, transfer
/// and the learner's checks overlap the simulation. Returns the worker and the learner's answer.
async fn collect_and_send(
    client: &mut Client,
    mut worker: RolloutWorker,
    policy: ActingPolicy,
    layout: &ObservationLayout,
    header: ChunkHeader,
    reply: &RegisterReply,
) -> Result<(RolloutWorker, std::result::Result<RolloutAck, tonic::Status>)> {
    let steps = reply.steps_per_env as usize;
    let mut streamer =
        wire::ChunkStreamer::new(layout, header, worker.envs.num_envs(), steps, reply.max_message_bytes as usize);
    let (sender, receiver) = tokio::sync::mpsc::channel::<RolloutChunk>(CHUNKS_IN_FLIGHT);
    let (abandon, abandoned) = watch::channel(false);
    let mut outbox = Outbox { sender, abandoned, runtime: tokio::runtime::Handle::current(), open: true };
    let collection = tokio::task::spawn_blocking(move || {
        let mut send_ready = |rollout: &Rollout, steps_done: usize| {
            if outbox.open {
                outbox.send(streamer.ready(rollout, steps_done));
            }
        };
        let rollout = worker.collect(&policy, steps, false, &mut send_ready);
        if let (Ok(rollout), true) = (&rollout, outbox.open) {
            outbox.send(streamer.finish(rollout));
        }
        (worker, rollout.map(|_| ()))
    });
    let answer =
        client.rollouts(tokio_stream::wrappers::ReceiverStream::new(receiver)).await.map(|ack| ack.into_inner());
    // The call can end before the last chunk (the learner refused one, or went away) while the
    // transport still holds the request stream: release the collection from waiting on it.
    let _ = abandon.send(true);
    let (worker, collected) = collection.await.map_err(|error| ActorError::Transport(error.to_string()))?;
    collected?;
    Ok((worker, answer))
}

/// The collection thread's end of the chunk stream: waits while the stream is full, gives up for
/// good once the Rollouts call is over (the rest of the rollout is then collected and dropped).
struct Outbox {
    sender: tokio::sync::mpsc::Sender<RolloutChunk>,
    abandoned: watch::Receiver<bool>,
    runtime: tokio::runtime::Handle,
    /// Whether chunks still go out.
    open: bool,
}

impl Outbox {
    /// Sends `chunks` in order (blocking the collection thread while the stream is full).
    fn send(&mut self, chunks: Vec<RolloutChunk>) {
        for chunk in chunks {
            let (sender, abandoned) = (&self.sender, &mut self.abandoned);
            self.open = self.runtime.block_on(async {
                tokio::select! {
                    sent = sender.send(chunk) => sent.is_ok(),
                    _ = abandoned.wait_for(|abandoned| *abandoned) => false,
                }
            });
            if !self.open {
                return;
            }
        }
    }
}
