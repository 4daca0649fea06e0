//! `thermoloco train` and `thermoloco learner`: the configuration from the command line, then the
//! pipeline with its rollouts from actors over gRPC. `train` also starts local actors sized to the
//! machine's cores on loopback (single-machine mode is the cluster's code path); `learner` waits for
//! remote ones.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context};
use rand::Rng;
use thermoloco_actor::client::{self, ActorOptions};
use thermoloco_core::TrainConfig;
use thermoloco_service::server::{self, ServerTls};
use thermoloco_service::HubSlot;
use thermoloco_train::metrics::{prometheus, IterationLog};
use thermoloco_train::pipeline::{self, Rollouts, StageKind};
use thermoloco_train::Runner;

use crate::{StageArg, TrainArgs};

fn configure(args: &TrainArgs) -> anyhow::Result<TrainConfig> {
    let mut config = args.source.load()?;
    if let Some(run_dir) = &args.run_dir {
        config.run_dir = run_dir.clone();
    }
    if let Some(device) = args.device {
        config.device = device.name().to_string();
    }
    if let Some(envs) = args.envs {
        config.env.num_envs = envs;
    }
    if let Some(every) = args.checkpoint_every {
        config.checkpoint_every = every;
    }
    if let Some(keep) = args.keep_checkpoints {
        config.keep_checkpoints = keep;
    }
    config.validate()?;
    Ok(config)
}

fn token(args: &TrainArgs, required: bool) -> anyhow::Result<String> {
    if let Some(path) = &args.token_file {
        return thermoloco_proto::transport::read_token_file(path)
            .with_context(|| format!("cannot read --token-file {}", path.display()));
    }
    if let Some(token) = &args.token {
        return Ok(token.clone());
    }
    if required {
        bail!("the learner needs a token: --token, THERMOLOCO_TOKEN or --token-file");
    }
    let mut rng = rand::rng();
    Ok((0..32).map(|_| format!("{:x}", rng.random_range(0..16u8))).collect())
}

/// The stage (or `None` for the whole pipeline) the arguments ask for.
fn stage_kind(args: &TrainArgs) -> anyhow::Result<Option<StageKind>> {
    let kind = match args.stage {
        StageArg::All => return Ok(None),
        StageArg::Nominal => StageKind::Nominal,
        StageArg::Residual => StageKind::Residual,
        StageArg::Mtp if args.mtp_finetune => StageKind::MtpFinetune,
        StageArg::Mtp => StageKind::Mtp,
    };
    if args.mtp_finetune && kind != StageKind::MtpFinetune {
        bail!("--mtp-finetune needs --stage mtp");
    }
    Ok(Some(kind))
}

fn run_pipeline(args: &TrainArgs, config: &TrainConfig, rollouts: &Rollouts) -> anyhow::Result<()> {
    std::fs::create_dir_all(&config.run_dir).with_context(|| format!("cannot create {}", config.run_dir.display()))?;
    // The runner has recorded the iteration (Prometheus gauges, then metrics.jsonl) before this.
    let bar = crate::progress::TrainBar::new();
    let mut progress = |runner: &Runner, log: &IterationLog| {
        let total = args.iterations.unwrap_or_else(|| runner.config.stage_iterations());
        bar.update(runner.config.env.stage.name(), total, log);
    };
    let Some(kind) = stage_kind(args)? else {
        println!("training the pipeline (nominal, residual, mtp, mtp fine-tuning) in {}", config.run_dir.display());
        pipeline::run_all_with(config, rollouts, &mut progress)?;
        bar.finish();
        return Ok(());
    };
    let mut config = pipeline::stage_config(config, kind);
    if let Some(path) = &args.nominal {
        config.residual.nominal_checkpoint = Some(path.clone());
    }
    println!(
        "training {} stage: {} envs x {} steps = {} samples/iteration, run folder {}",
        config.env.stage.name(),
        config.env.num_envs,
        config.ppo.steps_per_env,
        config.samples_per_iteration(),
        config.run_dir.display()
    );
    let path = pipeline::run_stage_with(
        config,
        args.init_from.as_deref(),
        args.iterations,
        args.fresh,
        rollouts,
        &mut progress,
    )?;
    bar.finish();
    println!("final checkpoint {}", path.display());
    Ok(())
}

