//! `softmanip launch FILE`: runs a ROS 2 YAML launch file, each node as its own process
//! (`softmanip node EXEC --ros-args ...`), output prefixed with the node's name.
//!
//! Supported: `launch: - node: {pkg, exec, name, namespace, param: [{name, value} | {from}],
//! remap: [{from, to}], args, on_exit: shutdown}`. Ctrl-C or SIGTERM stops every node (SIGINT,
//! then SIGKILL after a grace period); a node that fails stops the others and the runner exits
//! with its status; a node with `on_exit: shutdown` that exits stops the others; otherwise the
//! runner exits 0 when every node has finished. A launcher killed outright (SIGKILL) takes its
//! nodes with it: each gets SIGTERM from the kernel (a parent-death signal).

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use serde_yaml::Value;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};

use softmanip_ros::shell;

#[derive(Debug, Clone, Args)]
pub struct LaunchArgs {
    /// A ROS 2 YAML launch file.
    pub file: PathBuf,
    /// Seconds a node gets to exit after SIGINT before it is killed (0 to 86400).
    #[arg(long, default_value_t = 10.0, value_parser = shell::parse_seconds)]
    pub grace_s: f64,
}

/// One `node:` entry.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeEntry {
    pub exec: String,
    pub name: String,
    pub namespace: Option<String>,
    pub args: Vec<String>,
    pub ros_args: Vec<String>,
    pub shutdown_on_exit: bool,
}

fn text(value: &Value, what: &str) -> Result<String> {
    match value {
        Value::String(s) => Ok(s.clone()),
        Value::Number(n) => Ok(n.to_string()),
        Value::Bool(b) => Ok(b.to_string()),
        _ => bail!("{what}: expected a string, got {value:?}"),
    }
}

/// Parses a launch file; relative `from:` parameter files resolve against the file's folder
/// first, then the current directory (as `ros2 launch` resolves them from where it runs).
// One pass over the file's entries, each key checked where it is read (~120 lines).
pub fn parse(text_: &str, base: &Path) -> Result<Vec<NodeEntry>> {
    let root: Value = serde_yaml::from_str(text_).context("not valid YAML")?;
    let entries = root
        .get("launch")
        .and_then(Value::as_sequence)
        .ok_or_else(|| anyhow!("expected a top-level `launch:` list"))?;
    let mut nodes = Vec::new();
    for (i, entry) in entries.iter().enumerate() {
        let Some(node) = entry.get("node") else {
            bail!("launch entry {i}: only `node:` entries are supported");
        };
        let field = |key: &str| node.get(key);
        let exec = text(
            field("exec").ok_or_else(|| anyhow!("launch entry {i}: node has no exec"))?,
            "exec",
        )?;
        if let Some(pkg) = field("pkg") {
            let pkg = text(pkg, "pkg")?;
            if pkg != "softmanip" && pkg != "softmanip_nodes" {
                bail!("launch entry {i}: package {pkg:?} is not softmanip");
            }
        }
        let name = match field("name") {
            Some(v) => text(v, "name")?,
            None => exec.clone(),
        };
        let mut ros_args = vec!["-r".to_owned(), format!("__node:={name}")];
        let namespace = field("namespace")
            .map(|v| text(v, "namespace"))
            .transpose()?;
        if let Some(ns) = &namespace {
            ros_args.extend(["-r".to_owned(), format!("__ns:={ns}")]);
        }
        for param in field("param")
            .and_then(Value::as_sequence)
            .into_iter()
            .flatten()
        {
            if let Some(from) = param.get("from") {
                let from = PathBuf::from(text(from, "param from")?);
                let beside = base.join(&from);
                let path = if from.is_relative() && beside.exists() {
                    beside
                } else {
                    from
                };
                ros_args.extend(["--params-file".to_owned(), path.display().to_string()]);
                continue;
            }
            let pname = text(
                param
                    .get("name")
                    .ok_or_else(|| anyhow!("{name}: param without name"))?,
                "param name",
            )?;
            let value = param
                .get("value")
                .ok_or_else(|| anyhow!("{name}: param {pname} has no value"))?;
            // rcl parses `-p` values as YAML, so a YAML rendering keeps types (lists, numbers).
            let rendered = match value {
                Value::String(s) => s.clone(),
                other => serde_yaml::to_string(other)?.trim().replace('\n', " "),
            };
            let rendered = if let Value::Sequence(items) = value {
                let inner: Vec<String> = items
                    .iter()
                    .map(|v| match v {
                        Value::String(s) => format!("'{s}'"),
                        other => serde_yaml::to_string(other)
                            .map(|s| s.trim().to_owned())
                            .unwrap_or_default(),
                    })
                    .collect();
                format!("[{}]", inner.join(", "))
            } else {
                rendered
            };
            ros_args.extend(["-p".to_owned(), format!("{pname}:={rendered}")]);
        }
        for remap in field("remap")
            .and_then(Value::as_sequence)
            .into_iter()
            .flatten()
        {
            let from = text(
                remap
                    .get("from")
                    .ok_or_else(|| anyhow!("{name}: remap without from"))?,
                "remap from",
            )?;
            let to = text(
                remap
                    .get("to")
                    .ok_or_else(|| anyhow!("{name}: remap without to"))?,
                "remap to",
            )?;
            ros_args.extend(["-r".to_owned(), format!("{from}:={to}")]);
        }
        let args = match field("args") {
            Some(v) => text(v, "args")?
                .split_whitespace()
                .map(str::to_owned)
                .collect(),
            None => Vec::new(),
        };
        let shutdown_on_exit = match field("on_exit") {
            Some(v) => text(v, "on_exit")? == "shutdown",
            None => false,
        };
        nodes.push(NodeEntry {
            exec,
            name,
            namespace,
            args,
            ros_args,
            shutdown_on_exit,
        });
    }
    if nodes.is_empty() {
        bail!("the launch file starts no node");
    }
    Ok(nodes)
}

