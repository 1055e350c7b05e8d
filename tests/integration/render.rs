//! `softmanip render`: GIFs and PNGs of action files and bags, and one-line errors for bad input.

use std::path::Path;

use softmanip_msgs::{Header, ObjectState, RobotState, StepOutcome, Time};
use softmanip_recorder::{BagWriter, OfferedQos, WriterOptions};
use softmanip_sim::Environment;

use crate::util::{scratch_dir, softmanip};

fn stderr(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn succeeded(output: &std::process::Output, what: &str) {
    assert!(output.status.success(), "{what} failed: {}", stderr(output));
}

/// Exit status 2 with one line on stderr that mentions `needle`.
fn fails_with(output: &std::process::Output, needle: &str) {
    let err = stderr(output);
    assert_eq!(output.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains(needle), "{needle:?} not in {err}");
}

/// Frames and size of a GIF.
fn gif_frames(path: &Path) -> (usize, (u16, u16)) {
    let file = std::fs::File::open(path).unwrap();
    let mut reader = gif::DecodeOptions::new().read_info(file).unwrap();
    let size = (reader.width(), reader.height());
    let mut frames = 0;
    while reader.read_next_frame().unwrap().is_some() {
        frames += 1;
    }
    (frames, size)
}

fn write_actions(path: &Path, steps: usize, actuators: usize) {
    let actions: Vec<Vec<f64>> = (0..steps)
        .map(|t| {
            (0..actuators)
                .map(|i| 1.1 + 0.5 * ((t as f64) / 5.0 + i as f64).sin())
                .collect()
        })
        .collect();
    std::fs::write(path, serde_json::json!({ "actions": actions }).to_string()).unwrap();
}

#[test]
fn action_files_render_to_gifs_and_pngs_as_asked() {
    let dir = scratch_dir("render-actions");
    let actions = dir.join("actions.json");
    write_actions(&actions, 40, 12);
    let gif = dir.join("a.gif");
    let args = |out: &Path| {
        vec![
            "render".to_string(),
            "--actions".into(),
            actions.display().to_string(),
            "--task".into(),
            "Pusher-v0".into(),
            "--body".into(),
            "carry_bot".into(),
            "--size".into(),
            "160x90".into(),
            "--every".into(),
            "3".into(),
            "--fps".into(),
            "20".into(),
            "--out".into(),
            out.display().to_string(),
        ]
    };
    let run = |a: Vec<String>| softmanip(&a.iter().map(String::as_str).collect::<Vec<_>>());
    succeeded(&run(args(&gif)), "render --actions");
    // 41 states (the reset and 40 steps), every third: 14 frames.
    assert_eq!(gif_frames(&gif), (14, (160, 90)));
    let again = dir.join("b.gif");
    succeeded(&run(args(&again)), "render --actions again");
    assert_eq!(std::fs::read(&gif).unwrap(), std::fs::read(&again).unwrap());

    let png = dir.join("f.png");
    let mut frame_args = args(&png);
    frame_args.extend([
        "--frame".into(),
        "7".into(),
        "--camera".into(),
        "fixed".into(),
    ]);
    succeeded(&run(frame_args), "render --frame");
    let decoder = png::Decoder::new(std::fs::File::open(&png).unwrap());
    let info = decoder.read_info().unwrap();
    assert_eq!((info.info().width, info.info().height), (160, 90));
    let mut past = args(&dir.join("g.png"));
    past.extend(["--frame".into(), "41".into()]);
    fails_with(&run(past), "--frame 41 is past the episode's last state");
}

fn interleave(points: &[[f64; 2]]) -> Vec<f64> {
    points.iter().flat_map(|p| [p[0], p[1]]).collect()
}

/// A bag as any state source would record it: 12 steps of Pusher-v0 with pusher_bot.
fn write_state_bag(dir: &Path, with_states: bool) {
    let mut env = softmanip_sim::make("Pusher-v0", "pusher_bot").unwrap();
    env.reset(Some(0));
    let qos = OfferedQos::RCLCPP_DEFAULT;
    let mut writer = BagWriter::create(dir, WriterOptions::default()).unwrap();
    let outcome = writer
        .add_topic_for::<StepOutcome>("/step/outcome", &qos)
        .unwrap();
    let topics = with_states.then(|| {
        (
            writer
                .add_topic_for::<RobotState>("/robot/state", &qos)
                .unwrap(),
            writer
                .add_topic_for::<ObjectState>("/object/state", &qos)
                .unwrap(),
        )
    });
    let action = vec![1.4; env.action_dim()];
    for step in 0..=12u64 {
        let header = Header::new(Time::from_nanos(step as i64 * 10_000_000), "world");
        let t = 1_000 + step * 10;
        if let Some((robot, object)) = topics {
            let r = env.robot_state();
            let o = env.object_state();
            let robot_msg = RobotState {
                header: header.clone(),
                step,
                point_positions: interleave(&r.positions),
                point_velocities: interleave(&r.velocities),
                ..Default::default()
            };
            let object_msg = ObjectState {
                header: header.clone(),
                step,
                point_positions: interleave(&o.positions),
                point_velocities: interleave(&o.velocities),
                ..Default::default()
            };
            writer.write_message(robot, t, t, &robot_msg).unwrap();
            writer
                .write_message(object, t + 1, t + 1, &object_msg)
                .unwrap();
        }
        if step < 12 {
            let out = env.step(&action).unwrap();
            let msg = StepOutcome {
                header,
                step,
                reward: out.reward,
                ..Default::default()
            };
            writer.write_message(outcome, t + 2, t + 2, &msg).unwrap();
        }
    }
    writer.finish().unwrap();
}

#[test]
fn bags_render_from_their_state_topics() {
    let dir = scratch_dir("render-bag");
    let bag = dir.join("states");
    write_state_bag(&bag, true);
    let gif = dir.join("bag.gif");
    let render = |body: &str, out: &Path| {
        softmanip(&[
            "render",
            "--bag",
            bag.to_str().unwrap(),
            "--body",
            body,
            "--size",
            "120x80",
            "--out",
            out.to_str().unwrap(),
        ])
    };
    succeeded(&render("pusher_bot", &gif), "render --bag");
    assert_eq!(gif_frames(&gif), (13, (120, 80)));
    // The wrong body does not fit the recorded points.
    let wrong = dir.join("wrong.gif");
    fails_with(&render("carry_bot", &wrong), "give the --task and --body");
    assert!(!wrong.exists(), "a failed render leaves no file");
}

#[test]
fn bad_input_gets_one_line_and_exit_2() {
    let dir = scratch_dir("render-bad");
    // A bag without state topics.
    let bag = dir.join("no-states");
    write_state_bag(&bag, false);
    let out = dir.join("x.gif");
    fails_with(
        &softmanip(&[
            "render",
            "--bag",
            bag.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        "has no robot/state topic",
    );
    // A missing bag, named once (the reader's error already names it).
    let missing = dir.join("missing");
    let output = softmanip(&[
        "render",
        "--bag",
        missing.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    fails_with(&output, "no bag at");
    assert_eq!(
        stderr(&output).matches(missing.to_str().unwrap()).count(),
        1,
        "{}",
        stderr(&output)
    );
    // A run of another task.
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    let config = softmanip_run::RunConfig {
        task: "Pusher-v0".into(),
        body: "carry_bot".into(),
        method: softmanip_run::Method::Ppo,
        seed: 0,
        total_steps: 1000,
        params: softmanip_run::Params::default(),
    };
    std::fs::write(
        run.join("config.json"),
        serde_json::to_string(&config).unwrap(),
    )
    .unwrap();
    fails_with(
        &softmanip(&[
            "render",
            "--run",
            run.to_str().unwrap(),
            "--task",
            "Carrier-v0",
            "--out",
            out.to_str().unwrap(),
        ]),
        "is a run of Pusher-v0",
    );
    // An output path that cannot be written.
    let actions = dir.join("actions.json");
    write_actions(&actions, 3, 12);
    fails_with(
        &softmanip(&[
            "render",
            "--actions",
            actions.to_str().unwrap(),
            "--out",
            dir.join("missing/dir/x.gif").to_str().unwrap(),
        ]),
        "cannot write",
    );
    fails_with(
        &softmanip(&[
            "eval",
            "--run",
            run.to_str().unwrap(),
            "--render",
            dir.join("missing/x.gif").to_str().unwrap(),
        ]),
        "cannot write",
    );
    // Clap's own usage errors exit 2 too.
    let bad_size = softmanip(&[
        "render",
        "--actions",
        actions.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--size",
        "10x5000",
    ]);
    assert_eq!(bad_size.status.code(), Some(2));
    assert!(stderr(&bad_size).contains("WIDTHxHEIGHT"));
    assert!(!out.exists());
}

/// A tiny trained run: `eval --render` and `render --run` draw the same evaluation episode.
#[test]
fn trained_runs_render_their_evaluation_episode() {
    let dir = scratch_dir("render-run");
    let run = dir.join("run");
    let smoke = crate::util::root().join("params/smoke.toml");
    succeeded(
        &softmanip(&[
            "train",
            "--task",
            "Pusher-v0",
            "--method",
            "ppo",
            "--steps",
            "512",
            "--params",
            smoke.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
            "--quiet",
        ]),
        "train",
    );
    let from_eval = dir.join("eval.gif");
    let eval = softmanip(&[
        "eval",
        "--run",
        run.to_str().unwrap(),
        "--episodes",
        "1",
        "--render",
        from_eval.to_str().unwrap(),
    ]);
    succeeded(&eval, "eval --render");
    let from_render = dir.join("render.gif");
    succeeded(
        &softmanip(&[
            "render",
            "--run",
            run.to_str().unwrap(),
            "--checkpoint",
            run.join("checkpoint").to_str().unwrap(),
            "--out",
            from_render.to_str().unwrap(),
        ]),
        "render --run --checkpoint",
    );
    let gif = std::fs::read(&from_eval).unwrap();
    assert_eq!(gif, std::fs::read(&from_render).unwrap());
    // Pusher-v0 episodes are 500 steps unless the task ends them early: the reset state and
    // one state per step.
    let (frames, size) = gif_frames(&from_eval);
    assert_eq!(size, (480, 270));
    assert!((2..=501).contains(&frames), "{frames} frames");
    let missing = dir.join("nothing");
    fails_with(
        &softmanip(&[
            "render",
            "--run",
            run.to_str().unwrap(),
            "--checkpoint",
            missing.to_str().unwrap(),
            "--out",
            dir.join("x.gif").to_str().unwrap(),
        ]),
        "loading the policy",
    );
}
