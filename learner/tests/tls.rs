//! TLS on the learner's port (`thermoloco learner --tls-cert --tls-key`): actors that trust the
//! certificate train through it with the bearer token still required; plain-text clients, clients
//! trusting another certificate, and a key that does not parse are refused.

use std::sync::Arc;
use std::time::Duration;

use thermoloco_actor::client::{self, ActorOptions, ClientTls};
use thermoloco_proto::v1::RegisterRequest;
use thermoloco_service::server::{self as service, ServerTls};
use thermoloco_service::{Hub, HubSlot, RemoteSource};
use thermoloco_train::Runner;

mod common;
use common::smoke;

fn self_signed() -> (Vec<u8>, Vec<u8>) {
    let certified = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
    (certified.cert.pem().into_bytes(), certified.signing_key.serialize_pem().into_bytes())
}

fn register_request() -> RegisterRequest {
    RegisterRequest { actor_name: "tls-test".into(), build_version: env!("CARGO_PKG_VERSION").into(), num_envs: 4 }
}

#[test]
fn tls_serves_trusting_actors_and_refuses_everyone_else() {
    let config = smoke("tls");
    let (certificate_pem, key_pem) = self_signed();
    let tls = ServerTls { certificate_pem: certificate_pem.clone(), key_pem };
    tls.check().unwrap();
    let garbage = ServerTls { certificate_pem: certificate_pem.clone(), key_pem: b"not a key".to_vec() };
    assert!(garbage.check().is_err(), "a key that does not parse is refused before serving");

    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let hub = Hub::for_stage(&config);
    let slot = Arc::new(HubSlot::default());
    slot.install(hub.clone());
    let listener = runtime.block_on(tokio::net::TcpListener::bind("127.0.0.1:0")).unwrap();
    let port = listener.local_addr().unwrap().port();
    let limit = config.remote.max_message_bytes;
    runtime.spawn(service::serve_with_tls(listener, slot, "sesame".into(), Some(tls), limit, std::future::pending()));

    let url = format!("https://127.0.0.1:{port}");
    let trusted = ClientTls { ca_pem: certificate_pem, domain: Some("localhost".into()) };
    let plain = runtime.block_on(async {
        let mut client = client::connect(&format!("http://127.0.0.1:{port}"), "sesame", limit).await?;
        client
            .register(register_request())
            .await
            .map_err(|status| thermoloco_actor::ActorError::Transport(status.to_string()))
    });
    assert!(plain.is_err(), "a plain-text client gets nothing from a TLS port");
    let (other_certificate, _) = self_signed();
    let stranger = ClientTls { ca_pem: other_certificate, domain: Some("localhost".into()) };
    let untrusted = runtime.block_on(async {
        let mut client = client::connect_with_tls(&url, "sesame", Some(&stranger), limit).await?;
        client
            .register(register_request())
            .await
            .map_err(|status| thermoloco_actor::ActorError::Transport(status.to_string()))
    });
    assert!(untrusted.is_err(), "a client trusting another certificate does not connect");
    let wrong_token = runtime.block_on(async {
        client::connect_with_tls(&url, "open", Some(&trusted), limit).await.unwrap().register(register_request()).await
    });
    assert_eq!(wrong_token.unwrap_err().code(), tonic::Code::Unauthenticated, "TLS does not replace the token");
    assert_eq!(hub.actors(), (0, 0), "refused calls register nothing");

    let (stop, stopped) = tokio::sync::watch::channel(false);
    let options = ActorOptions {
        learner_url: url,
        token: "sesame".into(),
        name: "tls-actor".into(),
        num_envs: config.env.num_envs,
        threads: 1,
        max_backoff: Duration::from_millis(200),
        tls: Some(trusted),
    };
    let actor = runtime.spawn(client::run(options, stopped));
    let mut runner = Runner::with_source(config.clone(), None, Box::new(RemoteSource { hub: hub.clone() })).unwrap();
    for _ in 0..2 {
        assert_eq!(runner.iterate().unwrap().gather.actors, 1, "the actor's rollouts arrive over TLS");
    }
    let _ = stop.send(true);
    runtime.block_on(async { tokio::time::timeout(Duration::from_secs(10), actor).await }).unwrap().unwrap().unwrap();
    let _ = std::fs::remove_dir_all(&config.run_dir);
}

#[test]
fn the_evaluator_beside_the_learner_serves_the_same_tls_and_token() {
    let config = smoke("tls-evaluator");
    let (certificate_pem, key_pem) = self_signed();
    let tls = ServerTls { certificate_pem: certificate_pem.clone(), key_pem };
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let slot = Arc::new(HubSlot::default());
    slot.install(Hub::for_stage(&config));
    let listener = runtime.block_on(tokio::net::TcpListener::bind("127.0.0.1:0")).unwrap();
    let port = listener.local_addr().unwrap().port();
    let evaluator = thermoloco_eval::service::EvaluatorService::new(Default::default());
    let limit = config.remote.max_message_bytes;
    runtime.spawn(service::serve_with_evaluator(
        listener,
        slot,
        "sesame".into(),
        Some(tls),
        limit,
        Some(evaluator),
        std::future::pending(),
    ));
    let url = format!("https://127.0.0.1:{port}");
    let trusted = ClientTls { ca_pem: certificate_pem, domain: Some("localhost".into()) };
    runtime.block_on(async {
        use thermoloco_eval::client as evaluator_client;
        let mut client = evaluator_client::connect(&url, "sesame", Some(&trusted)).await.unwrap();
        let names: Vec<String> =
            evaluator_client::list_policies(&mut client).await.unwrap().into_iter().map(|policy| policy.name).collect();
        assert_eq!(names, ["default", "nlp", "ours", "mtp", "nlp-frictionless"]);
        let mut stranger = evaluator_client::connect(&url, "open", Some(&trusted)).await.unwrap();
        let refused = evaluator_client::list_policies(&mut stranger).await.unwrap_err();
        let evaluator_client::ClientError::Status(status) = refused else { panic!("{refused}") };
        assert_eq!(status.code(), tonic::Code::Unauthenticated);
        let plain = evaluator_client::connect(&format!("http://127.0.0.1:{port}"), "sesame", None).await;
        let plain_listing = match plain {
            Ok(mut client) => evaluator_client::list_policies(&mut client).await.map(|_| ()),
            Err(error) => Err(error),
        };
        assert!(plain_listing.is_err(), "a plain-text client gets nothing from a TLS port");
    });
}