fn signal(child: &Child, sig: i32) {
    if let Some(pid) = child.id() {
        // SAFETY: kill(2) on a pid we spawned and have not reaped yet.
        unsafe {
            libc::kill(pid as i32, sig);
        }
    }
}

/// Makes the kernel send the node SIGTERM when the launcher dies, even by SIGKILL, so no node
/// outlives it (the recorder then finishes its bag as on Ctrl-C). The death signal follows the
/// thread that forked: nodes are spawned from the runtime's `block_on` thread, the main thread,
/// which lives as long as the launcher.
fn die_with_launcher(command: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        let launcher = std::process::id();
        // SAFETY: between fork and exec the closure makes only async-signal-safe calls (prctl,
        // getppid, _exit) and allocates nothing.
        unsafe {
            command.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The launcher may have died before prctl took effect.
                if libc::getppid() as u32 != launcher {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
    }
}

fn prefix_lines<R: tokio::io::AsyncRead + Unpin + Send + 'static>(
    reader: R,
    name: String,
    stderr: bool,
) {
    tokio::spawn(async move {
        let mut lines = BufReader::new(reader).lines();
        while let Ok(Some(line)) = lines.next_line().await {
            if stderr {
                eprintln!("[{name}] {line}");
            } else {
                println!("[{name}] {line}");
            }
        }
    });
}

/// Runs the launch file; returns the exit code for the process.
pub fn run_launch(args: LaunchArgs) -> Result<i32> {
    shell::runtime()?.block_on(launch(args))
}

