//! The Evaluator gRPC service: a thin shell over the scenarios. Requests are checked (scenario,
//! parameters, policies and their checksums) before any work; at most `max_running` evaluations
//! run at once, each on a blocking thread; progress streams back and the result is kept by id.
//! Every error maps to its status in [`status`].

use std::collections::{HashMap, VecDeque};
use std::future::Future;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use thermoloco_core::CoreError;
use thermoloco_proto::transport::{self, BearerCheck, ServerTls};
use thermoloco_proto::v1::evaluator_server::{Evaluator, EvaluatorServer};
use thermoloco_proto::v1::{
    CancelReply, CancelRequest, EvaluateProgress, EvaluateRequest, EvaluationResult, GetResultRequest,
    ListPoliciesReply, ListPoliciesRequest, PolicyInfo, ResultFile,
};
use tokio::sync::mpsc;
use tokio_stream::wrappers::{ReceiverStream, TcpListenerStream};
use tonic::service::interceptor::InterceptedService;
use tonic::{Request, Response, Status};

use crate::catalog::Catalog;
use crate::error::{invalid, EvalError};
use crate::scenario::{self, Control, Limits, Parameters, Scenario};

/// The status an evaluation error is answered with.
pub fn status(error: &EvalError) -> Status {
    let message = error.to_string();
    match error {
        EvalError::InvalidParameter { .. } => Status::invalid_argument(message),
        EvalError::NotFound { .. } => Status::not_found(message),
        EvalError::Cancelled => Status::cancelled(message),
        EvalError::Busy(_) => Status::resource_exhausted(message),
        EvalError::Core(CoreError::Checkpoint { .. }) => Status::failed_precondition(message),
        EvalError::ReplayUnavailable => Status::failed_precondition(message),
        EvalError::Core(_) | EvalError::Actor(_) | EvalError::Env(_) | EvalError::Replay(_) => {
            Status::internal(message)
        }
    }
}

/// What the evaluator serves with.
#[derive(Debug, Clone)]
pub struct EvaluatorConfig {
    /// The policies it can evaluate.
    pub catalog: Catalog,
    /// Limits on a request's sizes.
    pub limits: Limits,
    /// Most evaluations running at once; past that a request gets RESOURCE_EXHAUSTED.
    pub max_running: usize,
    /// Threads of each evaluation's envs.
    pub threads: usize,
    /// Most policies one request compares.
    pub max_policies: usize,
    /// Finished results kept for GetResult (the oldest are dropped first).
    pub kept_results: usize,
    /// Where each result's folder is written (`<dir>/<id>-<scenario>/`), when set.
    pub results_dir: Option<std::path::PathBuf>,
}

impl Default for EvaluatorConfig {
    fn default() -> Self {
        Self {
            catalog: Catalog::default(),
            limits: Limits::default(),
            max_running: 2,
            threads: std::thread::available_parallelism().map_or(1, |count| count.get()),
            max_policies: 8,
            kept_results: 64,
            results_dir: None,
        }
    }
}

/// The Evaluator service's state.
pub struct EvaluatorService {
    config: EvaluatorConfig,
    /// Cancel flags of the running evaluations, by id.
    running: Mutex<HashMap<u64, Arc<AtomicBool>>>,
    /// Finished results, oldest first.
    results: Mutex<VecDeque<EvaluationResult>>,
    next_id: AtomicU64,
}

fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Frees an evaluation's slot when its thread ends, however it ends.
struct SlotGuard {
    service: Arc<EvaluatorService>,
    id: u64,
}

impl Drop for SlotGuard {
    fn drop(&mut self) {
        lock(&self.service.running).remove(&self.id);
    }
}

