//! Issue 22, errors that read well: each cause said once, no Rust structures shown to a user, a
//! guess said as a guess, and `bag info --verify` for damage the summary cannot show.

use std::path::Path;
use std::process::Output;

use softmanip_recorder::ChunkCompression;
use softmanip_sim::Environment;

use super::{layout, source_bag, u64_at, zstd_chunk_with_huge_record, STEPS, TOPICS};
use crate::util::{scratch_dir, softmanip};

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn exits_2(output: &Output) -> String {
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{output:?}");
    assert!(stderr.starts_with("softmanip: error: "), "{stderr}");
    stderr
}

/// Fault 1: `node simulator --ros-args -r '__ns:=bad name'` printed the namespace's problem
/// twice ("invalid namespace ...: invalid namespace ..."), through the node and a launch file.
#[test]
fn a_bad_namespace_is_named_once_by_a_node_and_by_a_launch() {
    let expected =
        "--ros-args: invalid namespace \"bad name\": tokens may hold only letters, digits and '_'";
    let output = softmanip(&["node", "simulator", "--ros-args", "-r", "__ns:=bad name"]);
    let stderr = exits_2(&output);
    assert_eq!(stderr, format!("softmanip: error: {expected}\n"));

    let dir = scratch_dir("bad-namespace-launch");
    let file = dir.join("bad.launch.yaml");
    std::fs::write(
        &file,
        "launch:\n  - node: {pkg: softmanip, exec: simulator, name: simulator, namespace: bad name}\n",
    )
    .unwrap();
    let output = softmanip(&["launch", file.to_str().unwrap()]);
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.matches("invalid namespace").count(), 1, "{stderr}");
    assert!(
        stderr.contains(&format!("softmanip: error: {expected}\n")),
        "{stderr}"
    );
}

fn write_config(run: &Path, task: &str, body: &str, method: softmanip_run::Method) {
    std::fs::create_dir_all(run).unwrap();
    let config = softmanip_run::RunConfig {
        task: task.into(),
        body: body.into(),
        method,
        seed: 0,
        total_steps: 1000,
        params: softmanip_run::Params::default(),
    };
    std::fs::write(
        run.join("config.json"),
        serde_json::to_string(&config).unwrap(),
    )
    .unwrap();
}

/// Fault 2: `eval` on a run holding another run's checkpoint printed both identities as Rust
/// Debug structures (`RunIdentity { task: "Pusher-v0", ... }`).
#[test]
fn a_foreign_checkpoint_names_both_runs_in_words() {
    let run = scratch_dir("foreign-checkpoint").join("run");
    write_config(
        &run,
        "Carrier-v0",
        "carrier_bot",
        softmanip_run::Method::DecomposedRnd,
    );
    let pusher = softmanip_sim::make("Pusher-v0", "pusher_bot").unwrap();
    let carrier = softmanip_sim::make("Carrier-v0", "carrier_bot").unwrap();
    let foreign = softmanip_ppo::RunIdentity {
        task: "Pusher-v0".into(),
        body: "pusher_bot".into(),
        method: "decomposed-rnd".into(),
        seed: 0,
        obs_dim: pusher.obs_layout().dim,
        action_dim: pusher.action_dim(),
        n_envs: 1,
    };
    let checkpoint = run.join("checkpoint");
    std::fs::create_dir_all(&checkpoint).unwrap();
    std::fs::write(checkpoint.join("state.json"), "{}").unwrap();
    std::fs::write(
        checkpoint.join("manifest.json"),
        serde_json::json!({"version": 2, "identity": foreign, "files": []}).to_string(),
    )
    .unwrap();

    let stderr = exits_2(&softmanip(&["eval", "--run", run.to_str().unwrap()]));
    let mut differing = vec!["task", "body"];
    if pusher.obs_layout().dim != carrier.obs_layout().dim {
        differing.push("observation size");
    }
    if pusher.action_dim() != carrier.action_dim() {
        differing.push("action size");
    }
    let expected = format!(
        "checkpoint {} belongs to another run: it was trained on Pusher-v0 with pusher_bot \
         (decomposed-rnd, seed 0, 1 environment, {} observations, {} actions); this run is \
         Carrier-v0 with carrier_bot (decomposed-rnd, seed 0, 1 environment, {} observations, \
         {} actions): they differ in {}\n",
        checkpoint.join("manifest.json").display(),
        pusher.obs_layout().dim,
        pusher.action_dim(),
        carrier.obs_layout().dim,
        carrier.action_dim(),
        match differing.split_last() {
            Some((last, [])) => last.to_string(),
            Some((last, rest)) => format!("{} and {last}", rest.join(", ")),
            None => unreachable!(),
        }
    );
    assert!(
        stderr.ends_with(&expected),
        "{stderr}\nexpected: {expected}"
    );
    assert!(
        !stderr.contains("RunIdentity") && !stderr.contains('{'),
        "{stderr}"
    );
}

