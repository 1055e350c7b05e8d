//! Hostile input must neither lose data nor panic (RELIABILITY.md): a seeded mutation suite over
//! damaged bags and body files, crafted record lengths, hostile duration flags, an oversized
//! `sim rollout`, and a launcher killed with SIGKILL. `--nocapture` prints the suites' counts.

use std::ops::Range;
use std::path::Path;

use softmanip_recorder::{BagWriter, ChunkCompression, WriterOptions};
use softmanip_seeds::SplitMix64;

use crate::bags::support::{add_topics, write_step, COMMAND, OBJECT, OUTCOME, REWARD, ROBOT};

mod errors;
mod inputs;
mod mutation;
mod recovery;
mod sigkill;

/// Seeded (SplitMix64), so every run tries the same mutations.
struct Rng(SplitMix64);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        (self.0.next_u64() % n as u64) as usize
    }

    fn within(&mut self, range: Range<usize>) -> usize {
        range.start + self.below(range.end - range.start)
    }

    /// A non-zero XOR mask, so a flip always changes the byte.
    fn flip(&mut self) -> u8 {
        1 + self.below(255) as u8
    }
}

/// CRC-32 (IEEE), bit by bit: the test's own, to re-sign crafted chunks.
fn crc32(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &byte in data {
        crc ^= u32::from(byte);
        for _ in 0..8 {
            crc = (crc >> 1) ^ (0xEDB8_8320 & (crc & 1).wrapping_neg());
        }
    }
    !crc
}

fn u64_at(bytes: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap())
}

const TOPICS: [&str; 5] = [ROBOT, OBJECT, COMMAND, REWARD, OUTCOME];
const STEPS: u64 = 150;

/// Writes the shared sample run (5 messages a step, 4 KiB chunks) and returns the file's bytes.
fn source_bag(dir: &Path, compression: ChunkCompression) -> Vec<u8> {
    let options = WriterOptions {
        chunk_size: 4 * 1024,
        compression,
        ..WriterOptions::default()
    };
    let mut writer = BagWriter::create(dir.join("run"), options).unwrap();
    let topics = add_topics(&mut writer);
    for step in 0..STEPS {
        write_step(&mut writer, &topics, step);
    }
    let info = writer.finish().unwrap();
    std::fs::read(info.mcap_path).unwrap()
}

/// Where things are in an undamaged file, found by the test's own walk of its records.
struct Layout {
    /// Each chunk record's bytes and the write indices of the messages it holds.
    chunks: Vec<(Range<usize>, Range<u64>)>,
    message_indexes: Vec<Range<usize>>,
    /// Every record of the data section.
    records: Vec<Range<usize>>,
    /// From the summary section to the end of the file.
    summary: Range<usize>,
}

fn layout(bytes: &[u8]) -> Layout {
    let mut chunks: Vec<(Range<usize>, Range<u64>)> = Vec::new();
    let mut message_indexes = Vec::new();
    let mut records = Vec::new();
    let mut next_message = 0;
    let mut pos = 8;
    loop {
        let opcode = bytes[pos];
        let end = pos + 9 + u64_at(bytes, pos + 1) as usize;
        records.push(pos..end);
        match opcode {
            0x06 => chunks.push((pos..end, next_message..next_message)),
            0x07 => {
                let entries = u32::from_le_bytes(bytes[pos + 11..pos + 15].try_into().unwrap());
                let count = u64::from(entries / 16);
                chunks.last_mut().unwrap().1.end += count;
                next_message += count;
                message_indexes.push(pos..end);
            }
            0x0F => break,
            _ => {}
        }
        pos = end;
    }
    assert_eq!(
        next_message,
        STEPS * 5,
        "every message is in an indexed chunk"
    );
    let footer = bytes.len() - 8 - 29;
    let summary_start = u64_at(bytes, footer + 9) as usize;
    Layout {
        chunks,
        message_indexes,
        records,
        summary: summary_start..bytes.len(),
    }
}

/// The file up to its summary (no summary, no footer, as a killed writer leaves it), with the
/// first record inside zstd chunk `index` claiming 1.8·10¹⁸ bytes, recompressed and re-signed.
fn zstd_chunk_with_huge_record(source: &[u8], layout: &Layout, index: usize) -> Vec<u8> {
    let (chunk, _) = layout.chunks[index].clone();
    let header_len = 40 + "zstd".len();
    let compressed = &source[chunk.start + 9 + header_len..chunk.end];
    let mut records = zstd::decode_all(compressed).unwrap();
    records[1..9].copy_from_slice(&1_800_000_000_000_000_000u64.to_le_bytes());
    let recompressed = zstd::encode_all(&records[..], 3).unwrap();
    let mut body = source[chunk.start + 9..chunk.start + 9 + 24].to_vec(); // times, size
    body.extend_from_slice(&crc32(&records).to_le_bytes());
    body.extend_from_slice(&4u32.to_le_bytes());
    body.extend_from_slice(b"zstd");
    body.extend_from_slice(&(recompressed.len() as u64).to_le_bytes());
    body.extend_from_slice(&recompressed);
    let mut crafted = source[..chunk.start].to_vec();
    crafted.push(0x06);
    crafted.extend_from_slice(&(body.len() as u64).to_le_bytes());
    crafted.extend_from_slice(&body);
    crafted.extend_from_slice(&source[chunk.end..layout.summary.start]);
    crafted
}
