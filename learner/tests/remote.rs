//! The actor protocol: the learner rebuilds exactly what actors saw, every RPC needs the token,
//! bad chunks are refused by name without touching training state (10,000 random and mutated
//! messages), and training runs end to end through a real server on 127.0.0.1:0.

use std::sync::Arc;
use std::time::Duration;

use prost::Message;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thermoloco_actor::client::{self, ActorOptions};
use thermoloco_actor::policy::gaussian_log_prob;
use thermoloco_actor::wire::{self, ChunkHeader};
use thermoloco_actor::{ActingPolicy, RolloutWorker};
use thermoloco_envs::{EnvConfig, VecEnv};
use thermoloco_proto::v1::learner_client::LearnerClient;
use thermoloco_proto::v1::{HeartbeatRequest, RegisterRequest, RolloutChunk};
use thermoloco_service::assemble::{self, Part};
use thermoloco_service::chunk::{self, ChunkData, ChunkShape};
use thermoloco_service::{server as service, Hub, HubSlot, RemoteSource};
use thermoloco_train::{Runner, TrainConfig};

mod common;
use common::smoke;

fn policy_of(config: &TrainConfig) -> ActingPolicy {
    let policy = Runner::new(config.clone(), None).unwrap().export_policy().unwrap();
    ActingPolicy::Nominal { policy, stage: config.env.stage }
}

#[test]
fn learner_rebuilds_the_actors_observations_and_log_probs() {
    let mut config = smoke("rebuild");
    config.env.num_envs = 6;
    // A tight tilt limit makes episodes end within the rollouts, so resets are exercised.
    config.env.termination.max_tilt_rad = 0.1;
    let policy = policy_of(&config);
    let layout = config.env.layout();
    let mut worker = RolloutWorker::new(VecEnv::new(config.env.clone(), 1).unwrap(), 5);
    let env_ids: Vec<u32> = (10..16).collect();
    let mut continuations = vec![None; 16];
    let steps = 8;
    let shape = ChunkShape { layout: &layout, steps_per_env: steps, max_episode_steps: config.env.max_episode_steps() };
    let mut dones = 0;
    let mut bytes = 0;
    for (round, send_histories) in [(0u64, true), (1, false), (2, false)] {
        let header = ChunkHeader { session: 7, policy_version: round, send_histories, env_ids: env_ids.clone() };
        let once = 6 * (layout.history_size + layout.critic_size) * 4;
        let limit = 64 * 1024 + once + 30_000;
        // The chunks leave while the envs step (as the actor process sends them); the last ones
        // once the rollout is complete.
        let mut streamer = wire::ChunkStreamer::new(&layout, header, 6, steps, limit);
        let mut chunks = Vec::new();
        let mut sent_before_the_end = 0;
        let rollout = worker
            .collect(&policy, steps, false, &mut |rollout, steps_done| {
                chunks.extend(streamer.ready(rollout, steps_done));
                if steps_done < steps {
                    sent_before_the_end = chunks.len();
                }
            })
            .unwrap();
        chunks.extend(streamer.finish(&rollout));
        assert!(sent_before_the_end > 0, "no chunk left before the last step");
        assert!(chunks.len() > sent_before_the_end, "the last chunk waits for the end");
        assert!(chunks.iter().all(|chunk| chunk.encoded_len() <= limit), "a chunk is over the limit");
        bytes += chunks.iter().map(|chunk| chunk.encoded_len()).sum::<usize>();
        let decoded: Vec<ChunkData> =
            chunks.iter().map(|chunk| chunk::decode(chunk, &shape, chunk.encoded_len()).unwrap()).collect();
        let part = Part { env_ids: env_ids.clone(), chunks: decoded };
        let rebuilt = assemble::assemble(&[part], &layout, &rollout.std, &mut continuations);
        assert_eq!(rebuilt.histories, rollout.histories, "round {round}: histories");
        assert_eq!(rebuilt.critic, rollout.critic, "round {round}: critic");
        assert_eq!(rebuilt.next_critic, rollout.next_critic, "round {round}: next critic");
        assert_eq!(rebuilt.last_critic, rollout.last_critic);
        assert_eq!(rebuilt.actions, rollout.actions);
        assert_eq!(rebuilt.log_probs, rollout.log_probs);
        assert_eq!(
            (rebuilt.dones.clone(), rebuilt.time_outs.clone()),
            (rollout.dones.clone(), rollout.time_outs.clone())
        );
        assert_eq!(rebuilt.reports.len(), rollout.reports.len());
        assert!(rebuilt.reports.iter().all(|report| (10..16).contains(&report.env_id)), "reports carry global env ids");
        // The learner's own forward pass on the rebuilt histories gives the actor's log-probabilities.
        let count = steps * 6;
        let output = policy.act(&rebuilt.histories, &[], count);
        for row in 0..count {
            let actions = &rebuilt.actions[row * 12..(row + 1) * 12];
            let log_prob = gaussian_log_prob(actions, &output.mean[row * 12..(row + 1) * 12], policy.std());
            assert!(
                (log_prob - rebuilt.log_probs[row]).abs() < 1e-4,
                "row {row}: {log_prob} vs {}",
                rebuilt.log_probs[row]
            );
        }
        dones += rollout.dones.iter().filter(|done| **done == 1).count();
    }
    assert!(dones > 0, "no episode ended: resets untested");
    println!("bytes per sample on the wire: {:.0}", bytes as f64 / (3 * steps * 6) as f64);
}

