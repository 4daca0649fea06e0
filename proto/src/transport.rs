//! What both ends of the protocol and every service set the same way: the HTTP/2 settings, the
//! bearer token (its file, its check) and the servers' TLS identity.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

/// HTTP/2 initial stream window, bytes (8 MiB: a rollout chunk streams without waiting on updates).
pub const STREAM_WINDOW_BYTES: u32 = 8 * 1024 * 1024;

/// HTTP/2 initial connection window, bytes (16 MiB).
pub const CONNECTION_WINDOW_BYTES: u32 = 16 * 1024 * 1024;

/// Interval of HTTP/2 keep-alive pings, and how long a ping may go unanswered.
pub const KEEPALIVE: Duration = Duration::from_secs(5);

/// Reads a bearer token file (a Docker secret, say): its text without surrounding whitespace.
pub fn read_token_file(path: &Path) -> std::io::Result<String> {
    Ok(std::fs::read_to_string(path)?.trim().to_string())
}

/// Accepts requests whose `authorization` metadata is `Bearer TOKEN` (every service's interceptor).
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
    fn call(&mut self, request: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        let given = request.metadata().get("authorization").map(|value| value.as_bytes());
        match given {
            Some(value) if same_bytes(value, &self.expected) => Ok(request),
            Some(_) => Err(tonic::Status::unauthenticated("wrong bearer token")),
            None => Err(tonic::Status::unauthenticated("missing bearer token (authorization metadata)")),
        }
    }
}

/// A server's TLS identity: a PEM certificate chain and its PEM private key.
#[derive(Clone)]
pub struct ServerTls {
    /// PEM certificate chain, the server's own certificate first.
    pub certificate_pem: Vec<u8>,
    /// PEM private key of that certificate.
    pub key_pem: Vec<u8>,
}

impl ServerTls {
    /// tonic's TLS settings for this identity.
    pub fn config(&self) -> tonic::transport::ServerTlsConfig {
        tonic::transport::ServerTlsConfig::new()
            .identity(tonic::transport::Identity::from_pem(&self.certificate_pem, &self.key_pem))
    }

    /// Checks that the certificate and key parse and belong together, before anything is served.
    pub fn check(&self) -> Result<(), tonic::transport::Error> {
        tonic::transport::Server::builder().tls_config(self.config()).map(|_| ())
    }
}

/// A server builder with the protocol's HTTP/2 settings, over TLS when `tls` is given.
pub fn server_builder(tls: Option<&ServerTls>) -> Result<tonic::transport::Server, tonic::transport::Error> {
    let mut builder = tonic::transport::Server::builder();
    if let Some(tls) = tls {
        builder = builder.tls_config(tls.config())?;
    }
    Ok(builder
        .initial_stream_window_size(STREAM_WINDOW_BYTES)
        .initial_connection_window_size(CONNECTION_WINDOW_BYTES)
        .http2_keepalive_interval(Some(KEEPALIVE))
        .http2_keepalive_timeout(Some(KEEPALIVE)))
}

/// What a client trusts when a server serves TLS.
#[derive(Debug, Clone)]
pub struct ClientTls {
    /// PEM certificate of the authority that signed the server's certificate (or the server's
    /// self-signed certificate itself).
    pub ca_pem: Vec<u8>,
    /// Name the server's certificate is issued for (default: the URL's host).
    pub domain: Option<String>,
}

/// Adds `authorization: Bearer TOKEN` to every request (every client's interceptor).
#[derive(Clone)]
pub struct Bearer(tonic::metadata::MetadataValue<tonic::metadata::Ascii>);

impl Bearer {
    /// The interceptor for `token` (an error when the token is not valid ASCII metadata).
    pub fn new(token: &str) -> Result<Self, String> {
        format!("Bearer {token}").parse().map(Self).map_err(|_| "the token is not valid ASCII metadata".to_string())
    }
}

impl tonic::service::Interceptor for Bearer {
    fn call(&mut self, mut request: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        request.metadata_mut().insert("authorization", self.0.clone());
        Ok(request)
    }
}

/// A connected channel to `url` with the protocol's HTTP/2 settings, over TLS when `tls` is given;
/// the error names the URL.
pub async fn connect_channel(url: &str, tls: Option<&ClientTls>) -> Result<tonic::transport::Channel, String> {
    use tonic::transport::{Certificate, ClientTlsConfig, Endpoint};
    let mut endpoint = Endpoint::from_shared(url.to_string())
        .map_err(|error| format!("bad url `{url}`: {error}"))?
        .connect_timeout(Duration::from_secs(2))
        .initial_stream_window_size(STREAM_WINDOW_BYTES)
        .initial_connection_window_size(CONNECTION_WINDOW_BYTES)
        .http2_keep_alive_interval(KEEPALIVE)
        .keep_alive_timeout(KEEPALIVE);
    if let Some(tls) = tls {
        let mut config = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(&tls.ca_pem));
        if let Some(domain) = &tls.domain {
            config = config.domain_name(domain.clone());
        }
        endpoint = endpoint.tls_config(config).map_err(|error| format!("tls for `{url}`: {error}"))?;
    }
    endpoint.connect().await.map_err(|error| format!("{url}: {error}"))
}
