//! The gRPC shell over the hub: bearer-token check, message caps, and one mapping of protocol
//! errors to statuses. Decoding and checking chunks runs on blocking threads, not the async ones.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

use prost::Message;
use thermoloco_proto::transport;
use thermoloco_proto::v1::learner_server::{Learner, LearnerServer};
use thermoloco_proto::v1::{
    HeartbeatReply, HeartbeatRequest, PolicyRequest, PolicyUpdate, RegisterReply, RegisterRequest, RolloutAck,
    RolloutChunk,
};
use tokio_stream::wrappers::{TcpListenerStream, WatchStream};
use tokio_stream::{Stream, StreamExt};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Identity, ServerTlsConfig};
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

/// Accepts requests whose `authorization` metadata is `Bearer TOKEN`.
#[derive(Clone)]
pub struct BearerCheck {
    expected: Arc<[u8]>,
}

impl BearerCheck {
    /// Checks for `token`.
    pub fn new(token: &str) -> Self {
        Self { expected: format!("Bearer {token}").into_bytes().into() }
    }
}

/// Compares without an early exit, so timing does not tell how much of a guess was right.
fn same_bytes(left: &[u8], right: &[u8]) -> bool {
    left.len() == right.len() && left.iter().zip(right).fold(0u8, |difference, (a, b)| difference | (a ^ b)) == 0
}

impl tonic::service::Interceptor for BearerCheck {
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        let given = request.metadata().get("authorization").map(|value| value.as_bytes());
        match given {
            Some(value) if same_bytes(value, &self.expected) => Ok(request),
            Some(_) => Err(Status::unauthenticated("wrong bearer token")),
            None => Err(Status::unauthenticated("missing bearer token (authorization metadata)")),
        }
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

/// The learner's TLS identity: a PEM certificate chain and its PEM private key.
#[derive(Clone)]
pub struct ServerTls {
    /// PEM certificate chain, the learner's own certificate first.
    pub certificate_pem: Vec<u8>,
    /// PEM private key of that certificate.
    pub key_pem: Vec<u8>,
}

impl ServerTls {
    /// tonic's TLS settings for this identity.
    fn config(&self) -> ServerTlsConfig {
        ServerTlsConfig::new().identity(Identity::from_pem(&self.certificate_pem, &self.key_pem))
    }

    /// Checks that the certificate and key parse and belong together, before anything is served.
    pub fn check(&self) -> Result<(), tonic::transport::Error> {
        tonic::transport::Server::builder().tls_config(self.config()).map(|_| ())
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
    let limit = max_message_bytes;
    let server = LearnerServer::new(LearnerService { slot })
        .max_decoding_message_size(limit)
        .max_encoding_message_size(limit.max(64 * 1024 * 1024));
    let service = InterceptedService::new(server, BearerCheck::new(&token));
    let mut builder = tonic::transport::Server::builder();
    if let Some(tls) = &tls {
        builder = builder.tls_config(tls.config())?;
    }
    builder
        .initial_stream_window_size(transport::STREAM_WINDOW_BYTES)
        .initial_connection_window_size(transport::CONNECTION_WINDOW_BYTES)
        .http2_keepalive_interval(Some(transport::KEEPALIVE))
        .http2_keepalive_timeout(Some(transport::KEEPALIVE))
        .add_service(service)
        .serve_with_incoming_shutdown(TcpListenerStream::new(listener), shutdown)
        .await
}