struct Server {
    url: String,
    hub: Arc<Hub>,
    runtime: tokio::runtime::Runtime,
}

fn start_server(config: &TrainConfig, token: &str) -> Server {
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let hub = Hub::for_stage(config);
    let slot = Arc::new(HubSlot::default());
    slot.install(hub.clone());
    let listener = runtime.block_on(tokio::net::TcpListener::bind("127.0.0.1:0")).unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let token = token.to_string();
    let limit = config.remote.max_message_bytes;
    runtime.spawn(service::serve(listener, slot, token, limit, std::future::pending()));
    Server { url, hub, runtime }
}

fn register_request(envs: u32) -> RegisterRequest {
    RegisterRequest { actor_name: "test".into(), build_version: env!("CARGO_PKG_VERSION").into(), num_envs: envs }
}

/// A valid rollout of the registered envs, as chunks.
fn valid_chunks(config: &TrainConfig, session: u64, env_ids: &[u32], env_config_json: &str) -> Vec<RolloutChunk> {
    let env_config: EnvConfig = serde_json::from_str(env_config_json).unwrap();
    let layout = env_config.layout();
    let mut worker = RolloutWorker::new(VecEnv::new(env_config, 1).unwrap(), 1);
    let rollout = worker.collect(&policy_of(config), config.ppo.steps_per_env, false, &mut |_, _| {}).unwrap();
    let header = ChunkHeader { session, policy_version: 0, send_histories: true, env_ids: env_ids.to_vec() };
    wire::encode(&rollout, &layout, &header, config.remote.max_message_bytes)
}

#[test]
fn every_rpc_needs_the_token_and_bad_chunks_are_refused_by_name() {
    let config = smoke("auth");
    let server = start_server(&config, "sesame");
    let runtime = &server.runtime;
    let bare = runtime.block_on(async {
        let channel = tonic::transport::Endpoint::from_shared(server.url.clone()).unwrap().connect().await.unwrap();
        LearnerClient::new(channel).register(register_request(4)).await
    });
    assert_eq!(bare.unwrap_err().code(), tonic::Code::Unauthenticated);
    let wrong = runtime.block_on(async {
        client::connect(&server.url, "open", 4 << 20).await.unwrap().register(register_request(4)).await
    });
    assert_eq!(wrong.unwrap_err().code(), tonic::Code::Unauthenticated);
    assert_eq!(server.hub.actors(), (0, 0), "refused calls register nothing");
    let mut good = runtime.block_on(client::connect(&server.url, "sesame", 64 << 20)).unwrap();
    let reply = runtime.block_on(good.register(register_request(4))).unwrap().into_inner();
    assert_eq!(reply.env_ids.len(), 4);
    let chunks = valid_chunks(&config, reply.session, &reply.env_ids, &reply.env_config_json);
    let mut poisoned = chunks.clone();
    let rewards = poisoned[0].tensors.iter_mut().find(|tensor| tensor.name == "rewards").unwrap();
    let mut data = rewards.data.to_vec();
    data[..4].copy_from_slice(&f32::NAN.to_le_bytes());
    rewards.data = data.into();
    let refused = runtime.block_on(good.rollouts(tokio_stream::iter(poisoned))).unwrap_err();
    assert_eq!(refused.code(), tonic::Code::InvalidArgument);
    assert!(refused.message().contains("rewards"), "{}", refused.message());
    assert_eq!(server.hub.fingerprint(), (1, 0, 0), "a refused chunk changes nothing");
    let ack = runtime.block_on(good.rollouts(tokio_stream::iter(chunks.clone()))).unwrap().into_inner();
    assert_eq!((ack.accepted as usize, ack.rejected), (chunks.len(), 0));
    assert_eq!(server.hub.fingerprint().2, config.ppo.steps_per_env);
}

