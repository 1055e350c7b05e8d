//! Hostile input must neither lose data nor panic (RELIABILITY.md): a seeded mutation suite over
//! damaged bags and body files, crafted record lengths, hostile duration flags, an oversized
//! `sim rollout`, and a launcher killed with SIGKILL. `--nocapture` prints the suites' counts.

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader};
use std::ops::Range;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use clap::Parser;
use softmanip_recorder::{recover, Bag, BagError, BagWriter, ChunkCompression, WriterOptions};
use softmanip_seeds::SplitMix64;
use softmanip_sim::{Body, Env, Environment, Task, SHIPPED_BODIES};

use crate::bags::support::{
    add_topics, expected_payload, log_time, write_step, COMMAND, OBJECT, OUTCOME, REWARD, ROBOT,
};

use crate::util::{assert_loopback_only, scratch_dir, softmanip};

mod errors;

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

/// A damaged copy of the file, and which bytes the damage touched.
struct Mutant {
    kind: &'static str,
    bytes: Vec<u8>,
    touched: Vec<Range<usize>>,
    cut: Option<usize>,
}

impl Mutant {
    fn new(kind: &'static str, source: &[u8]) -> Self {
        Self {
            kind,
            bytes: source.to_vec(),
            touched: Vec::new(),
            cut: None,
        }
    }

    fn flip(&mut self, at: usize, rng: &mut Rng) {
        self.bytes[at] ^= rng.flip();
        self.touched.push(at..at + 1);
    }

    fn put(&mut self, at: usize, value: &[u8]) {
        self.bytes[at..at + value.len()].copy_from_slice(value);
        self.touched.push(at..at + value.len());
    }

    fn truncate(&mut self, cut: usize) {
        self.bytes.truncate(cut);
        self.cut = Some(cut);
    }

    fn hits(&self, range: &Range<usize>) -> bool {
        self.touched
            .iter()
            .any(|t| t.start < range.end && range.start < t.end)
            || self.cut.is_some_and(|cut| cut < range.end)
    }

    /// The messages a recovery must keep: those of every chunk the damage left alone. Channel
    /// definitions live in the first chunk and again in the summary, so with both damaged no
    /// message can be decoded.
    fn intact_messages(&self, layout: &Layout) -> BTreeSet<u64> {
        if self.hits(&layout.chunks[0].0) && self.hits(&layout.summary) {
            return BTreeSet::new();
        }
        layout
            .chunks
            .iter()
            .filter(|(bytes, _)| !self.hits(bytes))
            .flat_map(|(_, messages)| messages.clone())
            .collect()
    }
}

