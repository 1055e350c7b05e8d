//! `cargo bench -p softmanip-recorder`: the bag write rate, as `softmanip bench recorder` prints it.
//! Optional arguments: STEPS (default 20000; five messages per step).

use softmanip_recorder::{bench_recorder, BenchOptions, ChunkCompression, WriterOptions};

fn main() {
    let steps = std::env::args()
        .skip(1)
        .find_map(|arg| arg.parse::<u64>().ok())
        .unwrap_or(20_000);
    let root =
        std::env::temp_dir().join(format!("softmanip-recorder-bench-{}", std::process::id()));
    let cases = [
        ("zstd, 1 thread", WriterOptions::default()),
        (
            "zstd, 2 worker threads",
            WriterOptions {
                compression_threads: 2,
                ..WriterOptions::default()
            },
        ),
        (
            "lz4",
            WriterOptions {
                compression: ChunkCompression::Lz4,
                ..WriterOptions::default()
            },
        ),
    ];
    for (index, (label, writer)) in cases.into_iter().enumerate() {
        let options = BenchOptions {
            steps,
            writer,
            ..BenchOptions::new(root.join(format!("bag{index}")))
        };
        match bench_recorder(&options) {
            Ok(report) => println!("{label}: {report}"),
            Err(err) => {
                eprintln!("{label}: {err}");
                std::process::exit(1);
            }
        }
    }
    let _ = std::fs::remove_dir_all(&root);
}
