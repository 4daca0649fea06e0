//! TensorBoard event files: `RUN_DIR/events.out.tfevents.<unix seconds>.<host>.<pid>`, one per
//! process, with every number of each iteration's [`IterationLog`] as a scalar at step = iteration
//! (`tensorboard --logdir runs/` shows them; a resumed run starts a new file at its checkpoint).
//!
//! Written by hand because no well-kept Rust writer exists: the TFRecord framing (length,
//! masked CRC-32C of the length, data, masked CRC-32C of the data) and TensorFlow's `Event` and
//! `Summary` messages (tensorflow/core/util/event.proto, summary.proto), of which only the fields
//! below are written, encoded with prost.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{io_error, Result};
use crate::metrics::IterationLog;

/// TensorFlow's `Event`: wall time, step and what it carries.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Event {
    /// Seconds since the Unix epoch.
    #[prost(double, tag = "1")]
    pub wall_time: f64,
    /// The global step (our iteration).
    #[prost(int64, tag = "2")]
    pub step: i64,
    /// The file version (first event) or a summary.
    #[prost(oneof = "EventPayload", tags = "3, 5")]
    pub payload: Option<EventPayload>,
}

/// What an [`Event`] carries.
#[derive(Clone, PartialEq, prost::Oneof)]
pub enum EventPayload {
    /// `brain.Event:2`, the first event of every file.
    #[prost(string, tag = "3")]
    FileVersion(String),
    /// Scalars.
    #[prost(message, tag = "5")]
    Summary(Summary),
}

/// TensorFlow's `Summary`: tagged values.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Summary {
    /// The values.
    #[prost(message, repeated, tag = "1")]
    pub value: Vec<SummaryValue>,
}

/// One tagged scalar of a [`Summary`].
#[derive(Clone, PartialEq, prost::Message)]
pub struct SummaryValue {
    /// The tag, e.g. `update/kl`.
    #[prost(string, tag = "1")]
    pub tag: String,
    /// The value: a oneof in TensorFlow's message, so that a zero is written too (a plain proto3
    /// float of 0 is left out of the encoding, and TensorBoard then drops the value).
    #[prost(oneof = "ScalarValue", tags = "2")]
    pub value: Option<ScalarValue>,
}

/// The value of a [`SummaryValue`].
#[derive(Clone, PartialEq, prost::Oneof)]
pub enum ScalarValue {
    /// A scalar.
    #[prost(float, tag = "2")]
    SimpleValue(f32),
}

/// CRC-32C (Castagnoli), as TFRecord frames use it.
const CRC32C: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// TFRecord's masked CRC: rotate right by 15 bits and add a constant.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let crc = CRC32C.checksum(data);
    (crc.rotate_right(15)).wrapping_add(0xa282_ead8)
}

/// One TFRecord frame of `data`.
pub fn frame(data: &[u8]) -> Vec<u8> {
    let length = (data.len() as u64).to_le_bytes();
    let mut framed = Vec::with_capacity(data.len() + 16);
    framed.extend_from_slice(&length);
    framed.extend_from_slice(&masked_crc32c(&length).to_le_bytes());
    framed.extend_from_slice(data);
    framed.extend_from_slice(&masked_crc32c(data).to_le_bytes());
    framed
}

/// The scalars of an iteration: every number of its JSON form, nested keys joined by `/` and
/// array items by their index (`lin_vel_x/1`); `None`s and non-finite values are left out.
pub fn scalars(log: &IterationLog) -> Vec<(String, f32)> {
    let mut out = Vec::new();
    if let Ok(value) = serde_json::to_value(log) {
        flatten("", &value, &mut out);
    }
    out.retain(|(tag, value)| tag != "iteration" && value.is_finite());
    out
}

fn flatten(prefix: &str, value: &serde_json::Value, out: &mut Vec<(String, f32)>) {
    let join = |key: &str| if prefix.is_empty() { key.to_string() } else { format!("{prefix}/{key}") };
    match value {
        serde_json::Value::Number(number) => {
            if let Some(number) = number.as_f64() {
                out.push((prefix.to_string(), number as f32));
            }
        }
        serde_json::Value::Bool(flag) => out.push((prefix.to_string(), f32::from(u8::from(*flag)))),
        serde_json::Value::Array(items) => {
            for (index, item) in items.iter().enumerate() {
                flatten(&join(&index.to_string()), item, out);
            }
        }
        serde_json::Value::Object(fields) => {
            for (key, item) in fields {
                flatten(&join(key), item, out);
            }
        }
        serde_json::Value::Null | serde_json::Value::String(_) => {}
    }
}

