//! `softmanip render`: draws an episode headless into an animated GIF (or one frame into a PNG),
//! from an action file, a trained run's deterministic policy or a recorded bag's states.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use clap::{ArgGroup, Args};
use softmanip_msgs::topics::{OBJECT_STATE, ROBOT_STATE, STEP_OUTCOME};
use softmanip_msgs::{ObjectState, RobotState, RosMessage, StepOutcome};
use softmanip_ppo::eval::run_episode_frames;
use softmanip_recorder::Bag;
use softmanip_render::{Camera, Frame, Output, RenderOptions, Scene};
use softmanip_run::RunConfig;
use softmanip_sim::{make, Environment};

use super::CliResult;

#[derive(Debug, Args)]
#[command(group(ArgGroup::new("source").required(true).args(["actions", "run", "bag"])))]
pub struct RenderArgs {
    /// Play an action file, `{"actions": [[...], ...]}` as `sim rollout` takes.
    #[arg(long, value_name = "FILE")]
    actions: Option<PathBuf>,
    /// Draw a trained run's deterministic policy (evaluation episode 0 of `softmanip eval`).
    #[arg(long, value_name = "DIR")]
    run: Option<PathBuf>,
    /// With --run: load the policy from this checkpoint folder instead of the run's own.
    #[arg(long, value_name = "DIR", requires = "run")]
    checkpoint: Option<PathBuf>,
    /// Draw a bag's recorded robot/state and object/state (any state source's; the first
    /// namespace's when there are several), with rewards from step/outcome when recorded.
    #[arg(long, value_name = "DIR")]
    bag: Option<PathBuf>,
    /// Task of --actions and --bag [default: Pusher-v0]; with --run it must be the run's.
    #[arg(long)]
    task: Option<String>,
    /// Body of --actions and --bag [default: the task's paper body, e.g. pusher_bot]; with --run
    /// it must be the run's.
    #[arg(long)]
    body: Option<String>,
    /// Reset seed (--actions: Catcher's layout; --run: the evaluation seed, as `eval --seed`).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write: an animated GIF, or with --frame a PNG.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Write only frame K (0 = the first state, counted before --every) as a PNG.
    #[arg(long, value_name = "K")]
    frame: Option<usize>,
    /// GIF frames per second (1 to 50).
    #[arg(long, default_value_t = 30)]
    fps: u32,
    /// Image size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "480x270", value_parser = parse_size)]
    size: (usize, usize),
    /// Draw every N-th state.
    #[arg(long, default_value_t = 1, value_name = "N")]
    every: usize,
    /// `follow` the robot, or one `fixed` view of the whole scene.
    #[arg(long, default_value = "follow")]
    camera: Camera,
    /// No step / reward / return line.
    #[arg(long)]
    no_overlay: bool,
}

/// Largest image side accepted.
const MAX_SIDE: usize = 4096;

fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("{s:?} is not WIDTHxHEIGHT (e.g. 480x270, each 16 to {MAX_SIDE})");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (usize, usize) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
    if !(16..=MAX_SIDE).contains(&w) || !(16..=MAX_SIDE).contains(&h) {
        return Err(bad());
    }
    Ok((w, h))
}

pub fn run(args: RenderArgs) -> CliResult {
    let output = Output {
        path: args.out.clone(),
        frame: args.frame,
        fps: args.fps,
        every: args.every,
        options: RenderOptions {
            width: args.size.0,
            height: args.size.1,
            camera: args.camera,
            overlay: !args.no_overlay,
        },
    };
    let file = output.open()?;
    let episode = if let Some(path) = &args.actions {
        from_actions(&args, path)
    } else if let Some(run) = &args.run {
        from_run(&args, run)
    } else if let Some(bag) = &args.bag {
        from_bag(&args, bag)
    } else {
        unreachable!("clap requires one source")
    };
    let (scene, frames) = match episode {
        Ok(episode) => episode,
        Err(e) => {
            drop(file);
            let _ = std::fs::remove_file(&output.path);
            return Err(e.into());
        }
    };
    println!("{}", output.write(file, &scene, &frames)?);
    Ok(())
}

/// The task and body of --actions and --bag: Pusher-v0 and the task's paper body by default.
fn task_and_body(args: &RenderArgs) -> (String, String) {
    let task = args.task.clone().unwrap_or_else(|| "Pusher-v0".into());
    let body = args.body.clone().unwrap_or_else(|| {
        softmanip_sim::paper_body(&task)
            .unwrap_or("carry_bot")
            .to_string()
    });
    (task, body)
}

fn from_actions(args: &RenderArgs, path: &PathBuf) -> Result<(Scene, Vec<Frame>), String> {
    let (task, body) = task_and_body(args);
    let actions = super::sim::read_actions(path)?;
    let mut env = make(&task, &body).map_err(|e| e.to_string())?;
    env.reset(Some(args.seed));
    let scene = Scene::from_env(&env);
    let mut frames = vec![Frame::from_env(&env, None, 0.0)];
    let mut total = 0.0;
    for (t, action) in actions.iter().enumerate() {
        let outcome = env
            .step(action)
            .map_err(|e| format!("{}: step {t}: {e}", path.display()))?;
        total += outcome.reward;
        frames.push(Frame::from_env(&env, Some(outcome.reward), total));
        if outcome.terminated || outcome.truncated {
            break;
        }
    }
    Ok((scene, frames))
}

