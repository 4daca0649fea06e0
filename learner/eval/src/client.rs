//! A client of the Evaluator service: what `thermoloco eval` runs every scenario through, whether
//! the evaluator is remote or one it starts itself on loopback.

use std::sync::Arc;

use thermoloco_proto::transport::{self, Bearer, ClientTls};
use thermoloco_proto::v1::evaluator_client::EvaluatorClient;
use thermoloco_proto::v1::{EvaluateProgress, EvaluateRequest, EvaluationResult, ListPoliciesRequest, PolicyInfo};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

use crate::service::{EvaluatorConfig, EvaluatorService};

/// A connected Evaluator client.
pub type Client = EvaluatorClient<InterceptedService<Channel, Bearer>>;

/// Largest message a client takes (a result with its files), bytes.
const MAX_MESSAGE_BYTES: usize = 256 * 1024 * 1024;

/// What can go wrong on the client side; the status of a refused call keeps its code.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The evaluator cannot be reached.
    #[error("evaluator unreachable: {0}")]
    Transport(String),
    /// The evaluator refused or failed the call.
    #[error("{}: {}", .0.code(), .0.message())]
    Status(#[from] tonic::Status),
    /// The stream ended without a result.
    #[error("the evaluation stream ended without a result")]
    NoResult,
}

/// Connects to the evaluator at `url` with `token`, over TLS when `tls` is given.
pub async fn connect(url: &str, token: &str, tls: Option<&ClientTls>) -> Result<Client, ClientError> {
    let channel = transport::connect_channel(url, tls).await.map_err(ClientError::Transport)?;
    let bearer = Bearer::new(token).map_err(ClientError::Transport)?;
    Ok(EvaluatorClient::with_interceptor(channel, bearer)
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES))
}

/// The policies the evaluator lists.
pub async fn list_policies(client: &mut Client) -> Result<Vec<PolicyInfo>, ClientError> {
    Ok(client.list_policies(ListPoliciesRequest {}).await?.into_inner().policies)
}

/// Runs `request` and returns its result; `progress` sees every progress message.
pub async fn evaluate(
    client: &mut Client,
    request: EvaluateRequest,
    mut progress: impl FnMut(&EvaluateProgress),
) -> Result<EvaluationResult, ClientError> {
    let mut stream = client.evaluate(request).await?.into_inner();
    while let Some(message) = stream.message().await? {
        progress(&message);
        if let Some(result) = message.result {
            return Ok(result);
        }
    }
    Err(ClientError::NoResult)
}

/// An evaluator on `127.0.0.1:0` in this process (what a client without `--server` runs on):
/// its URL, its token and the handle that stops it.
pub struct LoopbackEvaluator {
    /// `http://127.0.0.1:PORT`.
    pub url: String,
    /// The random token it accepts.
    pub token: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    served: Option<tokio::task::JoinHandle<()>>,
}

impl LoopbackEvaluator {
    /// Starts one serving `config` (call from inside a tokio runtime).
    pub async fn start(config: EvaluatorConfig) -> std::io::Result<Self> {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let url = format!("http://{}", listener.local_addr()?);
        let token: String = (0..32).map(|_| format!("{:x}", rand::random::<u8>() & 15)).collect();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let service: Arc<EvaluatorService> = EvaluatorService::new(config);
        let served_token = token.clone();
        let served = tokio::spawn(async move {
            let shutdown = async {
                let _ = stopped.await;
            };
            if let Err(error) = crate::service::serve(listener, service, served_token, None, shutdown).await {
                tracing::error!(%error, "loopback evaluator failed");
            }
        });
        Ok(Self { url, token, stop: Some(stop), served: Some(served) })
    }

    /// Stops it and waits until it has.
    pub async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(served) = self.served.take() {
            let _ = served.await;
        }
    }
}
