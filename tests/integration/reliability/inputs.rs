//! Hostile input other than bags: `bag play`'s and `launch`'s duration flags, an oversized
//! `sim rollout`, and body files (a byte-order mark, seeded mutations).

use std::panic::catch_unwind;

use clap::Parser;
use softmanip_seeds::SplitMix64;
use softmanip_sim::{Body, Env, Environment, Task, SHIPPED_BODIES};

use super::Rng;
use crate::util::softmanip;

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
