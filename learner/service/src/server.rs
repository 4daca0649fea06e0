//! The gRPC shell over the hub: bearer-token check, message caps, and one mapping of protocol
//! errors to statuses. Decoding and checking chunks runs on blocking threads, not the async ones.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

use prost::Message;
pub use thermoloco_proto::transport::{BearerCheck, ServerTls};
use thermoloco_proto::v1::learner_server::{Learner, LearnerServer};
use thermoloco_proto::v1::{
    HeartbeatReply, HeartbeatRequest, PolicyRequest, PolicyUpdate, RegisterReply, RegisterRequest, RolloutAck,
    RolloutChunk,
};
use tokio_stream::wrappers::{TcpListenerStream, WatchStream};
use tokio_stream::{Stream, StreamExt};
use tonic::service::interceptor::InterceptedService;
use tonic::{Request, Response, Status, Streaming};

use crate::hub::{Hub, Published};
use crate::{chunk, HubSlot, RemoteError};

/// The status a protocol error is answered with.
pub fn status(error: &RemoteError) -> Status {
    let message = error.to_string();
    match error {
        RemoteError::Version { .. } => Status::failed_precondition(message),
        RemoteError::InvalidRequest { .. } | RemoteError::InvalidChunk { .. } => Status::invalid_argument(message),
        RemoteError::UnknownSession(_) => Status::not_found(message),
        RemoteError::Stale { .. } => Status::aborted(message),
        RemoteError::Full(_) => Status::resource_exhausted(message),
        RemoteError::NotReady | RemoteError::Transport(_) => Status::unavailable(message),
    }
}

/// The Learner service.
pub struct LearnerService {
    slot: Arc<HubSlot>,
}

impl LearnerService {
    fn hub(&self) -> Result<Arc<Hub>, Status> {
        self.slot.current().map_err(|error| status(&error))
    }
}

fn update_for(hub: &Hub, session: u64, published: &Published, first: bool) -> Result<PolicyUpdate, Status> {
    let (env_ids, send_histories) = hub.assignment(session).map_err(|error| status(&error))?;
    let terrain_levels =
        env_ids.iter().map(|id| published.terrain_levels.get(*id as usize).copied().unwrap_or(0)).collect();
    Ok(PolicyUpdate {
        version: published.version,
        tensors: published.tensors.clone(),
        frozen: if first { published.frozen.clone() } else { Vec::new() },
        terrain_levels,
        commands: Some(published.commands),
        send_histories,
    })
}

/// Most rejection reasons listed in one acknowledgement.
const MAX_REASONS: usize = 16;

#[tonic::async_trait]
impl Learner for LearnerService {
    async fn register(&self, request: Request<RegisterRequest>) -> Result<Response<RegisterReply>, Status> {
        self.hub()?.register(request.get_ref()).map(Response::new).map_err(|error| status(&error))
    }

    type PoliciesStream = Pin<Box<dyn Stream<Item = Result<PolicyUpdate, Status>> + Send + 'static>>;

    async fn policies(&self, request: Request<PolicyRequest>) -> Result<Response<Self::PoliciesStream>, Status> {
        let session = request.get_ref().session;
        let hub = self.hub()?;
        hub.assignment(session).map_err(|error| status(&error))?;
        let mut first = true;
        let updates = WatchStream::new(hub.subscribe()).filter_map(move |published| {
            let published = published?;
            let update = update_for(&hub, session, &published, first);
            first = false;
            Some(update)
        });
        Ok(Response::new(Box::pin(updates)))
    }

    async fn rollouts(&self, request: Request<Streaming<RolloutChunk>>) -> Result<Response<RolloutAck>, Status> {
        let mut stream = request.into_inner();
        let mut ack = RolloutAck::default();
        while let Some(chunk) = stream.message().await? {
            let hub = self.hub()?;
            let outcome = tokio::task::spawn_blocking(move || {
                let bytes = chunk.encoded_len();
                let data = chunk::decode(&chunk, &hub.chunk_shape(), bytes)?;
                hub.submit(data)
            })
            .await
            .map_err(|error| Status::internal(format!("chunk check failed: {error}")))?;
            match outcome {
                Ok(()) => ack.accepted += 1,
                Err(error @ RemoteError::Stale { .. }) => {
                    ack.rejected += 1;
                    if ack.reasons.len() < MAX_REASONS {
                        ack.reasons.push(error.to_string());
                    }
                }
                Err(error) => {
                    tracing::warn!(%error, "rollout chunk refused");
                    return Err(status(&error));
                }
            }
        }
        Ok(Response::new(ack))
    }

    async fn heartbeat(&self, request: Request<HeartbeatRequest>) -> Result<Response<HeartbeatReply>, Status> {
        let version = self.hub()?.heartbeat(request.get_ref().session).map_err(|error| status(&error))?;
        Ok(Response::new(HeartbeatReply { version }))
    }
}

/// Serves the Learner service on `listener` until `shutdown` completes; every RPC needs `token`;
/// messages up to `max_message_bytes`; plain HTTP/2 (see [`serve_with_tls`]).
pub async fn serve(
    listener: tokio::net::TcpListener,
    slot: Arc<HubSlot>,
    token: String,
    max_message_bytes: usize,
    shutdown: impl Future<Output = ()>,
) -> Result<(), tonic::transport::Error> {
    serve_with_tls(listener, slot, token, None, max_message_bytes, shutdown).await
}

/// [`serve`], over TLS when `tls` is given.
pub async fn serve_with_tls(
    listener: tokio::net::TcpListener,
    slot: Arc<HubSlot>,
    token: String,
    tls: Option<ServerTls>,
    max_message_bytes: usize,
    shutdown: impl Future<Output = ()>,
) -> Result<(), tonic::transport::Error> {
    serve_with_evaluator(listener, slot, token, tls, max_message_bytes, None, shutdown).await
}

/// [`serve_with_tls`], with the Evaluator service beside the Learner service when `evaluator` is
/// given (same token, same TLS): a training run can be evaluated on its own checkpoints.
pub async fn serve_with_evaluator(
    listener: tokio::net::TcpListener,
    slot: Arc<HubSlot>,
    token: String,
    tls: Option<ServerTls>,
    max_message_bytes: usize,
    evaluator: Option<Arc<thermoloco_eval::service::EvaluatorService>>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), tonic::transport::Error> {
    let limit = max_message_bytes;
    let server = LearnerServer::new(LearnerService { slot })
        .max_decoding_message_size(limit)
        .max_encoding_message_size(limit.max(64 * 1024 * 1024));
    let service = InterceptedService::new(server, BearerCheck::new(&token));
    thermoloco_proto::transport::server_builder(tls.as_ref())?
        .add_service(service)
        .add_optional_service(evaluator.map(|evaluator| thermoloco_eval::service::evaluator_server(evaluator, &token)))
        .serve_with_incoming_shutdown(TcpListenerStream::new(listener), shutdown)
        .await
}