fn mutate(template: &RolloutChunk, rng: &mut ChaCha8Rng) -> RolloutChunk {
    let mut chunk = template.clone();
    match rng.random_range(0..10) {
        0 if !chunk.tensors.is_empty() => {
            let index = rng.random_range(0..chunk.tensors.len());
            let mut data = chunk.tensors[index].data.to_vec();
            if !data.is_empty() {
                let at = rng.random_range(0..data.len());
                data[at] = rng.random();
                // Make sure the value is invalid where it is a float: an exponent of all ones.
                let start = at - at % 4;
                if start + 4 <= data.len() {
                    data[start + 3] |= 0x7f;
                    data[start + 2] |= 0x80;
                }
            }
            chunk.tensors[index].data = data.into();
        }
        1 if !chunk.tensors.is_empty() => {
            let index = rng.random_range(0..chunk.tensors.len());
            let tensor = &mut chunk.tensors[index];
            if let Some(dim) = tensor.shape.first_mut() {
                *dim = dim.wrapping_add(rng.random_range(1..1000));
            } else {
                tensor.shape.push(rng.random());
            }
        }
        2 if !chunk.tensors.is_empty() => {
            let index = rng.random_range(0..chunk.tensors.len());
            chunk.tensors.remove(index);
        }
        3 if !chunk.tensors.is_empty() => {
            let index = rng.random_range(0..chunk.tensors.len());
            chunk.tensors[index].dtype = rng.random_range(3..100);
        }
        4 => chunk.session = rng.random(),
        5 => chunk.policy_version = rng.random_range(1..u64::MAX),
        6 => chunk.env_ids = (0..rng.random_range(0..9)).map(|_| rng.random_range(0..64)).collect(),
        7 => {
            chunk.first_step = rng.random();
            chunk.num_steps = rng.random();
        }
        8 => chunk.last = !chunk.last,
        _ => {
            // A random message.
            chunk = RolloutChunk {
                session: rng.random(),
                policy_version: rng.random(),
                first_step: rng.random_range(0..4),
                num_steps: rng.random_range(0..4),
                tensors: Vec::new(),
                episodes: Vec::new(),
                last: rng.random(),
                env_ids: vec![rng.random_range(0..8)],
            };
        }
    }
    chunk
}

#[test]
fn ten_thousand_random_and_mutated_messages_change_nothing() {
    let config = smoke("fuzz");
    let server = start_server(&config, "sesame");
    let runtime = &server.runtime;
    let mut good = runtime.block_on(client::connect(&server.url, "sesame", 64 << 20)).unwrap();
    let reply = runtime.block_on(good.register(register_request(2))).unwrap().into_inner();
    let chunks = valid_chunks(&config, reply.session, &reply.env_ids, &reply.env_config_json);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut refused, mut accepted) = (0, 0);
    for round in 0..10_000 {
        let template = &chunks[rng.random_range(0..chunks.len())];
        let message = mutate(template, &mut rng);
        let before = server.hub.fingerprint();
        let outcome = runtime.block_on(async {
            tokio::time::timeout(Duration::from_secs(10), good.rollouts(tokio_stream::iter(vec![message]))).await
        });
        let outcome = outcome.unwrap_or_else(|_| panic!("message {round}: the learner hung"));
        match outcome {
            Err(_) => {
                refused += 1;
                assert_eq!(server.hub.fingerprint(), before, "message {round}: a refused message changed state");
            }
            Ok(ack) if ack.get_ref().accepted == 0 => {
                refused += 1;
                assert_eq!(server.hub.fingerprint(), before, "message {round}: a rejected message changed state");
            }
            Ok(_) => accepted += 1,
        }
        if round % 1000 == 0 {
            let heartbeat = runtime.block_on(good.heartbeat(HeartbeatRequest { session: reply.session }));
            assert!(heartbeat.is_ok(), "message {round}: the learner stopped answering");
        }
    }
    println!("refused {refused}, accepted {accepted}");
    assert!(refused > 9_000);
}

#[test]
fn training_runs_through_the_real_service_with_an_actor() {
    let config = smoke("end-to-end");
    let server = start_server(&config, "sesame");
    let (stop, stopped) = tokio::sync::watch::channel(false);
    let options = ActorOptions {
        learner_url: server.url.clone(),
        token: "sesame".into(),
        name: "in-test".into(),
        num_envs: config.env.num_envs,
        threads: 1,
        max_backoff: Duration::from_millis(200),
        tls: None,
    };
    let actor = server.runtime.spawn(client::run(options, stopped));
    let mut runner =
        Runner::with_source(config.clone(), None, Box::new(RemoteSource { hub: server.hub.clone() })).unwrap();
    for _ in 0..3 {
        let log = runner.iterate().unwrap();
        assert_eq!(log.gather.actors, 1);
    }
    assert_eq!(runner.samples, 3 * config.samples_per_iteration());
    let _ = stop.send(true);
    server
        .runtime
        .block_on(async { tokio::time::timeout(Duration::from_secs(10), actor).await })
        .unwrap()
        .unwrap()
        .unwrap();
    let _ = std::fs::remove_dir_all(&config.run_dir);
}