/// A request's parameters in the scenarios' terms.
pub fn parameters_of(request: &EvaluateRequest) -> Parameters {
    let given = request.parameters.clone().unwrap_or_default();
    Parameters {
        robots: given.robots,
        speed: given.speed,
        duration_s: given.duration_s,
        motor_c: given.motor_c,
        start_temperatures_c: given.start_temperatures_c,
        trials: given.trials,
        terrains: given.terrains,
        payload_kg: given.payload_kg,
        command_interval_s: given.command_interval_s,
        spawn_height_m: given.spawn_height_m,
        max_lin_vel_x: given.max_lin_vel_x,
        max_lin_vel_y: given.max_lin_vel_y,
        max_ang_vel_yaw: given.max_ang_vel_yaw,
        course_length_m: given.course_length_m,
        steering: given.steering,
    }
}

/// Everything a started evaluation runs with.
struct Job {
    id: u64,
    scenario: Scenario,
    policies: Vec<(String, thermoloco_actor::ActingPolicy, thermoloco_core::TrainConfig)>,
    cancelled: Arc<AtomicBool>,
    sender: mpsc::Sender<Result<EvaluateProgress, Status>>,
    /// Robots per run to record into `replay.rrd`, when a replay was asked.
    #[cfg_attr(not(feature = "replay"), allow(dead_code))]
    replay_robots: Option<u32>,
}

/// Checks a request's `replay_robots` against this build and the bound.
fn check_replay(replay_robots: Option<u32>) -> Result<Option<u32>, EvalError> {
    let Some(robots) = replay_robots else { return Ok(None) };
    if !cfg!(feature = "replay") {
        return Err(EvalError::ReplayUnavailable);
    }
    if robots == 0 || robots > MAX_REPLAY_ROBOTS {
        return Err(invalid("parameters.replay_robots", format!("must be 1 to {MAX_REPLAY_ROBOTS}, got {robots}")));
    }
    Ok(Some(robots))
}

/// Most robots per run a replay records.
pub const MAX_REPLAY_ROBOTS: u32 = 8;

impl EvaluatorService {
    /// A service evaluating with `config`.
    pub fn new(config: EvaluatorConfig) -> Arc<Self> {
        Arc::new(Self {
            config,
            running: Mutex::new(HashMap::new()),
            results: Mutex::new(VecDeque::new()),
            next_id: AtomicU64::new(1),
        })
    }

    /// Checks a request and loads its policies (blocking: reads and verifies checkpoints).
    fn prepare(&self, request: &EvaluateRequest) -> Result<(Scenario, Vec<String>, Option<u32>), EvalError> {
        let scenario =
            Scenario::from_request(&request.scenario, &parameters_of(request), request.seed, &self.config.limits)?;
        let replay_robots = check_replay(request.parameters.as_ref().and_then(|parameters| parameters.replay_robots))?;
        if request.policies.is_empty() || request.policies.len() > self.config.max_policies {
            return Err(invalid("policies", format!("give 1 to {} policies", self.config.max_policies)));
        }
        let mut seen = std::collections::BTreeSet::new();
        for name in &request.policies {
            if !seen.insert(name) {
                return Err(invalid("policies", format!("`{name}` is given twice")));
            }
        }
        Ok((scenario, request.policies.clone(), replay_robots))
    }

    /// Takes a slot, or [`EvalError::Busy`].
    fn take_slot(self: &Arc<Self>) -> Result<(u64, Arc<AtomicBool>, SlotGuard), EvalError> {
        let mut running = lock(&self.running);
        if running.len() >= self.config.max_running {
            return Err(EvalError::Busy(running.len()));
        }
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let cancelled = Arc::new(AtomicBool::new(false));
        running.insert(id, cancelled.clone());
        Ok((id, cancelled, SlotGuard { service: self.clone(), id }))
    }

