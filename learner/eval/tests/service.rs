//! The Evaluator service over a real server on 127.0.0.1:0: every scenario at a tiny size against
//! the shipped `nlp`, the statuses of bad input, the token, the limit on running evaluations,
//! cancellation and a client that goes away.

use std::sync::Arc;
use std::time::Duration;

use thermoloco_eval::catalog::Catalog;
use thermoloco_eval::client::{self, Client};
use thermoloco_eval::service::{self, EvaluatorConfig, EvaluatorService};
use thermoloco_proto::v1::{CancelRequest, EvaluateRequest, EvaluationParameters, GetResultRequest};
use tonic::Code;

const TOKEN: &str = "evaluator-test-token";

/// A served evaluator: its URL and the sender that stops it.
struct Served {
    url: String,
    _stop: tokio::sync::oneshot::Sender<()>,
}

async fn serve(config: EvaluatorConfig) -> Served {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let service: Arc<EvaluatorService> = EvaluatorService::new(config);
    tokio::spawn(async move {
        let shutdown = async {
            let _ = stopped.await;
        };
        service::serve(listener, service, TOKEN.to_string(), None, shutdown).await.unwrap();
    });
    Served { url, _stop: stop }
}

async fn connect(served: &Served) -> Client {
    client::connect(&served.url, TOKEN, None).await.unwrap()
}

fn config() -> EvaluatorConfig {
    EvaluatorConfig { threads: 2, max_running: 1, ..EvaluatorConfig::default() }
}

fn request(scenario: &str, parameters: EvaluationParameters) -> EvaluateRequest {
    EvaluateRequest {
        scenario: scenario.to_string(),
        policies: vec!["nlp".to_string()],
        seed: 3,
        parameters: Some(parameters),
    }
}

fn tiny_trials() -> EvaluationParameters {
    EvaluationParameters {
        trials: Some(2),
        terrains: vec!["slope_course".to_string()],
        start_temperatures_c: vec![58.0],
        ..Default::default()
    }
}

