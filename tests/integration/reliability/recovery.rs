//! Issue 12's bag defects, one crafted damage each: a damaged first chunk, a summary that fails its
//! CRC, crafted record lengths through the CLI, a loose `.mcap`, and an I/O error's printed chain.

use softmanip_recorder::{recover, Bag, ChunkCompression, WriterOptions};

use super::{layout, source_bag, u64_at, zstd_chunk_with_huge_record, STEPS};
use crate::util::{scratch_dir, softmanip};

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