    /// Runs a job on the calling (blocking) thread and sends its progress and result; the slot is
    /// freed before the last message, so a client's next call never finds its own evaluation still
    /// holding it.
    fn run_job(&self, job: Job, slot: SlotGuard) {
        let total = job.scenario.units_per_policy() * job.policies.len() as u64;
        let sender = job.sender.clone();
        let is_cancelled = || job.cancelled.load(Ordering::Relaxed) || sender.is_closed();
        let mut done = 0u64;
        let mut last_sent = Instant::now();
        let mut reports = Vec::new();
        #[cfg(feature = "replay")]
        let replay = match job.replay_robots.map(crate::replay::Replay::new).transpose() {
            Ok(replay) => replay,
            Err(error) => {
                drop(slot);
                let _ = sender.blocking_send(Err(status(&error)));
                return;
            }
        };
        for (name, policy, trained) in &job.policies {
            let message = format!("{} on {name}", job.scenario.name());
            let mut progress = |units: u64| {
                done += units;
                if last_sent.elapsed() >= Duration::from_millis(200) || done == total {
                    last_sent = Instant::now();
                    // A full channel drops a progress line rather than stall the evaluation.
                    let _ = sender.try_send(Ok(EvaluateProgress {
                        id: job.id,
                        done,
                        total,
                        message: message.clone(),
                        result: None,
                    }));
                }
            };
            let control = Control::new(self.config.threads, &is_cancelled, &mut progress);
            #[cfg(feature = "replay")]
            let control = match &replay {
                Some(replay) => control.with_replay(replay, name),
                None => control,
            };
            let mut control = control;
            match scenario::run_policy(&job.scenario, policy, trained, &mut control) {
                Ok(report) => reports.push((name.clone(), report)),
                Err(error) => {
                    tracing::info!(id = job.id, %error, "evaluation ended early");
                    drop(slot);
                    let _ = sender.blocking_send(Err(status(&error)));
                    return;
                }
            }
        }
        let assembled = scenario::assemble(&job.scenario, &reports);
        #[cfg(feature = "replay")]
        let assembled = assembled.and_then(|mut evaluation| {
            if let Some(replay) = replay {
                evaluation.files.insert("replay.rrd".to_string(), replay.finish()?);
            }
            Ok(evaluation)
        });
        let result = assembled.map(|evaluation| EvaluationResult {
            id: job.id,
            scenario: job.scenario.name().to_string(),
            policies: reports.iter().map(|(name, _)| name.clone()).collect(),
            result_json: evaluation.result_json,
            tables_md: evaluation.tables_md,
            files: evaluation.files.into_iter().map(|(name, content)| ResultFile { name, content }).collect(),
        });
        let result = match result {
            Ok(result) => result,
            Err(error) => {
                drop(slot);
                let _ = sender.blocking_send(Err(status(&error)));
                return;
            }
        };
        self.write_folder(&result);
        {
            let mut results = lock(&self.results);
            results.push_back(result.clone());
            while results.len() > self.config.kept_results {
                results.pop_front();
            }
        }
        tracing::info!(id = job.id, scenario = %result.scenario, "evaluation finished");
        drop(slot);
        let _ = sender.blocking_send(Ok(EvaluateProgress {
            id: job.id,
            done: total,
            total,
            message: "done".to_string(),
            result: Some(result),
        }));
    }

    /// Writes a result's folder under `results_dir` (a failure is logged, not fatal).
    fn write_folder(&self, result: &EvaluationResult) {
        let Some(root) = &self.config.results_dir else { return };
        let folder = root.join(format!("{:06}-{}", result.id, result.scenario));
        if let Err(error) = write_result_folder(&folder, result) {
            tracing::warn!(folder = %folder.display(), %error, "cannot write the results folder");
        }
    }
}

/// Writes every file of `result` into `folder`.
pub fn write_result_folder(folder: &std::path::Path, result: &EvaluationResult) -> std::io::Result<()> {
    std::fs::create_dir_all(folder)?;
    for file in &result.files {
        let name = std::path::Path::new(&file.name);
        // File names come from the evaluator: plain names only, never a path.
        if name.components().count() != 1 || name.file_name().is_none() {
            return Err(std::io::Error::other(format!("bad result file name `{}`", file.name)));
        }
        std::fs::write(folder.join(name), &file.content)?;
    }
    Ok(())
}

/// The service handle tonic serves.
#[derive(Clone)]
pub struct EvaluatorHandle(pub Arc<EvaluatorService>);