/// Local actors for this machine: one per 8 cores, the envs and threads split evenly.
fn local_actors(config: &TrainConfig, url: &str, token: &str) -> Vec<ActorOptions> {
    let cores = config.resolved_threads();
    let actors = (cores / 8).max(1);
    // Offer more envs than any stage has: the learner assigns what it trains.
    let offer = 1 << 24;
    (0..actors)
        .map(|index| ActorOptions {
            learner_url: url.to_string(),
            token: token.to_string(),
            name: format!("local-{index}"),
            num_envs: if index + 1 == actors { offer } else { config.env.num_envs.div_ceil(actors) },
            threads: (cores / actors).max(1),
            max_backoff: Duration::from_secs(1),
            tls: None,
        })
        .collect()
}

/// The learner's TLS identity from `--tls-cert` and `--tls-key`, checked before anything is served.
pub fn server_tls(certificate: Option<&Path>, key: Option<&Path>) -> anyhow::Result<Option<ServerTls>> {
    let (Some(certificate), Some(key)) = (certificate, key) else {
        return Ok(None);
    };
    let read =
        |path: &Path, flag: &str| std::fs::read(path).with_context(|| format!("cannot read {flag} {}", path.display()));
    let tls = ServerTls { certificate_pem: read(certificate, "--tls-cert")?, key_pem: read(key, "--tls-key")? };
    tls.check().map_err(|error| anyhow::anyhow!("--tls-cert / --tls-key: {error:?}"))?;
    Ok(Some(tls))
}

/// Trains with rollouts over gRPC: on `listen` for remote actors (`thermoloco learner`), or on a
/// loopback port with local actors (`thermoloco train`); `--in-process` skips the transport.
pub fn train(args: TrainArgs, listen: Option<String>, tls: Option<ServerTls>) -> anyhow::Result<()> {
    let config = configure(&args)?;
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    if let Some(address) = args.metrics_listen {
        let endpoint = runtime.block_on(async { prometheus::serve(address) })?;
        runtime.spawn(endpoint);
        println!("metrics on http://{address}/metrics");
    }
    if args.in_process {
        return run_pipeline(&args, &config, &Rollouts::InProcess);
    }
    let token = token(&args, listen.is_some())?;
    let address = listen.clone().unwrap_or_else(|| "127.0.0.1:0".into());
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind(&address))
        .with_context(|| format!("cannot listen on {address}"))?;
    let bound = listener.local_addr()?;
    println!("learner listening on {bound}");
    let slot = Arc::new(HubSlot::default());
    let (stop, stopped) = tokio::sync::watch::channel(false);
    let mut server_stop = stopped.clone();
    // The Evaluator beside the Learner: the run's own checkpoints (`latest`) and the shipped policies,
    // one evaluation at a time on one thread, so that training keeps the cores.
    let evaluator = thermoloco_eval::service::EvaluatorService::new(thermoloco_eval::service::EvaluatorConfig {
        catalog: thermoloco_eval::catalog::Catalog::new(Some(config.run_dir.clone())),
        max_running: 1,
        threads: 1,
        ..Default::default()
    });
    let server = runtime.spawn(server::serve_with_evaluator(
        listener,
        slot.clone(),
        token.clone(),
        tls,
        config.remote.max_message_bytes,
        Some(evaluator),
        async move {
            let _ = server_stop.wait_for(|stop| *stop).await;
        },
    ));
    let mut actors = Vec::new();
    if listen.is_none() {
        for options in local_actors(&config, &format!("http://{bound}"), &token) {
            actors.push(runtime.spawn(client::run(options, stopped.clone())));
        }
    }
    let result = run_pipeline(&args, &config, &Rollouts::Remote(slot));
    let _ = stop.send(true);
    runtime.block_on(async {
        for actor in actors {
            let _ = tokio::time::timeout(Duration::from_secs(5), actor).await;
        }
        let _ = tokio::time::timeout(Duration::from_secs(5), server).await;
    });
    runtime.shutdown_timeout(Duration::from_secs(1));
    result
}
