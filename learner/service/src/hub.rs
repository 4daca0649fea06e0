//! The learner's side of the actor protocol without the transport: sessions and their env ids,
//! liveness, the published policy, and the gathering of one policy version's rollouts under the
//! straggler rule. The gRPC service calls it; the training loop publishes and gathers through it.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use rand::Rng;
use thermoloco_envs::{EnvConfig, ObservationLayout};
use thermoloco_proto::v1::{CommandRanges, RegisterReply, RegisterRequest, Tensor as WireTensor};
use tokio::sync::watch;

use crate::assemble::{Continuation, Part};
use crate::chunk::{ChunkData, ChunkShape};
use crate::{RemoteConfig, RemoteError};

/// A policy version as the learner publishes it.
#[derive(Debug, Clone, Default)]
pub struct Published {
    /// Version (the learner's iteration).
    pub version: u64,
    /// Weights actors run.
    pub tensors: Vec<WireTensor>,
    /// The frozen nominal (residual stage), sent once per stream.
    pub frozen: Vec<WireTensor>,
    /// Terrain level of every global env.
    pub terrain_levels: Vec<u32>,
    /// Command ranges.
    pub commands: CommandRanges,
    /// Action std of the version, [12].
    pub std: Vec<f32>,
}

/// Counters exported as metrics.
#[derive(Debug, Default)]
pub struct HubMetrics {
    /// Chunks accepted.
    pub chunks_accepted: AtomicU64,
    /// Chunks rejected because their policy version was old.
    pub chunks_stale: AtomicU64,
    /// Chunks rejected for any other reason.
    pub chunks_rejected: AtomicU64,
    /// Bytes of accepted chunks.
    pub bytes_accepted: AtomicU64,
    /// Sessions dropped for missing heartbeats.
    pub sessions_dropped: AtomicU64,
}

#[derive(Debug)]
struct Session {
    name: String,
    env_ids: Vec<u32>,
    last_seen: Instant,
    send_histories: bool,
}

#[derive(Debug, Default)]
struct Gathering {
    version: u64,
    chunks: Vec<ChunkData>,
    next_step: usize,
    bytes: usize,
    complete: bool,
}

#[derive(Debug)]
struct HubState {
    sessions: BTreeMap<u64, Session>,
    free_envs: BTreeSet<u32>,
    continuations: Vec<Option<Continuation>>,
    gathering: BTreeMap<u64, Gathering>,
    version: u64,
}

/// What `gather` returns: complete parts and how the wait went.
#[derive(Debug)]
pub struct Gathered {
    /// One per actor whose rollout arrived whole.
    pub parts: Vec<Part>,
    /// Seconds waited.
    pub waited_s: f64,
    /// Env count of the live actors when the wait ended.
    pub expected_envs: usize,
}

/// Shared state of the service and the training loop.
pub struct Hub {
    state: Mutex<HubState>,
    arrived: Condvar,
    policy: watch::Sender<Option<Arc<Published>>>,
    /// Settings.
    pub config: RemoteConfig,
    /// Layout of the stage being trained.
    pub layout: ObservationLayout,
    /// Env settings handed to actors.
    pub env_config: EnvConfig,
    /// Steps per rollout.
    pub steps_per_env: usize,
    /// Hidden sizes (encoder, actor, residual actor) actors need to read the weights.
    pub hidden: [Vec<u32>; 3],
    /// Counters.
    pub metrics: HubMetrics,
}

impl Hub {
    /// A hub for `env_config.num_envs` global envs.
    pub fn new(config: RemoteConfig, env_config: EnvConfig, steps_per_env: usize, hidden: [Vec<u32>; 3]) -> Arc<Self> {
        let layout = env_config.layout();
        let envs = env_config.num_envs;
        let (policy, _) = watch::channel(None);
        Arc::new(Self {
            state: Mutex::new(HubState {
                sessions: BTreeMap::new(),
                free_envs: (0..envs as u32).collect(),
                continuations: vec![None; envs],
                gathering: BTreeMap::new(),
                version: 0,
            }),
            arrived: Condvar::new(),
            policy,
            config,
            layout,
            env_config,
            steps_per_env,
            hidden,
            metrics: HubMetrics::default(),
        })
    }