#[tonic::async_trait]
impl Evaluator for EvaluatorHandle {
    async fn list_policies(&self, _: Request<ListPoliciesRequest>) -> Result<Response<ListPoliciesReply>, Status> {
        let service = self.0.clone();
        let entries = tokio::task::spawn_blocking(move || service.config.catalog.list())
            .await
            .map_err(|error| Status::internal(format!("listing failed: {error}")))?;
        let policies = entries
            .into_iter()
            .map(|entry| PolicyInfo {
                name: entry.name,
                stage: entry.stage,
                iteration: entry.iteration,
                samples: entry.samples,
                provenance: entry.provenance,
                weights_sha256: entry.weights_sha256,
                embedded: entry.embedded,
            })
            .collect();
        Ok(Response::new(ListPoliciesReply { policies }))
    }

    type EvaluateStream = ReceiverStream<Result<EvaluateProgress, Status>>;

    async fn evaluate(&self, request: Request<EvaluateRequest>) -> Result<Response<Self::EvaluateStream>, Status> {
        let service = self.0.clone();
        let request = request.into_inner();
        let (scenario, names, replay_robots) = service.prepare(&request).map_err(|error| status(&error))?;
        let loader = service.clone();
        let policies = tokio::task::spawn_blocking(move || {
            names
                .into_iter()
                .map(|name| loader.config.catalog.load(&name).map(|(policy, trained, _)| (name, policy, trained)))
                .collect::<Result<Vec<_>, EvalError>>()
        })
        .await
        .map_err(|error| Status::internal(format!("loading failed: {error}")))?
        .map_err(|error| status(&error))?;
        let (id, cancelled, guard) = service.take_slot().map_err(|error| status(&error))?;
        let (sender, receiver) = mpsc::channel(64);
        tracing::info!(id, scenario = scenario.name(), policies = policies.len(), "evaluation started");
        // The first message tells the client its id (to cancel it or fetch it again) at once.
        let total = scenario.units_per_policy() * policies.len() as u64;
        let started = EvaluateProgress { id, done: 0, total, message: "started".to_string(), result: None };
        let _ = sender.try_send(Ok(started));
        let job = Job { id, scenario, policies, cancelled, sender, replay_robots };
        tokio::task::spawn_blocking(move || service.run_job(job, guard));
        Ok(Response::new(ReceiverStream::new(receiver)))
    }

    async fn get_result(&self, request: Request<GetResultRequest>) -> Result<Response<EvaluationResult>, Status> {
        let id = request.get_ref().id;
        let results = lock(&self.0.results);
        match results.iter().find(|result| result.id == id) {
            Some(result) => Ok(Response::new(result.clone())),
            None => Err(status(&EvalError::NotFound { what: "evaluation id".to_string(), name: id.to_string() })),
        }
    }

    async fn cancel(&self, request: Request<CancelRequest>) -> Result<Response<CancelReply>, Status> {
        let id = request.get_ref().id;
        let running = lock(&self.0.running);
        let Some(flag) = running.get(&id) else {
            return Err(status(&EvalError::NotFound { what: "running evaluation".to_string(), name: id.to_string() }));
        };
        flag.store(true, Ordering::Relaxed);
        Ok(Response::new(CancelReply { cancelled: true }))
    }
}

/// The Evaluator service behind the bearer-token check, ready to add to a tonic server.
pub fn evaluator_server(
    service: Arc<EvaluatorService>,
    token: &str,
) -> InterceptedService<EvaluatorServer<EvaluatorHandle>, BearerCheck> {
    let server = EvaluatorServer::new(EvaluatorHandle(service)).max_encoding_message_size(256 * 1024 * 1024);
    InterceptedService::new(server, BearerCheck::new(token))
}

/// Serves the Evaluator service on `listener` until `shutdown` completes; every RPC needs `token`;
/// over TLS when `tls` is given.
pub async fn serve(
    listener: tokio::net::TcpListener,
    service: Arc<EvaluatorService>,
    token: String,
    tls: Option<ServerTls>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), tonic::transport::Error> {
    transport::server_builder(tls.as_ref())?
        .add_service(evaluator_server(service, &token))
        .serve_with_incoming_shutdown(TcpListenerStream::new(listener), shutdown)
        .await
}