fn mutants(source: &[u8], layout: &Layout, rng: &mut Rng) -> Vec<Mutant> {
    let mut all = Vec::new();
    let len = source.len();
    for _ in 0..40 {
        let mut m = Mutant::new("truncation", source);
        m.truncate(rng.within(0..len));
        all.push(m);
    }
    for _ in 0..60 {
        let mut m = Mutant::new("flip in chunk data", source);
        let (chunk, _) = layout.chunks[rng.below(layout.chunks.len())].clone();
        for _ in 0..1 + rng.below(3) {
            let at = rng.within(chunk.clone());
            m.flip(at, rng);
        }
        all.push(m);
    }
    for _ in 0..25 {
        // Opcode, length and header fields (times, sizes, CRC, compression).
        let mut m = Mutant::new("flip in chunk header", source);
        let (chunk, _) = layout.chunks[rng.below(layout.chunks.len())].clone();
        let at = rng.within(chunk.start..chunk.start + 58);
        m.flip(at, rng);
        all.push(m);
    }
    for _ in 0..25 {
        let mut m = Mutant::new("flip in message index", source);
        let index = layout.message_indexes[rng.below(layout.message_indexes.len())].clone();
        let at = rng.within(index);
        m.flip(at, rng);
        all.push(m);
    }
    for _ in 0..30 {
        let mut m = Mutant::new("flip in summary", source);
        let at = rng.within(layout.summary.start..len - 8 - 29);
        m.flip(at, rng);
        all.push(m);
    }
    for _ in 0..15 {
        // Start magic, header record, footer and end magic.
        let mut m = Mutant::new("flip in magic, header or footer", source);
        let header_end = layout.records[0].end;
        let at = match rng.below(3) {
            0 => rng.within(0..8),
            1 => rng.within(8..header_end),
            _ => rng.within(len - 8 - 29..len),
        };
        m.flip(at, rng);
        all.push(m);
    }
    for _ in 0..30 {
        let mut m = Mutant::new("crafted record length", source);
        let record = layout.records[rng.below(layout.records.len())].clone();
        let remaining = (len - record.start - 9) as u64;
        let length = match rng.below(5) {
            0 => u64::MAX,
            1 => 1_800_000_000_000_000_000,
            2 => remaining + 1,
            3 => remaining - 1,
            _ => rng.0.next_u64(),
        };
        m.put(record.start + 1, &length.to_le_bytes());
        all.push(m);
    }
    for _ in 0..10 {
        // A chunk claiming an absurd uncompressed size: must be refused before allocating.
        let mut m = Mutant::new("crafted chunk size", source);
        let (chunk, _) = layout.chunks[rng.below(layout.chunks.len())].clone();
        let size = [u64::MAX, 1_800_000_000_000_000_000, 1 << 40][rng.below(3)];
        m.put(chunk.start + 9 + 16, &size.to_le_bytes());
        all.push(m);
    }
    for _ in 0..15 {
        let mut m = Mutant::new("truncation after a flip", source);
        let cut = rng.within(layout.chunks[1].0.end..len);
        let before_cut = layout.chunks.iter().filter(|(c, _)| c.start < cut).count();
        let (chunk, _) = layout.chunks[rng.below(before_cut)].clone();
        let at = rng.within(chunk.start..chunk.end.min(cut));
        m.flip(at, rng);
        m.truncate(cut);
        all.push(m);
    }
    all
}

/// Crafted lengths inside uncompressed chunks, re-signed with a correct CRC so that only the
/// bounds checks stand between the file and an allocation.
fn crafted_inner_mutants(source: &[u8], layout: &Layout, rng: &mut Rng) -> Vec<Mutant> {
    const HEADER: usize = 9 + 40; // prefix + chunk header with an empty compression name
    let mut all = Vec::new();
    for round in 0..30 {
        // Every third round crafts a string prefix in the first chunk, which holds the schemas
        // and channels; the others a record length anywhere.
        let strings = round % 3 == 2;
        let chunk_index = if strings {
            0
        } else {
            rng.below(layout.chunks.len())
        };
        let (chunk, _) = layout.chunks[chunk_index].clone();
        let records = chunk.start + HEADER..chunk.end;
        let mut inner = Vec::new();
        let mut pos = records.start;
        while pos < records.end {
            inner.push(pos);
            pos += 9 + u64_at(source, pos + 1) as usize;
        }
        let mut m = Mutant::new("crafted length inside a chunk", source);
        if strings {
            inner.retain(|&at| matches!(source[at], 0x03 | 0x04));
        }
        let at = inner[rng.below(inner.len())];
        if strings {
            // A string length prefix (schema name or channel topic) claiming 4 GiB.
            let field = if source[at] == 0x03 {
                at + 9 + 2
            } else {
                at + 9 + 4
            };
            m.put(field, &u32::MAX.to_le_bytes());
        } else {
            let length = [1_800_000_000_000_000_000, u64::MAX, rng.0.next_u64() >> 20][round % 3];
            m.put(at + 1, &length.to_le_bytes());
        }
        let crc = crc32(&m.bytes[records.clone()]);
        m.put(chunk.start + 9 + 24, &crc.to_le_bytes());
        all.push(m);
    }
    all
}