fn from_run(args: &RenderArgs, run: &Path) -> Result<(Scene, Vec<Frame>), String> {
    let config = RunConfig::load(run).map_err(|e| format!("{e:#}"))?;
    for (flag, given, actual) in [
        ("--task", &args.task, &config.task),
        ("--body", &args.body, &config.body),
    ] {
        if let Some(given) = given.as_ref().filter(|g| *g != actual) {
            return Err(format!(
                "{flag} {given}: {} is a run of {actual}",
                run.display()
            ));
        }
    }
    run_episode_frames(run, args.checkpoint.as_deref(), args.seed)
}

/// Keys a state message by (episode, step); the simulator's resends repeat a key.
type StepKey = (u32, u64);

fn from_bag(args: &RenderArgs, dir: &Path) -> Result<(Scene, Vec<Frame>), String> {
    let (task, body) = task_and_body(args);
    let env = make(&task, &body).map_err(|e| e.to_string())?;
    let scene = Scene::from_env(&env);
    // The reader's errors name the file already; decoding errors below do not.
    let bag = Bag::open(dir).map_err(|e| e.to_string())?;
    let info = bag.info().map_err(|e| e.to_string())?;
    let topic_of = |suffix: &str, type_name: &str| -> Vec<String> {
        let mut names: Vec<String> = info
            .topics
            .iter()
            .filter(|t| t.topic.ends_with(suffix) && t.type_name == type_name)
            .map(|t| t.topic.clone())
            .collect();
        names.sort();
        names
    };
    let robots = topic_of(ROBOT_STATE.name(), &RobotState::type_name());
    let Some(robot_topic) = robots.first().cloned() else {
        return Err(format!(
            "bag {} has no robot/state topic ({}); nothing to draw",
            dir.display(),
            RobotState::type_name()
        ));
    };
    let namespace = robot_topic.trim_end_matches(ROBOT_STATE.name()).to_string();
    let object_topic = format!("{namespace}{}", OBJECT_STATE.name());
    let outcome_topic = format!("{namespace}{}", STEP_OUTCOME.name());
    if !topic_of(OBJECT_STATE.name(), &ObjectState::type_name()).contains(&object_topic) {
        return Err(format!(
            "bag {} has {robot_topic} but no {object_topic} ({}); nothing to draw",
            dir.display(),
            ObjectState::type_name()
        ));
    }
    let mut robot_states: Vec<RobotState> = Vec::new();
    let mut objects: HashMap<StepKey, Vec<[f64; 2]>> = HashMap::new();
    let mut rewards: HashMap<StepKey, f64> = HashMap::new();
    for message in bag.messages() {
        let m = message.map_err(|e| e.to_string())?;
        let bad = |e: softmanip_recorder::BagError| format!("bag {}: {e}", dir.display());
        if *m.topic == *robot_topic {
            robot_states.push(m.decode::<RobotState>().map_err(bad)?);
        } else if *m.topic == *object_topic {
            let o: ObjectState = m.decode().map_err(bad)?;
            objects
                .entry((o.episode, o.step))
                .or_insert_with(|| pairs(&o.point_positions));
        } else if *m.topic == *outcome_topic {
            let o: StepOutcome = m.decode().map_err(bad)?;
            rewards.insert((o.episode, o.step), o.reward);
        }
    }
    let mut frames = Vec::new();
    let mut seen: HashSet<StepKey> = HashSet::new();
    let mut returns: HashMap<u32, f64> = HashMap::new();
    let mut offsets: HashMap<u32, [i64; 2]> = HashMap::new();
    for state in robot_states {
        let key = (state.episode, state.step);
        if !seen.insert(key) {
            continue;
        }
        let Some(package) = objects.get(&key) else {
            continue;
        };
        // The outcome of step s leads to the state of step s + 1 of the same episode.
        let reward = state
            .step
            .checked_sub(1)
            .and_then(|s| rewards.get(&(state.episode, s)).copied());
        let total = returns.entry(state.episode).or_insert(0.0);
        *total += reward.unwrap_or(0.0);
        let layout_offset = *offsets
            .entry(state.episode)
            .or_insert_with(|| scene.infer_layout_offset(package));
        frames.push(Frame {
            robot: pairs(&state.point_positions),
            package: package.clone(),
            step: state.step,
            reward,
            episode_return: *total,
            layout_offset,
        });
    }
    if frames.is_empty() {
        return Err(format!(
            "bag {}: no robot/state has an object/state of the same step",
            dir.display()
        ));
    }
    if let Err(e) = scene.check(&frames[0]) {
        return Err(format!(
            "bag {} does not fit {task} with body {body} ({e}); give the --task and --body it was recorded with",
            dir.display()
        ));
    }
    Ok((scene, frames))
}

fn pairs(interleaved: &[f64]) -> Vec<[f64; 2]> {
    interleaved.chunks_exact(2).map(|p| [p[0], p[1]]).collect()
}

/// `softmanip eval`, with `--render FILE` drawing evaluation episode 0 after the evaluation.
pub fn eval(args: softmanip_ppo::EvalArgs) -> CliResult {
    let output = args.render.as_ref().map(|path| Output {
        path: path.clone(),
        frame: None,
        fps: 30,
        every: 1,
        options: RenderOptions::default(),
    });
    let file = output.as_ref().map(Output::open).transpose()?;
    let (run, seed) = (args.run.clone(), args.seed);
    let evaluated = softmanip_ppo::run_eval(args).map_err(|e| format!("{e:#}"));
    if let (Some(output), Some(file)) = (output, file) {
        if let Err(e) = &evaluated {
            drop(file);
            let _ = std::fs::remove_file(&output.path);
            return Err(e.clone().into());
        }
        let (scene, frames) = run_episode_frames(&run, None, seed)?;
        println!("{}", output.write(file, &scene, &frames)?);
    }
    evaluated.map(|_| ()).map_err(Into::into)
}
