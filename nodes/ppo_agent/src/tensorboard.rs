//! TensorBoard event files beside metrics.jsonl, so `tensorboard --logdir runs` shows a run as it
//! shows SB3's and CleanRL's: one scalar per metric per update at its global step, under the same
//! names, and the run's config as text.
//!
//! The format is small enough to write by hand: a file of TFRecords (u64 length, masked CRC-32C of
//! the length, the payload, masked CRC-32C of the payload), each payload a protobuf `Event`. Only
//! the handful of protobuf fields below are written (tensorflow/core/util/event.proto,
//! summary.proto, tensor.proto).

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::{Map, Value};

/// Event files start with this (TensorBoard's naming); the rest is time, host and process.
pub const EVENT_FILE_PREFIX: &str = "events.out.tfevents.";

/// The trainer's event file, opened at the first update a process trains: a fresh run's gets the
/// config as text, a resumed run's a restart marker at its step.
pub(crate) fn session<'a>(
    events: &'a mut Option<EventWriter>,
    out: &Path,
    global_step: u64,
    config: &impl serde::Serialize,
) -> Result<&'a mut EventWriter> {
    if events.is_none() {
        let mut writer = EventWriter::create(out)?;
        if global_step == 0 {
            let json = serde_json::to_string_pretty(config)?;
            writer.text(0, "config", &format!("```json\n{json}\n```"))?;
        } else {
            // Points up to the checkpoint stay (metrics.jsonl keeps them too); later ones go.
            writer.resume_at(global_step + 1)?;
        }
        *events = Some(writer);
    }
    Ok(events.as_mut().expect("just opened"))
}

/// One metrics.jsonl line as scalars at its `global_step`, under the same names.
pub(crate) fn log_update(writer: &mut EventWriter, line: &Map<String, Value>) -> Result<()> {
    let step = line.get("global_step").and_then(Value::as_u64).unwrap_or(0);
    let scalars: Vec<(&str, f64)> = line
        .iter()
        .filter(|(k, _)| k.as_str() != "global_step")
        .filter_map(|(k, v)| v.as_f64().map(|x| (k.as_str(), x)))
        .collect();
    writer.scalars(step, &scalars)?;
    writer.flush()
}

/// Removes the event files of a run that died before its first checkpoint, before a fresh start
/// reuses its folder.
pub(crate) fn remove_event_files(out: &Path) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(out) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        if entry
            .file_name()
            .to_string_lossy()
            .starts_with(EVENT_FILE_PREFIX)
        {
            std::fs::remove_file(entry.path())
                .with_context(|| format!("removing {}", entry.path().display()))?;
        }
    }
    Ok(())
}

/// Writes one event file; a resumed run starts another, and says so (see [`EventWriter::resume_at`]).
pub struct EventWriter {
    file: BufWriter<File>,
    path: PathBuf,
}

impl EventWriter {
    /// Creates `events.out.tfevents.<seconds>.<host>.<pid>.<n>` in `dir` (TensorBoard's naming,
    /// as PyTorch's writer extends it) and writes the file-version event every reader expects first.
    pub fn create(dir: &Path) -> Result<EventWriter> {
        let now = wall_time();
        let host = std::fs::read_to_string("/etc/hostname")
            .map(|h| h.trim().to_owned())
            .ok()
            .filter(|h| !h.is_empty() && h.chars().all(|c| c.is_ascii_alphanumeric() || c == '-'))
            .unwrap_or_else(|| "localhost".into());
        // TensorBoard reads a folder's files in name order: the time first, then a per-process
        // count (zero-padded), so two sessions of one process in one second keep their order.
        static FILES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let (file, path) = loop {
            let n = FILES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let path = dir.join(format!(
                "{EVENT_FILE_PREFIX}{:010}.{host}.{}.{n:04}",
                now as u64,
                std::process::id()
            ));
            match OpenOptions::new().create_new(true).write(true).open(&path) {
                Ok(file) => break (file, path),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e).with_context(|| format!("creating {}", path.display())),
            }
        };
        let mut writer = EventWriter {
            file: BufWriter::new(file),
            path,
        };
        let mut event = event_header(now, 0);
        put_bytes(&mut event, 3, b"brain.Event:2");
        writer.record(&event)?;
        Ok(writer)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Marks a restart at `step` (a `SessionLog` START): TensorBoard then drops the earlier files'
    /// points at or after `step`, as it does for a resumed TensorFlow run, so the points that
    /// metrics.jsonl lost to the checkpoint are not shown twice.
    pub fn resume_at(&mut self, step: u64) -> Result<()> {
        let mut event = event_header(wall_time(), step);
        let mut session_log = Vec::new();
        put_varint_field(&mut session_log, 1, 1); // status = START
        put_bytes(&mut event, 7, &session_log); // Event.session_log
        self.record(&event)
    }