/// What the bag suite saw.
#[derive(Debug, Default)]
struct Tally {
    tries: u64,
    /// Damaged copies that reading (open, info or the message scan) stopped at with an error.
    read_errors: u64,
    /// Recoveries refused with an error.
    clear_errors: u64,
    recovered_bags: u64,
    crashes: u64,
    /// Messages of intact chunks that a recovered bag does not hold (must be 0).
    messages_lost: u64,
    /// Messages of damaged chunks left out (expected: what the damage took).
    messages_in_damaged_chunks_left_out: u64,
    /// Messages of intact chunks in files refused as not MCAP (their first 8 bytes damaged).
    messages_in_refused_files: u64,
    /// Messages read back that differ from what was written (must be 0).
    wrong_messages: u64,
    /// Errors spread over several lines (must be 0).
    multi_line_errors: u64,
    /// Originals modified or lost, `.recovering` files left behind (must be 0).
    originals_not_kept: u64,
    leftovers: u64,
    failures: Vec<String>,
}

/// Checks a message read back against what was written; returns its write index.
fn check_message(message: &softmanip_recorder::BagMessage) -> Option<u64> {
    let k = TOPICS.iter().position(|t| *t == &*message.topic)? as u64;
    let index = u64::from(message.sequence) * 5 + k;
    let (_, payload) = expected_payload(index);
    (index < STEPS * 5
        && message.data == payload
        && message.log_time_ns == log_time(index / 5, index % 5))
    .then_some(index)
}

fn one_line(error: &BagError, tally: &mut Tally, what: &str) {
    let text = error.to_string();
    if text.contains('\n') || text.is_empty() {
        tally.multi_line_errors += 1;
        tally
            .failures
            .push(format!("{what}: multi-line error {text:?}"));
    }
}

/// Reads a damaged bag every way `bag info`, `bag play` and `bag rewards` do, then recovers it.
fn exercise(dir: &Path, mutant: &Mutant, layout: &Layout, tally: &mut Tally) {
    let bag_dir = dir.join("run");
    std::fs::create_dir_all(&bag_dir).unwrap();
    let mcap_path = bag_dir.join("run_0.mcap");
    std::fs::write(&mcap_path, &mutant.bytes).unwrap();
    let what = mutant.kind;

    let mut read_error = None;
    match Bag::open(&bag_dir) {
        Err(err) => read_error = Some(err),
        Ok(bag) => {
            if let Err(err) = bag.info() {
                one_line(&err, tally, what);
            }
            for message in bag.messages() {
                match message {
                    Ok(message) if check_message(&message).is_some() => {}
                    Ok(message) => {
                        tally.wrong_messages += 1;
                        tally
                            .failures
                            .push(format!("{what}: read a wrong {message:?}"));
                    }
                    Err(err) => {
                        read_error = Some(err);
                        break;
                    }
                }
            }
        }
    }
    if let Some(err) = read_error {
        tally.read_errors += 1;
        one_line(&err, tally, what);
    }

    let intact = mutant.intact_messages(layout);
    let all_messages = STEPS * 5;
    match recover(&bag_dir, &WriterOptions::default()) {
        Err(err) => {
            tally.clear_errors += 1;
            one_line(&err, tally, what);
            if std::fs::read(&mcap_path).ok().as_deref() != Some(&mutant.bytes[..]) {
                tally.originals_not_kept += 1;
                tally
                    .failures
                    .push(format!("{what}: a failed recovery changed the file"));
            }
            // Only a file that does not start as MCAP may be refused.
            if !matches!(err, BagError::NotMcap { .. }) {
                tally.messages_lost += intact.len() as u64;
                tally
                    .failures
                    .push(format!("{what}: recovery failed: {err}"));
            } else {
                tally.messages_in_refused_files += intact.len() as u64;
            }
        }
        Ok(report) => {
            tally.recovered_bags += 1;
            let kept = match &report.backup_path {
                Some(backup) => std::fs::read(backup).ok(),
                None => std::fs::read(&mcap_path).ok(),
            };
            if kept.as_deref() != Some(&mutant.bytes[..]) {
                tally.originals_not_kept += 1;
                tally
                    .failures
                    .push(format!("{what}: the original was not kept"));
            }
            let mut recovered = BTreeSet::new();
            let bag = Bag::open(&bag_dir).unwrap();
            for message in bag.messages() {
                match message.map(|m| check_message(&m)) {
                    Ok(Some(index)) if recovered.insert(index) => {}
                    Ok(_) => tally.wrong_messages += 1,
                    Err(err) => {
                        tally
                            .failures
                            .push(format!("{what}: the recovered bag fails: {err}"));
                        break;
                    }
                }
            }
            if recovered.len() as u64 != report.messages_recovered {
                tally.failures.push(format!(
                    "{what}: the report says {} messages, the bag holds {}",
                    report.messages_recovered,
                    recovered.len()
                ));
            }
            let lost = intact.difference(&recovered).count() as u64;
            if lost > 0 {
                tally
                    .failures
                    .push(format!("{what}: lost {lost} intact messages: {report}"));
            }
            tally.messages_lost += lost;
            tally.messages_in_damaged_chunks_left_out +=
                all_messages - recovered.len() as u64 - lost;
        }
    }
    if bag_dir.join("run_0.mcap.recovering").exists() {
        tally.leftovers += 1;
        tally
            .failures
            .push(format!("{what}: left a .recovering file"));
    }
}

