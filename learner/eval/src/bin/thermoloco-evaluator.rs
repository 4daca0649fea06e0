//! `thermoloco-evaluator`: serves the Evaluator gRPC service (the paper's evaluations of trained
//! policies) on the pure-Rust forward pass; no libtorch.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Parser;
use thermoloco_eval::catalog::Catalog;
use thermoloco_eval::scenario::Limits;
use thermoloco_eval::service::{self, EvaluatorConfig, EvaluatorService};
use thermoloco_proto::transport::{read_token_file, ServerTls};

/// An evaluator process: evaluates the embedded policies and the checkpoints under --policies.
#[derive(Parser, Debug)]
#[command(name = "thermoloco-evaluator", version, about)]
struct Args {
    /// Address to listen on.
    #[arg(long, default_value = "0.0.0.0:50052")]
    listen: String,
    /// Folder of checkpoints to offer (every folder with a meta.json under it; `latest` for a run's newest).
    #[arg(long)]
    policies: Option<PathBuf>,
    /// Bearer token clients must present; or THERMOLOCO_TOKEN.
    #[arg(long, env = "THERMOLOCO_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// File holding the token (a Docker secret, say).
    #[arg(long, env = "THERMOLOCO_TOKEN_FILE")]
    token_file: Option<PathBuf>,
    /// Most evaluations running at once (more get RESOURCE_EXHAUSTED).
    #[arg(long, default_value_t = 2)]
    max_running: usize,
    /// Most robots or trials in one run of a scenario.
    #[arg(long, default_value_t = 1024)]
    max_robots: usize,
    /// Threads of each evaluation's envs (0: every core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Write each result's folder here (`<id>-<scenario>/`).
    #[arg(long)]
    results_dir: Option<PathBuf>,
    /// PEM certificate chain to serve TLS with (with --tls-key).
    #[arg(long, requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// PEM private key of --tls-cert.
    #[arg(long, requires = "tls_cert")]
    tls_key: Option<PathBuf>,
}

fn token(args: &Args) -> anyhow::Result<String> {
    if let Some(path) = &args.token_file {
        return read_token_file(path).with_context(|| format!("cannot read --token-file {}", path.display()));
    }
    match &args.token {
        Some(token) if !token.is_empty() => Ok(token.clone()),
        _ => bail!("the evaluator needs a token: --token, THERMOLOCO_TOKEN or --token-file"),
    }
}

fn tls(args: &Args) -> anyhow::Result<Option<ServerTls>> {
    let (Some(cert), Some(key)) = (&args.tls_cert, &args.tls_key) else { return Ok(None) };
    let tls = ServerTls {
        certificate_pem: std::fs::read(cert).with_context(|| format!("cannot read --tls-cert {}", cert.display()))?,
        key_pem: std::fs::read(key).with_context(|| format!("cannot read --tls-key {}", key.display()))?,
    };
    tls.check().context("--tls-cert and --tls-key do not make a TLS identity")?;
    Ok(Some(tls))
}

fn config(args: &Args) -> anyhow::Result<EvaluatorConfig> {
    if args.max_running == 0 || args.max_robots == 0 {
        bail!("--max-running and --max-robots must be at least 1");
    }
    if let Some(folder) = &args.policies {
        if !folder.is_dir() {
            bail!("--policies {} is not a folder", folder.display());
        }
    }
    let cores = std::thread::available_parallelism().map_or(1, |count| count.get());
    Ok(EvaluatorConfig {
        catalog: Catalog::new(args.policies.clone()),
        limits: Limits { max_robots: args.max_robots, ..Limits::default() },
        max_running: args.max_running,
        threads: if args.threads == 0 { cores } else { args.threads },
        results_dir: args.results_dir.clone(),
        ..EvaluatorConfig::default()
    })
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    let (token, tls, config) = (token(&args)?, tls(&args)?, config(&args)?);
    let listener = tokio::net::TcpListener::bind(&args.listen)
        .await
        .with_context(|| format!("cannot listen on --listen {}", args.listen))?;
    println!("evaluator listening on {}", listener.local_addr()?);
    let mut terminate = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    let shutdown = async move {
        tokio::select! {
            _ = terminate.recv() => {}
            _ = tokio::signal::ctrl_c() => {}
        }
    };
    service::serve(listener, EvaluatorService::new(config), token, tls, shutdown).await?;
    Ok(())
}