/// Fault 3: `train --resume --set beta=0.5` said "the hyper-parameters differs from the run
/// being resumed", without saying which.
#[test]
fn resuming_with_other_settings_names_each_difference_with_both_values() {
    let run = scratch_dir("resume-differs").join("run");
    write_config(&run, "Pusher-v0", "pusher_bot", softmanip_run::Method::Ppo);
    let out = run.to_str().unwrap();
    let stderr = exits_2(&softmanip(&[
        "train",
        "--resume",
        "--out",
        out,
        "--set",
        "beta=0.5",
        "--set",
        "rnd.learning_rate=0.002",
        "--envs",
        "2",
    ]));
    let default_rnd_rate = softmanip_run::Params::default().intrinsic.rnd.learning_rate;
    assert_eq!(
        stderr,
        format!(
            "softmanip: error: the hyper-parameters differ from the run being resumed ({out}): \
             beta is 0.5 here, 1 in the run; n_envs is 2 here, 1 in the run; \
             rnd.learning_rate is 0.002 here, {default_rnd_rate} in the run\n"
        )
    );
    let stderr = exits_2(&softmanip(&[
        "train", "--resume", "--out", out, "--seed", "3",
    ]));
    assert_eq!(
        stderr,
        format!("softmanip: error: --seed is 3 here, 0 in the run being resumed ({out})\n")
    );
}

/// Writes `bytes` as the bag `dir/run` and returns `bag info` (with `extra` flags) on it.
fn bag_info(dir: &Path, bytes: &[u8], extra: &[&str]) -> Output {
    std::fs::write(dir.join("run/run_0.mcap"), bytes).unwrap();
    let bag = dir.join("run");
    let mut args = vec!["bag", "info", bag.to_str().unwrap()];
    args.extend(extra);
    softmanip(&args)
}

/// Fault 4: a chunk damaged inside, in a file without a summary, was blamed on its writer
/// ("its writer did not finish it, probably because it was killed"), though the chunk is whole
/// and the file goes on past it.
#[test]
fn a_damaged_chunk_is_not_blamed_on_a_killed_writer() {
    let dir = scratch_dir("damage-not-truncation");
    let source = source_bag(&dir, ChunkCompression::Zstd);
    let layout = layout(&source);

    // A record inside chunk 3 claims 1.8·10¹⁸ bytes; the file ends before its summary.
    let crafted = zstd_chunk_with_huge_record(&source, &layout, 2);
    let start = layout.chunks[2].0.start;
    let end = start + 9 + u64_at(&crafted, start + 1) as usize;
    let output = bag_info(&dir, &crafted, &[]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "{output:?}");
    assert!(
        stdout.contains(&format!(
            "chunk 3 (bytes {start}..{end}) is damaged inside its decompressed records: the \
             record at byte 0 (opcode 0x05) claims 1800000000000000000 bytes"
        )),
        "{stdout}"
    );
    assert!(!stdout.contains("is incomplete"), "{stdout}");
    assert!(!stdout.contains("probably"), "{stdout}");
    assert!(
        stdout.contains("(perhaps its writer did not finish it)"),
        "{stdout}"
    );

    // Chunk 3's record length runs past the end of the file, but its own fields end inside it
    // and more records follow them: a damaged length, not a chunk cut short.
    let mut crafted = source[..layout.summary.start].to_vec();
    let claimed = (crafted.len() - start) as u64 + 4096;
    crafted[start + 1..start + 9].copy_from_slice(&claimed.to_le_bytes());
    let output = bag_info(&dir, &crafted, &[]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "{output:?}");
    let fields_end = layout.chunks[2].0.end;
    assert!(
        stdout.contains(&format!(
            "chunk 3 at byte {start} is damaged: its record length {claimed} runs past the end \
             of the file at byte {}, though its own fields end at byte {fields_end}",
            crafted.len()
        )),
        "{stdout}"
    );
    assert!(!stdout.contains("had not finished"), "{stdout}");
    assert!(!stdout.contains("probably"), "{stdout}");

    // A file that really ends inside chunk 4 is incomplete, and the cause is given as a guess.
    let chunk4 = layout.chunks[3].0.clone();
    let cut = chunk4.start + 100;
    let output = bag_info(&dir, &source[..cut], &[]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "{output:?}");
    assert!(
        stdout.contains(&format!(
            "is incomplete: the file ends inside chunk 4 at byte {}, {} of its {} bytes present; \
             its writer did not finish it (perhaps it was killed)",
            chunk4.start,
            cut - chunk4.start,
            chunk4.len()
        )),
        "{stdout}"
    );
    assert!(!stdout.contains("probably"), "{stdout}");
}

