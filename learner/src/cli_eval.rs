//! `thermoloco eval`: every scenario runs through the Evaluator gRPC service, on `--server` or on
//! an evaluator this process starts on loopback (so local and remote runs share one code path);
//! `eval sweep` checks a run's checkpoints in process.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::Subcommand;
use thermoloco_eval::catalog::Catalog;
use thermoloco_eval::client::{self, LoopbackEvaluator};
use thermoloco_eval::service::{write_result_folder, EvaluatorConfig};
use thermoloco_proto::transport::{read_token_file, ClientTls};
use thermoloco_proto::v1::{EvaluateRequest, EvaluationResult};

use crate::cli_eval_args::{CourseArgs, LongHorizonArgs, OutputArgs, ServerArgs, StepArgs, TrialsArgs, WalkArgs};

/// `thermoloco eval`: evaluations of trained policies.
#[derive(Subcommand, Debug)]
pub(crate) enum EvalCommand {
    /// The walking check: robots standing on flat ground, commanded forward for 20 s.
    Walk(WalkArgs),
    /// The walking check on a run's checkpoints, oldest first, up to the first that passes: when a
    /// run first walked (wall time, samples).
    Sweep(crate::cli_eval_args::SweepArgs),
    /// The paper's long-horizon walk (Fig. 5): 800 s on nearly flat ground from 20 C motors, the
    /// training randomisation, new commands every 30 s; when each robot's first motor passes 60 C.
    LongHorizon(LongHorizonArgs),
    /// Step commands (Fig. 6): from standing, simultaneous steps in vx, vy and yaw at 30 and 58 C.
    StepCommands(StepArgs),
    /// Terrain traversal trials (Fig. 7, Table II): stairs and slope courses, 3 kg, 1 m/s, from 30, 50, 58 C.
    TerrainTrials(TrialsArgs),
    /// The long course (Fig. 8): 650 m of flat, rough, slope and stairs ground up and down, 3 kg,
    /// 1 m/s with a heading controller, torque cut above 60 C; overheats, falls, the residual's RMS.
    LongCourse(CourseArgs),
    /// The policies an evaluator can evaluate.
    Policies(ServerArgs),
}

/// Runs one `eval` command.
pub(crate) fn run(command: EvalCommand) -> anyhow::Result<()> {
    match command {
        EvalCommand::Sweep(args) => crate::cli_eval_args::eval_sweep(&args),
        EvalCommand::Policies(server) => list_policies(&server),
        EvalCommand::Walk(args) => {
            let result = evaluate(&args.output, args.request())?;
            let report = single_report(&result)?;
            crate::write_report(&report, args.output.json.as_deref())
        }
        EvalCommand::LongHorizon(args) => {
            let result = evaluate(&args.output, args.request())?;
            println!("{}", result.tables_md);
            write_json(&single_report(&result)?, args.output.json.as_deref())
        }
        EvalCommand::StepCommands(args) => finish(evaluate(&args.output, args.request()?)?, &args.output),
        EvalCommand::TerrainTrials(args) => finish(evaluate(&args.output, args.request()?)?, &args.output),
        EvalCommand::LongCourse(args) => finish(evaluate(&args.output, args.request())?, &args.output),
    }
}

/// Prints the tables and writes the whole result as JSON when asked.
fn finish(result: EvaluationResult, output: &OutputArgs) -> anyhow::Result<()> {
    println!("{}", result.tables_md);
    let value: serde_json::Value = serde_json::from_str(&result.result_json)?;
    write_json(&value, output.json.as_deref())
}