    /// One event with a scalar per `(tag, value)`; non-finite values are written as they are.
    pub fn scalars(&mut self, step: u64, scalars: &[(&str, f64)]) -> Result<()> {
        let mut summary = Vec::new();
        for (tag, value) in scalars {
            let mut v = Vec::new();
            put_bytes(&mut v, 1, tag.as_bytes());
            put_fixed32(&mut v, 2, (*value as f32).to_bits());
            put_bytes(&mut summary, 1, &v);
        }
        let mut event = event_header(wall_time(), step);
        put_bytes(&mut event, 5, &summary);
        self.record(&event)
    }

    /// A text summary (TensorBoard's Text tab renders it as Markdown).
    pub fn text(&mut self, step: u64, tag: &str, markdown: &str) -> Result<()> {
        let mut plugin_data = Vec::new();
        put_bytes(&mut plugin_data, 1, b"text");
        let mut metadata = Vec::new();
        put_bytes(&mut metadata, 1, &plugin_data);
        let mut tensor = Vec::new();
        put_varint_field(&mut tensor, 1, 7); // dtype = DT_STRING
        put_bytes(&mut tensor, 2, &[]); // shape: a scalar
        put_bytes(&mut tensor, 8, markdown.as_bytes()); // string_val
        let mut v = Vec::new();
        put_bytes(&mut v, 1, tag.as_bytes());
        put_bytes(&mut v, 8, &tensor);
        put_bytes(&mut v, 9, &metadata);
        let mut summary = Vec::new();
        put_bytes(&mut summary, 1, &v);
        let mut event = event_header(wall_time(), step);
        put_bytes(&mut event, 5, &summary);
        self.record(&event)
    }

    /// Makes everything written so far readable (TensorBoard polls the file while a run goes on).
    pub fn flush(&mut self) -> Result<()> {
        self.file
            .flush()
            .with_context(|| format!("writing {}", self.path.display()))
    }

    fn record(&mut self, payload: &[u8]) -> Result<()> {
        let length = (payload.len() as u64).to_le_bytes();
        let mut frame = Vec::with_capacity(payload.len() + 16);
        frame.extend_from_slice(&length);
        frame.extend_from_slice(&masked_crc32c(&length).to_le_bytes());
        frame.extend_from_slice(payload);
        frame.extend_from_slice(&masked_crc32c(payload).to_le_bytes());
        self.file
            .write_all(&frame)
            .with_context(|| format!("writing {}", self.path.display()))
    }
}

fn wall_time() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// `Event.wall_time` (field 1, double) and `Event.step` (field 2, int64).
fn event_header(wall_time: f64, step: u64) -> Vec<u8> {
    let mut event = Vec::new();
    event.push(1 << 3 | 1);
    event.extend_from_slice(&wall_time.to_bits().to_le_bytes());
    put_varint_field(&mut event, 2, step);
    event
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn put_varint_field(out: &mut Vec<u8>, field: u64, v: u64) {
    put_varint(out, field << 3);
    put_varint(out, v);
}

fn put_fixed32(out: &mut Vec<u8>, field: u64, bits: u32) {
    put_varint(out, field << 3 | 5);
    out.extend_from_slice(&bits.to_le_bytes());
}

fn put_bytes(out: &mut Vec<u8>, field: u64, bytes: &[u8]) {
    put_varint(out, field << 3 | 2);
    put_varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

/// CRC-32C (Castagnoli, reflected polynomial 0x82F63B78), bitwise: records are a few hundred bytes.
fn crc32c(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = (crc >> 1) ^ (0x82F6_3B78 & (crc & 1).wrapping_neg());
        }
    }
    !crc
}

/// TFRecord's masking, so that a CRC of data holding CRCs stays well distributed.
fn masked_crc32c(bytes: &[u8]) -> u32 {
    crc32c(bytes).rotate_right(15).wrapping_add(0xA282_EAD8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_standard_check_values() {
        // RFC 3720 B.4 and the usual "123456789" check value.
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
        assert_eq!(crc32c(&[0xFFu8; 32]), 0x62A8_AB43);
    }

    #[test]
    fn records_frame_their_payload_with_checked_lengths() {
        let dir = std::env::temp_dir().join(format!("softmanip-tb-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut w = EventWriter::create(&dir).unwrap();
        w.scalars(7, &[("losses/value_loss", 0.5)]).unwrap();
        w.flush().unwrap();
        let bytes = std::fs::read(w.path()).unwrap();
        let mut at = 0;
        let mut payloads = Vec::new();
        while at < bytes.len() {
            let len = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
            let len_crc = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().unwrap());
            assert_eq!(len_crc, masked_crc32c(&bytes[at..at + 8]));
            let payload = &bytes[at + 12..at + 12 + len];
            let crc = u32::from_le_bytes(bytes[at + 12 + len..at + 16 + len].try_into().unwrap());
            assert_eq!(crc, masked_crc32c(payload));
            payloads.push(payload.to_vec());
            at += 16 + len;
        }
        assert_eq!(at, bytes.len());
        assert_eq!(payloads.len(), 2);
        assert!(payloads[0].ends_with(b"brain.Event:2"));
        // The scalar's tag and its f32 bits are in the second event.
        let p = &payloads[1];
        assert!(p.windows(17).any(|w| w == b"losses/value_loss"));
        assert!(p.windows(4).any(|w| w == 0.5f32.to_bits().to_le_bytes()));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