/// Decodes a PNG: the expected size, and a good share of pixels drawn on the white background.
fn assert_png(bytes: &[u8], (width, height): (u32, u32)) {
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut pixels).unwrap();
    assert_eq!((info.width, info.height), (width, height));
    let drawn = pixels.chunks(3).filter(|pixel| pixel != &[255, 255, 255]).count();
    assert!(drawn > (width * height / 100) as usize, "{drawn} drawn pixels of {}", width * height);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn terrain_trials_stream_progress_end_with_the_tables_and_are_deterministic() {
    let served = serve(config()).await;
    let mut client = connect(&served).await;
    let mut seen = Vec::new();
    let first = client::evaluate(&mut client, request("terrain_trials", tiny_trials()), |progress| {
        seen.push((progress.done, progress.total))
    })
    .await
    .unwrap();
    assert_eq!(seen.last(), Some(&(2, 2)), "{seen:?}");
    assert!(seen.windows(2).all(|pair| pair[0].0 <= pair[1].0), "{seen:?}");
    let value: serde_json::Value = serde_json::from_str(&first.result_json).unwrap();
    let trials = value["reports"]["nlp"]["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 2);
    for trial in trials {
        let outcome = trial["outcome"].as_str().unwrap();
        assert!(["overheated", "failed", "stuck", "drifting", "success"].contains(&outcome), "{trial}");
        assert!(trial["peak_c"].as_f64().unwrap() >= 58.0, "{trial}");
    }
    assert!(first.tables_md.contains("Table II"), "{}", first.tables_md);
    assert!(first.tables_md.contains("| nlp | slope_course | 58 | 2 |"), "{}", first.tables_md);
    let names: Vec<&str> = first.files.iter().map(|file| file.name.as_str()).collect();
    assert_eq!(names, ["outcomes.png", "result.json", "tables.md", "trials.csv"]);
    let csv = String::from_utf8(first.files[3].content.clone()).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert_png(&first.files[0].content, (1400, 600));

    // Kept by id; and the same request gives the same numbers.
    let kept = client.get_result(GetResultRequest { id: first.id }).await.unwrap().into_inner();
    assert_eq!(kept, first);
    let second = client::evaluate(&mut client, request("terrain_trials", tiny_trials()), |_| {}).await.unwrap();
    assert_ne!(second.id, first.id);
    assert_eq!(second.result_json, first.result_json);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_scenario_runs_at_a_tiny_size() {
    let served = serve(config()).await;
    let mut client = connect(&served).await;
    let walk = EvaluationParameters { robots: Some(2), duration_s: Some(3.0), ..Default::default() };
    let long = EvaluationParameters { robots: Some(2), duration_s: Some(3.0), ..Default::default() };
    let steps = EvaluationParameters {
        robots: Some(2),
        duration_s: Some(1.0),
        start_temperatures_c: vec![30.0],
        ..Default::default()
    };
    let course = EvaluationParameters {
        robots: Some(2),
        course_length_m: Some(6.0),
        duration_s: Some(4.0),
        ..Default::default()
    };
    for (scenario, parameters, file, plot) in [
        ("walk", walk, "walk.csv", None),
        ("long_course", course, "course_robots.csv", Some(("course_hottest.png", (1100, 600)))),
        ("long_horizon", long, "robots.csv", Some(("long_horizon.png", (900, 650)))),
        ("step_commands", steps, "step_responses.csv", Some(("step_commands.png", (1500, 380)))),
    ] {
        let result = client::evaluate(&mut client, request(scenario, parameters), |_| {}).await.unwrap();
        assert_eq!(result.scenario, scenario);
        assert!(result.files.iter().any(|found| found.name == file), "{scenario}");
        if let Some((name, size)) = plot {
            let png = result.files.iter().find(|found| found.name == name).unwrap_or_else(|| panic!("{name}"));
            assert_png(&png.content, size);
        }
        let value: serde_json::Value = serde_json::from_str(&result.result_json).unwrap();
        assert!(value["reports"]["nlp"].is_object(), "{scenario}: {value}");
        assert!(result.tables_md.starts_with("## "), "{scenario}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_their_status_naming_the_field_and_the_server_keeps_serving() {
    let served = serve(config()).await;
    let mut client = connect(&served).await;
    let cases: Vec<(EvaluateRequest, Code, &str)> = vec![
        (request("dance", tiny_trials()), Code::NotFound, "scenario"),
        (
            EvaluateRequest { policies: vec!["no-such-policy".into()], ..request("terrain_trials", tiny_trials()) },
            Code::NotFound,
            "no-such-policy",
        ),
        (
            EvaluateRequest { policies: vec!["/etc".into()], ..request("terrain_trials", tiny_trials()) },
            Code::NotFound,
            "/etc",
        ),
        (
            EvaluateRequest { policies: vec![], ..request("walk", Default::default()) },
            Code::InvalidArgument,
            "policies",
        ),
        (
            request("walk", EvaluationParameters { robots: Some(0), ..Default::default() }),
            Code::InvalidArgument,
            "robots",
        ),
        (
            request("walk", EvaluationParameters { robots: Some(100_000), ..Default::default() }),
            Code::InvalidArgument,
            "robots",
        ),
        (
            request("long_horizon", EvaluationParameters { duration_s: Some(-1.0), ..Default::default() }),
            Code::InvalidArgument,
            "duration_s",
        ),
        (
            request("long_course", EvaluationParameters { course_length_m: Some(-5.0), ..Default::default() }),
            Code::InvalidArgument,
            "course_length_m",
        ),
        (
            request("terrain_trials", EvaluationParameters { start_temperatures_c: vec![95.0], ..tiny_trials() }),
            Code::InvalidArgument,
            "start_temperatures_c",
        ),
        (
            request("walk", EvaluationParameters { motor_c: Some(-30.0), ..Default::default() }),
            Code::InvalidArgument,
            "motor_c",
        ),
        (
            request("terrain_trials", EvaluationParameters { terrains: vec!["lava".into()], ..tiny_trials() }),
            Code::InvalidArgument,
            "terrains",
        ),
        (
            request("terrain_trials", EvaluationParameters { terrains: vec!["flat".into()], ..tiny_trials() }),
            Code::InvalidArgument,
            "terrains",
        ),
        (
            request("terrain_trials", EvaluationParameters { steering: Some("wander".into()), ..tiny_trials() }),
            Code::InvalidArgument,
            "steering",
        ),
        (
            // Built without replays: refused before any work; with them, 9 robots is past the bound.
            request("walk", EvaluationParameters { replay_robots: Some(9), ..Default::default() }),
            if cfg!(feature = "replay") { Code::InvalidArgument } else { Code::FailedPrecondition },
            "replay_robots",
        ),
    ];
    for (bad, code, field) in cases {
        let status = client::evaluate(&mut client, bad.clone(), |_| {}).await.unwrap_err();
        let client::ClientError::Status(status) = status else { panic!("{bad:?}: {status}") };
        assert_eq!(status.code(), code, "{bad:?}: {}", status.message());
        assert!(status.message().contains(field), "{bad:?}: {}", status.message());
    }
    assert_eq!(client.get_result(GetResultRequest { id: 999 }).await.unwrap_err().code(), Code::NotFound);
    assert_eq!(client.cancel(CancelRequest { id: 999 }).await.unwrap_err().code(), Code::NotFound);
    let policies = client::list_policies(&mut client).await.unwrap();
    assert_eq!(
        policies.iter().map(|policy| policy.name.as_str()).collect::<Vec<_>>(),
        ["default", "nlp", "ours", "mtp", "nlp-frictionless"]
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_checkpoint_whose_checksum_fails_is_a_failed_precondition() {
    let root = std::env::temp_dir().join(format!("thermoloco-evaluator-checksum-{}", std::process::id()));
    let folder = root.join("broken");
    std::fs::create_dir_all(&folder).unwrap();
    let shipped = thermoloco_core::policies::load(std::path::Path::new("nlp")).unwrap();
    thermoloco_core::checkpoint::export_policy(&shipped, &folder).unwrap();
    let weights = folder.join("weights.safetensors");
    let mut bytes = std::fs::read(&weights).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0xff;
    std::fs::write(&weights, bytes).unwrap();
    let served = serve(EvaluatorConfig { catalog: Catalog::new(Some(root.clone())), ..config() }).await;
    let mut client = connect(&served).await;
    let listed = client::list_policies(&mut client).await.unwrap();
    assert!(listed.iter().any(|policy| policy.name == "broken" && policy.stage == "nominal"), "{listed:?}");
    let bad = EvaluateRequest { policies: vec!["broken".into()], ..request("terrain_trials", tiny_trials()) };
    let Err(client::ClientError::Status(status)) = client::evaluate(&mut client, bad, |_| {}).await else {
        panic!("a corrupted checkpoint was evaluated");
    };
    assert_eq!(status.code(), Code::FailedPrecondition, "{}", status.message());
    assert!(status.message().contains("checksum"), "{}", status.message());
    let _ = std::fs::remove_dir_all(root);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn calls_without_the_token_are_unauthenticated_on_every_method() {
    let served = serve(config()).await;
    let mut stranger = client::connect(&served.url, "wrong-token", None).await.unwrap();
    let codes = [
        client::list_policies(&mut stranger).await.map(|_| ()).map_err(|error| match error {
            client::ClientError::Status(status) => status.code(),
            other => panic!("{other}"),
        }),
        stranger.evaluate(request("walk", Default::default())).await.map(|_| ()).map_err(|status| status.code()),
        stranger.get_result(GetResultRequest { id: 1 }).await.map(|_| ()).map_err(|status| status.code()),
        stranger.cancel(CancelRequest { id: 1 }).await.map(|_| ()).map_err(|status| status.code()),
    ];
    for code in codes {
        assert_eq!(code, Err(Code::Unauthenticated));
    }
}

/// A long terrain-trials request (it runs until cancelled).
fn long_trials() -> EvaluateRequest {
    request("terrain_trials", EvaluationParameters { trials: Some(64), ..Default::default() })
}

/// Waits for the evaluator to take a new evaluation again (its slot freed).
async fn wait_for_a_free_slot(client: &mut Client) {
    for _ in 0..200 {
        let mut stream = match client
            .evaluate(request(
                "walk",
                EvaluationParameters { robots: Some(1), duration_s: Some(0.1), ..Default::default() },
            ))
            .await
        {
            Ok(stream) => stream.into_inner(),
            Err(status) => {
                assert_eq!(status.code(), Code::ResourceExhausted, "{}", status.message());
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        while let Some(message) = stream.message().await.unwrap() {
            if message.result.is_some() {
                return;
            }
        }
    }
    panic!("the slot was never freed");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn past_the_limit_a_call_is_refused_and_cancel_or_a_gone_client_frees_the_slot() {
    let served = serve(config()).await;
    let mut client = connect(&served).await;
    // One slot: a running evaluation holds it.
    let mut running = client.evaluate(long_trials()).await.unwrap().into_inner();
    let first = running.message().await.unwrap().unwrap();
    let refused = client.evaluate(long_trials()).await.unwrap_err();
    assert_eq!(refused.code(), Code::ResourceExhausted, "{}", refused.message());
    // Cancelled: its stream ends with CANCELLED and the slot is free again.
    assert!(client.cancel(CancelRequest { id: first.id }).await.unwrap().into_inner().cancelled);
    let ended = loop {
        match running.message().await {
            Ok(Some(_)) => continue,
            Ok(None) => panic!("the stream ended without a status"),
            Err(status) => break status,
        }
    };
    assert_eq!(ended.code(), Code::Cancelled, "{}", ended.message());
    wait_for_a_free_slot(&mut client).await;
    // A client that goes away mid-stream cancels its evaluation.
    let mut gone = connect(&served).await;
    let mut stream = gone.evaluate(long_trials()).await.unwrap().into_inner();
    let _ = stream.message().await.unwrap();
    drop(stream);
    drop(gone);
    wait_for_a_free_slot(&mut client).await;
}