fn write_json(value: &serde_json::Value, json: Option<&Path>) -> anyhow::Result<()> {
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(value)?;
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// The one policy's report of a single-policy result (what `eval walk --json` always wrote).
fn single_report(result: &EvaluationResult) -> anyhow::Result<serde_json::Value> {
    let value: serde_json::Value = serde_json::from_str(&result.result_json)?;
    let name = result.policies.first().context("the result names no policy")?;
    Ok(value["reports"][name].clone())
}

/// The TLS a client trusts from `--tls-ca`.
fn client_tls(server: &ServerArgs) -> anyhow::Result<Option<ClientTls>> {
    let Some(path) = &server.tls_ca else { return Ok(None) };
    let ca_pem = std::fs::read(path).with_context(|| format!("cannot read --tls-ca {}", path.display()))?;
    Ok(Some(ClientTls { ca_pem, domain: server.tls_domain.clone() }))
}

fn server_token(server: &ServerArgs) -> anyhow::Result<String> {
    if let Some(path) = &server.token_file {
        return read_token_file(path).with_context(|| format!("cannot read --token-file {}", path.display()));
    }
    server.token.clone().context("--server needs a token: --token, THERMOLOCO_TOKEN or --token-file")
}

/// A loopback evaluator's catalog: the embedded policies and the paths the user named.
fn local_catalog(policies: &[String]) -> anyhow::Result<Catalog> {
    let mut catalog = Catalog::new(None);
    for name in policies {
        if thermoloco_core::policies::names().any(|shipped| shipped == name) {
            continue;
        }
        let path = Path::new(name);
        if !path.join("meta.json").is_file() {
            let shipped: Vec<&str> = thermoloco_core::policies::names().collect();
            bail!("--policy `{name}` is neither a shipped policy ({}) nor a checkpoint folder", shipped.join(", "));
        }
        catalog = catalog.with_folder(name, path);
    }
    Ok(catalog)
}

/// A client of `--server`, or of an evaluator started on loopback for `policies` (returned to be stopped).
async fn connect(
    server: &ServerArgs,
    policies: &[String],
) -> anyhow::Result<(client::Client, Option<LoopbackEvaluator>)> {
    let Some(url) = &server.server else {
        let config = EvaluatorConfig { catalog: local_catalog(policies)?, ..EvaluatorConfig::default() };
        let loopback = LoopbackEvaluator::start(config).await.context("cannot start a loopback evaluator")?;
        let connected = client::connect(&loopback.url, &loopback.token, None).await?;
        return Ok((connected, Some(loopback)));
    };
    let connected = client::connect(url, &server_token(server)?, client_tls(server)?.as_ref()).await?;
    Ok((connected, None))
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?)
}

/// Runs `request` on `--server`, or on a loopback evaluator; writes the results folder.
fn evaluate(output: &OutputArgs, mut request: EvaluateRequest) -> anyhow::Result<EvaluationResult> {
    if output.record.is_some() {
        request.parameters.get_or_insert_with(Default::default).replay_robots = Some(output.record_robots);
    }
    let result = runtime()?.block_on(async {
        let (mut connected, loopback) = connect(&output.server, &request.policies).await?;
        let bar = crate::progress::Bar::new(&request.scenario);
        let result = client::evaluate(&mut connected, request, |progress| bar.update(progress)).await;
        bar.finish();
        if let Some(loopback) = loopback {
            loopback.stop().await;
        }
        anyhow::Ok(result?)
    })?;
    let folder = output
        .out
        .as_deref()
        .map_or_else(|| PathBuf::from(format!("eval-results/{:06}-{}", result.id, result.scenario)), Path::to_path_buf);
    write_result_folder(&folder, &result).with_context(|| format!("cannot write {}", folder.display()))?;
    eprintln!("results in {}", folder.display());
    if let Some(path) = &output.record {
        let replay =
            result.files.iter().find(|file| file.name == "replay.rrd").context("the result carries no replay")?;
        std::fs::write(path, &replay.content).with_context(|| format!("cannot write --record {}", path.display()))?;
        eprintln!("replay in {} (open it with `rerun {}`)", path.display(), path.display());
    }
    Ok(result)
}

fn list_policies(server: &ServerArgs) -> anyhow::Result<()> {
    let policies = runtime()?.block_on(async {
        let (mut connected, loopback) = connect(server, &[]).await?;
        let policies = client::list_policies(&mut connected).await;
        if let Some(loopback) = loopback {
            loopback.stop().await;
        }
        anyhow::Ok(policies?)
    })?;
    println!("| name | stage | iteration | samples | sha256 | provenance |\n|---|---|---|---|---|---|");
    for policy in policies {
        println!(
            "| {} | {} | {} | {} | {} | {} |",
            policy.name,
            policy.stage,
            policy.iteration,
            policy.samples,
            &policy.weights_sha256[..policy.weights_sha256.len().min(12)],
            policy.provenance
        );
    }
    Ok(())
}
