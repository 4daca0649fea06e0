//! What both ends of the protocol set the same way: the HTTP/2 settings and the bearer token file.

use std::path::Path;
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