    /// The hub for the stage `config` trains (its env, steps per env, network sizes, protocol settings).
    pub fn for_stage(config: &thermoloco_core::TrainConfig) -> Arc<Self> {
        let to_u32 = |sizes: &[usize]| sizes.iter().map(|size| *size as u32).collect::<Vec<u32>>();
        let hidden = [
            to_u32(&config.networks.encoder_hidden),
            to_u32(&config.networks.actor_hidden),
            to_u32(&config.residual.actor_hidden),
        ];
        Self::new(config.remote.clone(), config.env.clone(), config.ppo.steps_per_env, hidden)
    }

    fn lock(&self) -> MutexGuard<'_, HubState> {
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// What incoming chunks are checked against.
    pub fn chunk_shape(&self) -> ChunkShape<'_> {
        ChunkShape {
            layout: &self.layout,
            steps_per_env: self.steps_per_env,
            max_episode_steps: self.env_config.max_episode_steps(),
        }
    }

    /// Assigns free envs to a new actor.
    pub fn register(&self, request: &RegisterRequest) -> Result<RegisterReply, RemoteError> {
        let version = env!("CARGO_PKG_VERSION");
        if request.build_version != version {
            return Err(RemoteError::Version { actor: request.build_version.clone(), learner: version.into() });
        }
        if request.num_envs == 0 {
            return Err(RemoteError::InvalidRequest { field: "num_envs".into(), reason: "must be at least 1".into() });
        }
        let mut state = self.lock();
        self.reap(&mut state);
        if state.sessions.len() >= self.config.max_actors {
            return Err(RemoteError::Full(format!("{} actors already registered", state.sessions.len())));
        }
        let env_ids: Vec<u32> = state.free_envs.iter().take(request.num_envs as usize).copied().collect();
        if env_ids.is_empty() {
            return Err(RemoteError::Full("every env is assigned".into()));
        }
        let mut session = rand::rng().random::<u64>() | 1;
        while state.sessions.contains_key(&session) {
            session = rand::rng().random::<u64>() | 1;
        }
        for id in &env_ids {
            state.free_envs.remove(id);
            state.continuations[*id as usize] = None;
        }
        let seed = self.env_config.seed ^ session;
        let env_config = EnvConfig { num_envs: env_ids.len(), seed, ..self.env_config.clone() };
        let env_config_json = serde_json::to_string(&env_config)
            .map_err(|error| RemoteError::InvalidRequest { field: "env_config".into(), reason: error.to_string() })?;
        tracing::info!(session, actor = %request.actor_name, envs = env_ids.len(), "actor registered");
        state.sessions.insert(
            session,
            Session {
                name: request.actor_name.clone(),
                env_ids: env_ids.clone(),
                last_seen: Instant::now(),
                send_histories: true,
            },
        );
        Ok(RegisterReply {
            session,
            env_config_json,
            env_ids,
            seed,
            stage: self.layout.stage.name().into(),
            steps_per_env: self.steps_per_env as u32,
            max_message_bytes: self.config.max_message_bytes as u64,
            heartbeat_interval_ms: self.config.heartbeat_interval_ms,
            encoder_hidden: self.hidden[0].clone(),
            actor_hidden: self.hidden[1].clone(),
            residual_hidden: self.hidden[2].clone(),
        })
    }

    /// Records a heartbeat; returns the current policy version.
    pub fn heartbeat(&self, session: u64) -> Result<u64, RemoteError> {
        let mut state = self.lock();
        let version = state.version;
        let entry = state.sessions.get_mut(&session).ok_or(RemoteError::UnknownSession(session))?;
        entry.last_seen = Instant::now();
        Ok(version)
    }

    /// The session's env ids and whether it must send histories (for its policy stream).
    pub fn assignment(&self, session: u64) -> Result<(Vec<u32>, bool), RemoteError> {
        let state = self.lock();
        let entry = state.sessions.get(&session).ok_or(RemoteError::UnknownSession(session))?;
        Ok((entry.env_ids.clone(), entry.send_histories))
    }

    /// Follows the published policy.
    pub fn subscribe(&self) -> watch::Receiver<Option<Arc<Published>>> {
        self.policy.subscribe()
    }

    /// Number of registered actors and the envs they run.
    pub fn actors(&self) -> (usize, usize) {
        let state = self.lock();
        (state.sessions.len(), state.sessions.values().map(|session| session.env_ids.len()).sum())
    }

    fn reap(&self, state: &mut HubState) {
        let timeout = Duration::from_secs_f64(self.config.heartbeat_timeout_s);
        let dead: Vec<u64> = state
            .sessions
            .iter()
            .filter(|(_, session)| session.last_seen.elapsed() > timeout)
            .map(|(id, _)| *id)
            .collect();
        for id in dead {
            if let Some(session) = state.sessions.remove(&id) {
                tracing::warn!(session = id, actor = %session.name, "actor missed its heartbeats; dropped");
                self.metrics.sessions_dropped.fetch_add(1, Ordering::Relaxed);
                state.free_envs.extend(&session.env_ids);
                for env in &session.env_ids {
                    state.continuations[*env as usize] = None;
                }
            }
            state.gathering.remove(&id);
        }
    }

    /// Checks a decoded chunk against the session and the gathering in progress and keeps it.
    /// Returns `Err(Stale)` for an old version (counted) and other errors for bad chunks.
    pub fn submit(&self, chunk: ChunkData) -> Result<(), RemoteError> {
        let mut state = self.lock();
        let result = self.accept(&mut state, chunk);
        match &result {
            Ok(()) => self.metrics.chunks_accepted.fetch_add(1, Ordering::Relaxed),
            Err(RemoteError::Stale { .. }) => self.metrics.chunks_stale.fetch_add(1, Ordering::Relaxed),
            Err(_) => self.metrics.chunks_rejected.fetch_add(1, Ordering::Relaxed),
        };
        result
    }

    fn accept(&self, state: &mut HubState, chunk: ChunkData) -> Result<(), RemoteError> {
        let version = state.version;
        let session = state.sessions.get_mut(&chunk.session).ok_or(RemoteError::UnknownSession(chunk.session))?;
        session.last_seen = Instant::now();
        if chunk.policy_version + self.config.max_policy_lag < version || chunk.policy_version > version {
            return Err(RemoteError::Stale { chunk: chunk.policy_version, current: version });
        }
        if chunk.env_ids != session.env_ids {
            return Err(RemoteError::InvalidChunk {
                field: "env_ids".into(),
                reason: "not the envs assigned to this actor".into(),
            });
        }
        let needs_histories = session.send_histories && self.layout.stage != thermoloco_envs::Stage::Residual;
        let unknown = self.layout.stage != thermoloco_envs::Stage::Residual
            && chunk.env_ids.iter().any(|env| state.continuations[*env as usize].is_none());
        if chunk.first_step == 0 && (needs_histories || unknown) && chunk.histories.is_none() {
            return Err(RemoteError::InvalidChunk {
                field: "tensors.histories".into(),
                reason: "the learner asked for the histories".into(),
            });
        }
        let chunk_session = chunk.session;
        let gathering = state.gathering.entry(chunk_session).or_default();
        if chunk.first_step == 0 && chunk.policy_version > gathering.version {
            // A newer rollout replaces an older, unfinished one.
            *gathering = Gathering { version: chunk.policy_version, ..Gathering::default() };
        }
        if chunk.policy_version != gathering.version {
            return Err(RemoteError::Stale { chunk: chunk.policy_version, current: version });
        }
        if gathering.complete {
            return Err(RemoteError::InvalidChunk {
                field: "first_step".into(),
                reason: "the rollout is already complete".into(),
            });
        }
        if chunk.first_step != gathering.next_step {
            let expected = gathering.next_step;
            return Err(RemoteError::InvalidChunk {
                field: "first_step".into(),
                reason: format!("expected step {expected}, got {}", chunk.first_step),
            });
        }
        if gathering.bytes + chunk.bytes > self.config.max_buffered_bytes {
            return Err(RemoteError::Full(format!("more than {} bytes in flight", self.config.max_buffered_bytes)));
        }
        gathering.next_step += chunk.steps;
        gathering.bytes += chunk.bytes;
        gathering.complete = chunk.last;
        self.metrics.bytes_accepted.fetch_add(chunk.bytes as u64, Ordering::Relaxed);
        gathering.chunks.push(chunk);
        if gathering.complete {
            self.arrived.notify_all();
        }
        Ok(())
    }

    /// Publishes version `published.version`: chunks more than `max_policy_lag` versions older are
    /// stale from now on.
    pub fn publish(&self, published: Published) {
        let mut state = self.lock();
        state.version = published.version;
        let lag = self.config.max_policy_lag;
        state.gathering.retain(|_, gathering| gathering.version + lag >= published.version);
        drop(state);
        self.policy.send_replace(Some(Arc::new(published)));
    }

    /// Waits for the current version's rollouts: until the complete ones cover `min_fraction` of the
    /// live actors' envs, or the deadline has passed with at least one complete (DD-PPO's rule).
    pub fn gather(&self) -> Gathered {
        let started = Instant::now();
        let deadline = Duration::from_secs_f64(self.config.deadline_s);
        let mut state = self.lock();
        let mut last_notice = Instant::now();
        loop {
            self.reap(&mut state);
            let live: usize = state.sessions.values().map(|session| session.env_ids.len()).sum();
            let complete: usize = state
                .gathering
                .iter()
                .filter(|(_, gathering)| gathering.complete)
                .filter_map(|(id, _)| state.sessions.get(id).map(|session| session.env_ids.len()))
                .sum();
            let enough = live > 0 && complete as f64 >= (self.config.min_fraction * live as f64).ceil();
            if enough || (started.elapsed() > deadline && complete > 0) {
                return self.take(&mut state, started, live);
            }
            if last_notice.elapsed() > Duration::from_secs(10) {
                tracing::info!(
                    actors = state.sessions.len(),
                    live_envs = live,
                    complete_envs = complete,
                    "waiting for rollouts"
                );
                last_notice = Instant::now();
            }
            state = self
                .arrived
                .wait_timeout(state, Duration::from_millis(50))
                .map(|(guard, _)| guard)
                .unwrap_or_else(|poisoned| poisoned.into_inner().0);
        }
    }

    fn take(&self, state: &mut HubState, started: Instant, live: usize) -> Gathered {
        let gathering = std::mem::take(&mut state.gathering);
        let mut parts = Vec::new();
        for (id, gathering) in gathering {
            let Some(session) = state.sessions.get(&id) else { continue };
            if gathering.complete {
                parts.push(Part { env_ids: session.env_ids.clone(), chunks: gathering.chunks });
            }
        }
        let accepted: BTreeSet<u64> =
            parts.iter().filter_map(|part| part.chunks.first().map(|chunk| chunk.session)).collect();
        for (id, session) in state.sessions.iter_mut() {
            // Actors whose rollout was not used must send their histories again.
            session.send_histories = !accepted.contains(id);
        }
        Gathered { parts, waited_s: started.elapsed().as_secs_f64(), expected_envs: live }
    }

    /// A summary of the training state the protocol can change: (sessions, envs whose histories the
    /// learner continues, steps gathered for the current rollouts). Tests compare it around messages.
    pub fn fingerprint(&self) -> (usize, usize, usize) {
        let state = self.lock();
        let known = state.continuations.iter().filter(|continuation| continuation.is_some()).count();
        let gathered = state.gathering.values().map(|gathering| gathering.next_step).sum();
        (state.sessions.len(), known, gathered)
    }

    /// Runs `body` on the continuations (assembly advances them).
    pub fn with_continuations<T>(&self, body: impl FnOnce(&mut [Option<Continuation>]) -> T) -> T {
        let mut state = self.lock();
        body(&mut state.continuations)
    }
}