/// An open event file.
pub struct EventWriter {
    path: PathBuf,
    file: BufWriter<File>,
}

impl EventWriter {
    /// Creates a new event file in `run_dir` and writes its version event.
    pub fn create(run_dir: &Path) -> Result<Self> {
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
        let host = std::fs::read_to_string("/etc/hostname").map(|name| name.trim().to_string()).unwrap_or_default();
        let host = if host.is_empty() { "localhost".to_string() } else { host };
        let name = format!("events.out.tfevents.{}.{host}.{}", now.as_secs(), std::process::id());
        let path = run_dir.join(name);
        let file = File::create(&path).map_err(io_error(&path))?;
        let mut writer = Self { path, file: BufWriter::new(file) };
        writer.write(&Event {
            wall_time: now.as_secs_f64(),
            step: 0,
            payload: Some(EventPayload::FileVersion("brain.Event:2".to_string())),
        })?;
        Ok(writer)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends `log`'s scalars of `stage` (tags `stage/...`) at step = its iteration, and flushes.
    pub fn record(&mut self, stage: &str, log: &IterationLog) -> Result<()> {
        let value = scalars(log)
            .into_iter()
            .map(|(tag, value)| SummaryValue {
                tag: format!("{stage}/{tag}"),
                value: Some(ScalarValue::SimpleValue(value)),
            })
            .collect();
        let wall_time =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default().as_secs_f64();
        self.write(&Event {
            wall_time,
            step: log.iteration as i64,
            payload: Some(EventPayload::Summary(Summary { value })),
        })
    }

    fn write(&mut self, event: &Event) -> Result<()> {
        let framed = frame(&prost::Message::encode_to_vec(event));
        self.file.write_all(&framed).map_err(io_error(&self.path))?;
        self.file.flush().map_err(io_error(&self.path))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_and_its_mask_match_the_published_check_values() {
        // CRC-32C's check value (the CRC of "123456789"), RFC 3720 appendix B.4.
        assert_eq!(CRC32C.checksum(b"123456789"), 0xe306_9283);
        // Masked: 0xe3069283 rotated right by 15 bits is 0x2507c60d, plus 0xa282ead8.
        assert_eq!(masked_crc32c(b"123456789"), 0xc78a_b0e5);
    }

    #[test]
    fn a_frame_holds_the_length_the_data_and_both_checksums() {
        let framed = frame(b"abc");
        assert_eq!(framed.len(), 8 + 4 + 3 + 4);
        assert_eq!(u64::from_le_bytes(framed[..8].try_into().unwrap()), 3);
        assert_eq!(u32::from_le_bytes(framed[8..12].try_into().unwrap()), masked_crc32c(&3u64.to_le_bytes()));
        assert_eq!(&framed[12..15], b"abc");
        assert_eq!(u32::from_le_bytes(framed[15..].try_into().unwrap()), masked_crc32c(b"abc"));
    }

    #[test]
    fn a_zero_scalar_is_encoded() {
        let zero = SummaryValue { tag: "x".into(), value: Some(ScalarValue::SimpleValue(0.0)) };
        // Field 1 (tag "x": 0x0a 0x01 'x'), then field 2 as a 32-bit float (0x15) of four zero bytes.
        assert_eq!(prost::Message::encode_to_vec(&zero), [0x0a, 0x01, b'x', 0x15, 0, 0, 0, 0]);
    }

    #[test]
    fn nested_figures_become_slash_tags_and_missing_ones_are_left_out() {
        let value = serde_json::json!({"iteration": 3, "update": {"kl": 0.5}, "lin_vel_x": [-1.0, 2.0], "frac": null});
        let mut out = Vec::new();
        flatten("", &value, &mut out);
        out.sort_by(|a, b| a.0.cmp(&b.0));
        let tags: Vec<&str> = out.iter().map(|(tag, _)| tag.as_str()).collect();
        assert_eq!(tags, ["iteration", "lin_vel_x/0", "lin_vel_x/1", "update/kl"]);
        assert_eq!(out[2].1, 2.0);
    }
}