// Starts every node, then supervises them in one loop (~110 lines): the children, their exits
// and the shutdown share its state.
async fn launch(args: LaunchArgs) -> Result<i32> {
    let source = std::fs::read_to_string(&args.file)
        .with_context(|| format!("reading {}", args.file.display()))?;
    let base = args.file.parent().unwrap_or(Path::new("."));
    let nodes = parse(&source, base).with_context(|| args.file.display().to_string())?;
    let exe = std::env::current_exe().context("locating the softmanip executable")?;
    // One stamp for every node's default output name, so a run folder and its bag match.
    let stamp = softmanip_ros::stamp::current_stamp();
    let mut children = Vec::new();
    for entry in &nodes {
        let mut command = Command::new(&exe);
        command
            .arg("node")
            .arg(&entry.exec)
            .args(&entry.args)
            .arg("--ros-args")
            .args(&entry.ros_args)
            .env(softmanip_ros::stamp::LAUNCH_STAMP_VAR, &stamp)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .kill_on_drop(true);
        die_with_launcher(&mut command);
        let mut child = command
            .spawn()
            .with_context(|| format!("starting {}", entry.name))?;
        if let Some(out) = child.stdout.take() {
            prefix_lines(out, entry.name.clone(), false);
        }
        if let Some(err) = child.stderr.take() {
            prefix_lines(err, entry.name.clone(), true);
        }
        eprintln!(
            "[launch] started {} ({}) pid {}",
            entry.name,
            entry.exec,
            child.id().unwrap_or(0)
        );
        children.push((entry.clone(), Some(child)));
    }

    let shutdown = shell::shutdown_signal();
    tokio::pin!(shutdown);
    let mut code = 0;
    let mut stopping = false;
    loop {
        if children.iter().all(|(_, c)| c.is_none()) {
            break;
        }
        let (exited, status) = {
            let waits = children
                .iter_mut()
                .enumerate()
                .filter_map(|(i, (_, c))| c.as_mut().map(|c| (i, c)))
                .map(|(i, c)| Box::pin(async move { (i, c.wait().await) }));
            let any = futures::future::select_all(waits);
            tokio::select! {
                r = &mut shutdown, if !stopping => {
                    r?;
                    eprintln!("[launch] interrupted: stopping every node");
                    stopping = true;
                    code = 130;
                    (None, None)
                }
                ((i, status), _, _) = any => (Some(i), Some(status)),
            }
        };
        if let (Some(i), Some(status)) = (exited, status) {
            let (entry, child) = &mut children[i];
            *child = None;
            let status = status.with_context(|| format!("waiting for {}", entry.name))?;
            eprintln!("[launch] {} exited with {status}", entry.name);
            if !stopping && !status.success() {
                eprintln!("[launch] {} failed: stopping the others", entry.name);
                code = status.code().unwrap_or(1);
                stopping = true;
            } else if !stopping && entry.shutdown_on_exit {
                eprintln!(
                    "[launch] {} finished (on_exit: shutdown): stopping the others",
                    entry.name
                );
                stopping = true;
            }
        }
        if stopping {
            for (_, child) in children
                .iter()
                .filter_map(|(e, c)| c.as_ref().map(|c| (e, c)))
            {
                signal(child, libc::SIGINT);
            }
            let grace = Duration::from_secs_f64(args.grace_s);
            for (entry, child) in children.iter_mut() {
                let Some(c) = child.as_mut() else { continue };
                match tokio::time::timeout(grace, c.wait()).await {
                    Ok(status) => eprintln!("[launch] {} exited with {}", entry.name, status?),
                    Err(_) => {
                        eprintln!(
                            "[launch] {} did not stop within {:.0} s: killing it",
                            entry.name,
                            grace.as_secs_f64()
                        );
                        signal(c, libc::SIGKILL);
                        let _ = c.wait().await;
                    }
                }
                *child = None;
            }
        }
    }
    Ok(code)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_ros2_yaml_launch_files() {
        let file = r#"
launch:
  - node:
      pkg: softmanip
      exec: simulator
      name: sim
      namespace: env0
      param:
        - {name: task, value: Pusher-v0}
        - {name: seed, value: 3}
        - {name: envs, value: ["/env0", "/env1"]}
      remap:
        - {from: robot/state, to: /camera/state}
  - node: {pkg: softmanip, exec: ppo_agent, on_exit: shutdown}
"#;
        let nodes = parse(file, Path::new(".")).unwrap();
        assert_eq!(nodes.len(), 2);
        assert_eq!(
            nodes[0].ros_args,
            [
                "-r",
                "__node:=sim",
                "-r",
                "__ns:=env0",
                "-p",
                "task:=Pusher-v0",
                "-p",
                "seed:=3",
                "-p",
                "envs:=['/env0', '/env1']",
                "-r",
                "robot/state:=/camera/state"
            ]
        );
        assert_eq!(nodes[1].name, "ppo_agent");
        assert!(nodes[1].shutdown_on_exit);
        assert!(parse("launch: []", Path::new(".")).is_err());
        assert!(parse("launch:\n  - node: {pkg: other, exec: x}\n", Path::new(".")).is_err());
    }
}