/// The messages of each topic that chunks `damaged` (indices into the layout) do not hold.
fn readable_per_topic(chunks: &[std::ops::Range<u64>]) -> Vec<(&'static str, u64)> {
    TOPICS
        .iter()
        .enumerate()
        .map(|(k, topic)| {
            let lost = chunks
                .iter()
                .flat_map(|r| r.clone())
                .filter(|i| i % 5 == k as u64)
                .count() as u64;
            (*topic, STEPS - lost)
        })
        .collect()
}

/// Fault 5: `bag info` on a bag with a flipped byte inside a chunk said `Complete: yes` with the
/// summary's counts, like `ros2 bag info`, which reads only the summary. It now says it read only
/// the summary, and `--verify` reads every chunk.
#[test]
fn bag_info_verify_reads_every_chunk_and_names_the_damaged_ones() {
    let dir = scratch_dir("bag-info-verify");
    let source = source_bag(&dir, ChunkCompression::Zstd);
    let layout = layout(&source);
    let total = STEPS * 5;

    // Intact: plain info says what it checked; --verify finds everything readable.
    let output = bag_info(&dir, &source, &[]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "{output:?}");
    assert!(
        stdout
            .contains("Checked:           summary only (run with --verify to read every chunk)\n"),
        "{stdout}"
    );
    let output = bag_info(&dir, &source, &["--verify"]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "{output:?}");
    let chunks = layout.chunks.len();
    for line in [
        "Checked:           every chunk\n".to_owned(),
        format!("Chunks readable:   {chunks} of {chunks}\n"),
        format!("Messages readable: {total} of the summary's {total}\n"),
        "Damaged:           none\n".to_owned(),
    ] {
        assert!(stdout.contains(&line), "{line:?} in\n{stdout}");
    }

    // One flipped byte inside chunk 4's compressed data.
    let (chunk, messages) = layout.chunks[3].clone();
    let mut flipped = source.clone();
    flipped[(chunk.start + 9 + 44 + chunk.end) / 2] ^= 0x20;
    let output = bag_info(&dir, &flipped, &[]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "{output:?}");
    assert!(stdout.contains("Complete:          yes\n"), "{stdout}");
    assert!(
        stdout.contains("Checked:           summary only"),
        "{stdout}"
    );

    let output = bag_info(&dir, &flipped, &["--verify"]);
    let stdout = text(&output.stdout);
    let stderr = exits_2(&output);
    let lost = messages.end - messages.start;
    let readable = total - lost;
    for line in [
        format!("Chunks readable:   {} of {chunks}\n", chunks - 1),
        format!("Messages readable: {readable} of the summary's {total}\n"),
        format!(
            "Damaged:           chunk 4 (bytes {}..{}) ",
            chunk.start, chunk.end
        ),
        format!("[{lost} messages]\n"),
    ] {
        assert!(stdout.contains(&line), "{line:?} in\n{stdout}");
    }
    for (topic, count) in readable_per_topic(&[messages]) {
        let line = format!("{topic}: {count} of {STEPS}");
        assert!(stdout.contains(&line), "{line:?} in\n{stdout}");
    }
    assert!(
        stderr.contains(&format!(
            "fails verification: 1 damaged part of its data ({lost} of the summary's {total} \
             messages cannot be read)"
        )),
        "{stderr}"
    );
    assert!(stderr.contains("softmanip bag recover"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");

    // A chunk whose record length runs past the footer, in an otherwise complete file.
    let (chunk, messages) = layout.chunks[2].clone();
    let mut crafted = source.clone();
    let claimed = 1u64 << 40;
    crafted[chunk.start + 1..chunk.start + 9].copy_from_slice(&claimed.to_le_bytes());
    let output = bag_info(&dir, &crafted, &[]);
    assert!(output.status.success(), "{output:?}");
    let output = bag_info(&dir, &crafted, &["--verify"]);
    let stdout = text(&output.stdout);
    exits_2(&output);
    let readable = total - (messages.end - messages.start);
    for line in [
        format!("Messages readable: {readable} of the summary's {total}\n"),
        format!(
            "chunk 3 at byte {} is damaged: its record length {claimed} runs past the footer",
            chunk.start
        ),
    ] {
        assert!(stdout.contains(&line), "{line:?} in\n{stdout}");
    }
}
