//! The seeded mutation suite over damaged bags: the mutants, what reading and recovering each must
//! give, and the tally the suite prints.

use std::collections::BTreeSet;
use std::ops::Range;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use softmanip_recorder::{recover, Bag, BagError, ChunkCompression, WriterOptions};
use softmanip_seeds::SplitMix64;

use super::{crc32, layout, source_bag, u64_at, Layout, Rng, STEPS, TOPICS};
use crate::bags::support::{expected_payload, log_time};
use crate::util::scratch_dir;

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
// Every reader of a bag in one pass (~110 lines), so each mutant meets them all in the same order.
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