fn run_bag_suite(name: &str, source: &[u8], mutants: Vec<Mutant>, layout: &Layout) -> Tally {
    let mut tally = Tally::default();
    let root = scratch_dir(name);
    for (i, mutant) in mutants.iter().enumerate() {
        tally.tries += 1;
        let dir = root.join(format!("try-{i}"));
        let mut local = Tally::default();
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            exercise(&dir, mutant, layout, &mut local)
        }));
        if outcome.is_err() {
            tally.crashes += 1;
            tally
                .failures
                .push(format!("try {i} ({}): panicked", mutant.kind));
        }
        tally.read_errors += local.read_errors;
        tally.clear_errors += local.clear_errors;
        tally.recovered_bags += local.recovered_bags;
        tally.messages_lost += local.messages_lost;
        tally.messages_in_damaged_chunks_left_out += local.messages_in_damaged_chunks_left_out;
        tally.wrong_messages += local.wrong_messages;
        tally.messages_in_refused_files += local.messages_in_refused_files;
        tally.multi_line_errors += local.multi_line_errors;
        tally.originals_not_kept += local.originals_not_kept;
        tally.leftovers += local.leftovers;
        tally
            .failures
            .extend(local.failures.into_iter().map(|f| format!("try {i}: {f}")));
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(source.len() > 8);
    tally
}

fn assert_suite_held(name: &str, tally: &Tally) {
    println!(
        "{name}: {} tries, {} stopped reading with a one-line error, {} recoveries refused with a \
         one-line error, {} recovered bags, {} crashes, {} messages lost from \
         intact chunks, {} messages of damaged chunks left out, {} messages in files refused as \
         not MCAP, {} wrong messages, {} multi-line errors, {} originals not kept, {} .recovering \
         left behind",
        tally.tries,
        tally.read_errors,
        tally.clear_errors,
        tally.recovered_bags,
        tally.crashes,
        tally.messages_lost,
        tally.messages_in_damaged_chunks_left_out,
        tally.messages_in_refused_files,
        tally.wrong_messages,
        tally.multi_line_errors,
        tally.originals_not_kept,
        tally.leftovers
    );
    assert!(
        tally.failures.is_empty(),
        "{name}: {} failures:\n{}",
        tally.failures.len(),
        tally.failures.join("\n")
    );
    assert_eq!(
        tally.crashes + tally.messages_lost + tally.wrong_messages,
        0
    );
}

/// The seeded mutation suite over damaged bags: truncations, byte flips in chunks, message
/// indexes, the summary, magic and footer, and crafted lengths. Each must give a one-line error
/// or a recovered bag that keeps every message of every intact chunk, and keep the original.
#[test]
fn damaged_bags_give_clear_errors_or_recover_every_intact_chunk() {
    let dir = scratch_dir("mutation-source");
    let mut rng = Rng(SplitMix64(0x5eed_0012));

    let compressed = source_bag(&dir.join("zstd"), ChunkCompression::Zstd);
    let compressed_layout = layout(&compressed);
    assert!(compressed_layout.chunks.len() >= 10);
    let all = mutants(&compressed, &compressed_layout, &mut rng);
    let zstd = run_bag_suite("mutation-zstd", &compressed, all, &compressed_layout);
    assert_suite_held("zstd bag mutations", &zstd);

    let plain = source_bag(&dir.join("plain"), ChunkCompression::None);
    let plain_layout = layout(&plain);
    let mut all = crafted_inner_mutants(&plain, &plain_layout, &mut rng);
    all.extend(
        mutants(&plain, &plain_layout, &mut rng)
            .into_iter()
            .step_by(4),
    );
    let crafted = run_bag_suite("mutation-plain", &plain, all, &plain_layout);
    assert_suite_held("uncompressed bag mutations and crafted lengths", &crafted);
}

