//! The whole pipeline (nominal, residual on the frozen nominal, MTP, MTP fine-tuning) with every
//! rollout from an actor over the real gRPC service on 127.0.0.1:0: the actor re-registers for each
//! stage and runs the residual policy with the frozen nominal the learner broadcasts once.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

use thermoloco_actor::client::{self, ActorOptions};
use thermoloco_core::checkpoint;
use thermoloco_service::{server as service, HubSlot};
use thermoloco_train::pipeline::{self, Rollouts};

mod common;
use common::smoke;

#[test]
fn every_stage_trains_on_remote_rollouts() {
    let config = smoke("pipeline-remote");
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let slot = Arc::new(HubSlot::default());
    let listener = runtime.block_on(tokio::net::TcpListener::bind("127.0.0.1:0")).unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let limit = config.remote.max_message_bytes;
    runtime.spawn(service::serve(listener, slot.clone(), "sesame".into(), limit, std::future::pending()));
    let (stop, stopped) = tokio::sync::watch::channel(false);
    let options = ActorOptions {
        learner_url: url,
        token: "sesame".into(),
        name: "pipeline-actor".into(),
        num_envs: 1 << 20,
        threads: 1,
        max_backoff: Duration::from_millis(100),
        tls: None,
    };
    let actor = runtime.spawn(client::run(options, stopped));

    let mut remote_iterations: BTreeMap<String, usize> = BTreeMap::new();
    pipeline::run_all_with(&config, &Rollouts::Remote(slot), |runner, log| {
        assert_eq!(log.gather.actors, 1, "every iteration's rollout comes from the actor");
        assert!(log.mean_reward.is_finite());
        *remote_iterations.entry(runner.config.env.stage.name().to_string()).or_default() += 1;
    })
    .unwrap();
    let _ = stop.send(true);
    runtime.block_on(async { tokio::time::timeout(Duration::from_secs(10), actor).await }).unwrap().unwrap().unwrap();

    assert_eq!(remote_iterations.get("residual"), Some(&6), "{remote_iterations:?}");
    assert_eq!(remote_iterations.values().sum::<usize>(), 6 + 6 + 6 + 3, "{remote_iterations:?}");
    let residual = checkpoint::latest(&config.run_dir.join("residual")).unwrap();
    assert_eq!(residual.meta.stage, "residual");
    assert_eq!(residual.meta.iteration, 6);
    let finetune = checkpoint::latest(&config.run_dir.join("mtp_finetune")).unwrap();
    assert_eq!(finetune.meta.iteration, 3);
    let _ = std::fs::remove_dir_all(&config.run_dir);
}
