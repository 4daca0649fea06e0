//! `thermoloco-actor`: simulates envs and streams their rollouts to a learner over gRPC.
//! No libtorch: the policy runs as a pure-Rust forward pass of the weights the learner broadcasts.

use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use thermoloco_actor::client::{self, ActorOptions, ClientTls};

/// An actor process of a thermoloco cluster.
#[derive(Parser, Debug)]
#[command(name = "thermoloco-actor", version, about)]
struct Args {
    /// Learner URL, e.g. http://learner:50051.
    #[arg(long, env = "THERMOLOCO_LEARNER")]
    learner: String,
    /// Bearer token (shared secret); or THERMOLOCO_TOKEN.
    #[arg(long, env = "THERMOLOCO_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// File holding the token (a Docker secret, say).
    #[arg(long, env = "THERMOLOCO_TOKEN_FILE")]
    token_file: Option<std::path::PathBuf>,
    /// Envs this actor runs.
    #[arg(long, default_value_t = 128)]
    envs: usize,
    /// Threads stepping the envs (0: every core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Name in the learner's logs (default: the host name).
    #[arg(long)]
    name: Option<String>,
    /// Longest wait between reconnection attempts, s.
    #[arg(long, default_value_t = 5.0)]
    max_backoff_s: f64,
    /// PEM certificate to trust for an `https://` learner (its CA, or its self-signed certificate).
    #[arg(long, env = "THERMOLOCO_TLS_CA")]
    tls_ca: Option<std::path::PathBuf>,
    /// Name the learner's certificate is issued for (default: the URL's host).
    #[arg(long)]
    tls_domain: Option<String>,
}

fn tls(args: &Args) -> anyhow::Result<Option<ClientTls>> {
    let https = args.learner.starts_with("https://");
    match (&args.tls_ca, https) {
        (None, false) if args.tls_domain.is_some() => anyhow::bail!("--tls-domain needs an https:// --learner url"),
        (None, false) => Ok(None),
        (None, true) => anyhow::bail!("an https:// --learner url needs --tls-ca (the certificate to trust)"),
        (Some(_), false) => anyhow::bail!("--tls-ca needs an https:// --learner url"),
        (Some(path), true) => {
            let ca_pem = std::fs::read(path).with_context(|| format!("cannot read --tls-ca {}", path.display()))?;
            Ok(Some(ClientTls { ca_pem, domain: args.tls_domain.clone() }))
        }
    }
}

fn token(args: &Args) -> anyhow::Result<String> {
    if let Some(path) = &args.token_file {
        return thermoloco_proto::transport::read_token_file(path)
            .with_context(|| format!("cannot read --token-file {}", path.display()));
    }
    args.token.clone().context("no token: give --token, THERMOLOCO_TOKEN or --token-file")
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    if args.envs == 0 {
        anyhow::bail!("--envs must be at least 1");
    }
    if !(args.max_backoff_s.is_finite() && args.max_backoff_s > 0.0) {
        anyhow::bail!("--max-backoff-s must be positive");
    }
    let threads = if args.threads > 0 {
        args.threads
    } else {
        std::thread::available_parallelism().map_or(1, |count| count.get())
    };
    let options = ActorOptions {
        learner_url: args.learner.clone(),
        token: token(&args)?,
        name: args.name.clone().unwrap_or_else(|| std::env::var("HOSTNAME").unwrap_or_else(|_| "actor".into())),
        num_envs: args.envs,
        threads,
        max_backoff: Duration::from_secs_f64(args.max_backoff_s),
        tls: tls(&args)?,
    };
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    runtime.block_on(async move {
        let (stop, stopped) = tokio::sync::watch::channel(false);
        tokio::spawn(async move {
            let mut terminate = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
                .expect("a SIGTERM handler installs");
            tokio::select! {
                _ = terminate.recv() => {}
                _ = tokio::signal::ctrl_c() => {}
            }
            tracing::info!("shutting down after the rollout in progress");
            let _ = stop.send(true);
        });
        client::run(options, stopped).await
    })?;
    Ok(())
}