/// Issue 12, defect 1: one flipped byte in the first chunk made recover keep 0 messages and
/// replace the file. Now the chunk is reported and skipped, the rest kept, the original kept.
#[test]
fn recover_skips_a_damaged_first_chunk_and_keeps_the_original() {
    let dir = scratch_dir("recover-first-chunk");
    let source = source_bag(&dir, ChunkCompression::Zstd);
    let layout = layout(&source);
    let (first, first_messages) = layout.chunks[0].clone();
    let mut damaged = source.clone();
    damaged[first.end - 20] ^= 0x40;
    let mcap_path = dir.join("run/run_0.mcap");
    std::fs::write(&mcap_path, &damaged).unwrap();

    let report = recover(dir.join("run"), &WriterOptions::default()).unwrap();
    let text = report.to_string();
    assert_eq!(
        report.messages_recovered,
        STEPS * 5 - (first_messages.end - first_messages.start),
        "{text}"
    );
    assert_eq!(report.dropped.len(), 1, "{text}");
    let dropped = &report.dropped[0];
    assert_eq!(dropped.bytes, first.start as u64..first.end as u64);
    // With small chunks the first holds only the schemas and channels (the summary repeats
    // them), so no message index follows it.
    let first_count = first_messages.end - first_messages.start;
    assert_eq!(dropped.messages.unwrap_or(0), first_count);
    assert!(
        text.contains("left out bytes") && text.contains("chunk 1 (bytes"),
        "{text}"
    );
    let backup = report.backup_path.expect("the original is kept");
    assert_eq!(backup, dir.join("run/run_0.mcap.orig"));
    assert_eq!(std::fs::read(&backup).unwrap(), damaged);
    let info = Bag::open(dir.join("run")).unwrap().info().unwrap();
    assert!(info.complete);
    assert_eq!(info.message_count, report.messages_recovered);

    // A second recovery of the repaired bag finds it complete; the backup is never overwritten.
    std::fs::write(&mcap_path, &damaged).unwrap();
    let again = recover(dir.join("run"), &WriterOptions::default()).unwrap();
    assert_eq!(
        again.backup_path.unwrap(),
        dir.join("run/run_0.mcap.orig.1")
    );
    assert_eq!(std::fs::read(&backup).unwrap(), damaged);
}

/// Issue 12, defect 8: a flipped byte in the statistics made `bag info` report a wrong count.
#[test]
fn a_summary_that_fails_its_crc_is_ignored_and_counted_from_the_data() {
    let dir = scratch_dir("summary-crc");
    let source = source_bag(&dir, ChunkCompression::Zstd);
    let layout = layout(&source);
    // The statistics record's message count: the first field of the record with opcode 0x0B.
    let mut pos = layout.summary.start;
    while source[pos] != 0x0B {
        pos += 9 + u64_at(&source, pos + 1) as usize;
    }
    let mut damaged = source.clone();
    damaged[pos + 9] ^= 0x40;
    std::fs::write(dir.join("run/run_0.mcap"), &damaged).unwrap();

    let info = Bag::open(dir.join("run")).unwrap().info().unwrap();
    assert_eq!(info.message_count, STEPS * 5);
    let problem = info.problem.clone().unwrap_or_default();
    assert!(
        problem.contains("summary section fails its CRC"),
        "{info:?}"
    );
    assert!(info.topics.iter().all(|t| t.message_count == STEPS));
    let report = recover(dir.join("run"), &WriterOptions::default()).unwrap();
    assert!(!report.was_complete);
    assert_eq!(report.messages_recovered, STEPS * 5);
    let metadata = std::fs::read_to_string(dir.join("run/metadata.yaml")).unwrap();
    assert!(metadata.contains(&format!("  message_count: {}\n", STEPS * 5)));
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

/// Issue 12, defect 2: a chunk that decompresses but whose record claims 1.8·10¹⁸ bytes aborted
/// `bag info` and `bag recover` with an allocation failure (exit 134), and recover left a
/// `.recovering` file. The CLI now says what is wrong, and recovery keeps the other chunks.
#[test]
fn crafted_record_lengths_give_one_line_errors_not_aborts() {
    let dir = scratch_dir("crafted-cli");
    let source = source_bag(&dir, ChunkCompression::Zstd);
    let layout = layout(&source);
    let crafted = zstd_chunk_with_huge_record(&source, &layout, 2);
    let bag = dir.join("run");
    std::fs::write(bag.join("run_0.mcap"), &crafted).unwrap();
    let bag = bag.to_str().unwrap();

    let info = softmanip(&["bag", "info", bag]);
    let stdout = String::from_utf8_lossy(&info.stdout);
    assert!(info.status.success(), "{info:?}");
    assert!(
        stdout.contains("claims 1800000000000000000 bytes"),
        "{stdout}"
    );

    let recovered = softmanip(&["bag", "recover", bag]);
    assert!(recovered.status.success(), "{recovered:?}");
    let text = String::from_utf8_lossy(&recovered.stdout);
    assert!(text.contains("left out bytes"), "{text}");
    assert!(!dir.join("run/run_0.mcap.recovering").exists());
    assert_eq!(
        std::fs::read(dir.join("run/run_0.mcap.orig")).unwrap(),
        crafted
    );
}

/// Issue 12, item 10: `bag recover` on a loose `.mcap` wrote `metadata.yaml` into whatever folder
/// held it. A loose file gets no metadata; its original is kept beside it.
#[test]
fn recovering_a_loose_mcap_file_writes_no_metadata_beside_it() {
    let dir = scratch_dir("loose-mcap");
    let source = source_bag(&dir.join("src"), ChunkCompression::Zstd);
    let loose = dir.join("downloads");
    std::fs::create_dir_all(&loose).unwrap();
    std::fs::write(loose.join("notes.txt"), "unrelated").unwrap();
    let file = loose.join("field-test.mcap");
    let truncated = &source[..source.len() * 2 / 3];
    std::fs::write(&file, truncated).unwrap();

    let report = recover(&file, &WriterOptions::default()).unwrap();
    assert_eq!(report.metadata_path, None);
    assert!(!loose.join("metadata.yaml").exists());
    assert!(report.to_string().contains("no metadata.yaml"), "{report}");
    assert_eq!(
        std::fs::read(loose.join("field-test.mcap.orig")).unwrap(),
        truncated
    );
    assert!(Bag::open(&file).unwrap().is_complete());

    // A file named the way rosbag2 names it inside its bag directory is part of that bag.
    let bag_file = dir.join("src/run/run_0.mcap");
    std::fs::remove_file(dir.join("src/run/metadata.yaml")).unwrap();
    std::fs::write(&bag_file, truncated).unwrap();
    let report = recover(&bag_file, &WriterOptions::default()).unwrap();
    assert_eq!(
        report.metadata_path,
        Some(dir.join("src/run/metadata.yaml"))
    );
}

/// A test-only command line around `bag play`'s flags, parsed without starting anything.
#[derive(Debug, Parser)]
struct PlayCommandLine {
    #[command(flatten)]
    args: softmanip_recorder_node::PlayArgs,
}

/// Issue 12, defect 4: `--wait-s inf` and `--grace-s=inf` panicked (exit 101); NaN and -1
/// silently became 0 s.
#[test]
fn duration_flags_refuse_non_finite_negative_and_huge_values() {
    for bad in ["inf", "NaN", "-1", "1e300"] {
        let parsed = PlayCommandLine::try_parse_from(["play", "bags/x", "--wait-s", bad]);
        let err = parsed.expect_err(bad).to_string();
        assert!(err.contains("--wait-s"), "{err}");
        let parsed = PlayCommandLine::try_parse_from(["play", "bags/x", "--rate", bad]);
        assert!(parsed.is_err() || bad == "1e300", "--rate {bad}");

        // The launch file does not exist: the flag must be refused before it is read.
        let output = softmanip(&["launch", "no-such.launch.yaml", &format!("--grace-s={bad}")]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains("--grace-s"), "{stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    let parsed = PlayCommandLine::try_parse_from(["play", "bags/x", "--wait-s", "0.5"]).unwrap();
    assert_eq!(parsed.args.wait_s, 0.5);
}

/// Issue 12, defect 6: `sim rollout --steps 1000000000` built a billion actions for an episode
/// that ends after 500 steps at most (an allocation abort).
#[test]
fn sim_rollout_plays_one_episode_whatever_steps_asks() {
    let output = softmanip(&["sim", "rollout", "--steps", "1000000000"]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{output:?}");
    let steps: usize = stdout
        .split(": ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no step count in {stdout}"));
    let episode = Task::from_name("Pusher-v0").unwrap().max_episode_steps();
    assert_eq!(steps, episode, "{stdout}");
}

/// Issue 12, item 10: a JSON body file starting with a UTF-8 byte-order mark was read as a grid.
#[test]
fn a_body_file_with_a_byte_order_mark_reads_as_json() {
    let (_, json) = SHIPPED_BODIES[0];
    let with_bom = format!("\u{feff}{json}");
    let plain = Body::parse(json, "plain").unwrap();
    let marked = Body::parse(&with_bom, "marked").unwrap();
    assert_eq!(marked.rows(), plain.rows());
    let grid = Body::parse("\u{feff}3 3\n3 3\n", "grid").unwrap();
    assert_eq!(grid.rows(), [[3, 3], [3, 3]]);
}

/// Body files mutated at random (flips, hostile tokens, cuts, a byte-order mark) give a body or
/// a one-line error, never a panic; the bodies that parse also build an environment or refuse.
#[test]
fn mutated_body_files_never_panic() {
    const TOKENS: [&str; 24] = [
        "{",
        "}",
        "[",
        "]",
        ",",
        ":",
        "\"",
        "0",
        "3",
        "4",
        "9",
        "-1",
        "1e400",
        "1.5",
        "null",
        "\"body\"",
        "\"connections\"",
        "[0, 99999]",
        "99999999999999999999",
        "\u{feff}",
        "\n",
        " ",
        "#",
        "\t",
    ];
    let mut bases: Vec<String> = SHIPPED_BODIES.iter().map(|(_, t)| t.to_string()).collect();
    bases.push("3 3 3\n1 0 1\n4 2 4\n".to_owned());
    let mut rng = Rng(SplitMix64(0x00b0_d1e5));
    let (mut tries, mut bodies, mut errors, mut envs, mut crashes) = (0, 0, 0, 0, 0);
    let mut failures = Vec::new();
    for _ in 0..1500 {
        let mut text = bases[rng.below(bases.len())].clone().into_bytes();
        for _ in 0..1 + rng.below(4) {
            let at = rng.below(text.len() + 1);
            match rng.below(5) {
                0 if at < text.len() => text[at] = b' ' + rng.below(95) as u8,
                1 => {
                    let token = TOKENS[rng.below(TOKENS.len())];
                    text.splice(at..at, token.bytes());
                }
                2 => {
                    let end = (at + rng.below(8)).min(text.len());
                    text.drain(at..end);
                }
                3 => text.truncate(at),
                _ => {
                    let end = (at + rng.below(16)).min(text.len());
                    let copy = text[at..end].to_vec();
                    text.splice(at..at, copy);
                }
            }
        }
        let text = String::from_utf8_lossy(&text).into_owned();
        tries += 1;
        let outcome = catch_unwind(|| match Body::parse(&text, "mutant") {
            Ok(body) => {
                let built = Env::new(Task::from_name("Pusher-v0").unwrap(), body)
                    .map(|mut env| env.reset(Some(0)).len());
                (true, built.is_ok(), None)
            }
            Err(err) => (false, false, Some(err.to_string())),
        });
        match outcome {
            Ok((true, built, _)) => {
                bodies += 1;
                envs += u64::from(built);
            }
            Ok((false, _, Some(err))) => {
                errors += 1;
                if err.contains('\n') {
                    failures.push(format!("multi-line error {err:?}"));
                }
            }
            Ok(_) => unreachable!(),
            Err(_) => {
                crashes += 1;
                failures.push(format!("panicked on {text:?}"));
            }
        }
    }
    println!(
        "body file mutations: {tries} tries, {bodies} parsed ({envs} built an environment), \
         {errors} clear errors, {crashes} crashes"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(bodies > 0 && errors > 0);
}

/// Issue 12, defect 7: SIGKILL of `softmanip launch` left its nodes running with the bag open.
/// The kernel now sends each node SIGTERM when the launcher dies; the recorder finishes its bag.
#[test]
fn a_launcher_killed_with_sigkill_takes_its_nodes_with_it() {
    assert_loopback_only();
    let dir = scratch_dir("launch-sigkill");
    let bag = dir.join("bag");
    let file = dir.join("kill.launch.yaml");
    std::fs::write(
        &file,
        format!(
            "launch:\n  - node: {{pkg: softmanip, exec: recorder, name: recorder, param: [{{name: bag, value: {}}}, {{name: topics, value: [robot/state]}}, {{name: flush_period_s, value: 0.2}}]}}\n  - node: {{pkg: softmanip, exec: simulator, name: simulator, param: [{{name: body, value: pusher_bot}}, {{name: resend_period_s, value: 0.05}}]}}\n",
            bag.display()
        ),
    )
    .unwrap();
    let mut launcher = Command::new(env!("CARGO_BIN_EXE_softmanip"))
        .args(["launch", file.to_str().unwrap()])
        .env("ROS_DOMAIN_ID", "21")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = BufReader::new(launcher.stderr.take().unwrap());
    let (pids_tx, pids_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in stderr.lines().map_while(Result::ok) {
            // "[launch] started recorder (recorder) pid 1234"
            if let Some(pid) = line.strip_prefix("[launch] started ").and_then(|rest| {
                rest.rsplit_once(" pid ")
                    .and_then(|(_, pid)| pid.trim().parse::<u32>().ok())
            }) {
                let _ = pids_tx.send(pid);
            }
        }
    });
    let pids: Vec<u32> = (0..2)
        .map(|_| {
            pids_rx
                .recv_timeout(Duration::from_secs(30))
                .expect("nodes start")
        })
        .collect();
    let mcap = bag.join("bag_0.mcap");
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::fs::metadata(&mcap).map_or(0, |m| m.len()) < 2_000 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    launcher.kill().unwrap(); // SIGKILL
    launcher.wait().unwrap();

    let alive = |pid: &u32| {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .is_ok_and(|stat| !stat.rsplit(") ").next().unwrap_or("").starts_with('Z'))
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    while pids.iter().any(alive) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    let survivors: Vec<&u32> = pids.iter().filter(|pid| alive(pid)).collect();
    for pid in &survivors {
        // SAFETY: kill(2) with SIGKILL on a pid this test saw started: leave nothing running.
        unsafe { kill(**pid as i32, 9) };
    }
    assert!(
        survivors.is_empty(),
        "nodes outlived the launcher: {survivors:?}"
    );
    let info = Bag::open(&bag).unwrap().info().unwrap();
    assert!(
        info.complete,
        "the recorder did not finish its bag: {info:?}"
    );
}

extern "C" {
    fn kill(pid: i32, sig: i32) -> i32;
}

/// Issue 12, item 10: an I/O error printed through a cause chain (as `bag play` and `bag rewards`
/// print errors) said its cause twice: "…: Is a directory (os error 21): Is a directory …".
#[test]
fn an_io_error_says_its_cause_once_in_a_printed_chain() {
    let dir = scratch_dir("io-error-chain");
    std::fs::create_dir_all(dir.join("run/run_0.mcap")).unwrap();
    let err = Bag::open(dir.join("run"))
        .err()
        .expect("a directory is not a bag file");
    let mut chain = err.to_string();
    let mut source = std::error::Error::source(&err);
    while let Some(cause) = source {
        chain += &format!(": {cause}");
        source = cause.source();
    }
    assert_eq!(chain.matches("os error").count(), 1, "{chain}");
}
