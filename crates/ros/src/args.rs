//! `--ros-args` on a node's command line, as rcl parses it: everything from `--ros-args` up to
//! `--` (or the end) is for ROS, and there may be several such blocks.

use std::path::PathBuf;

use ros2_client::ParameterValue;

use crate::naming::{NameError, NodeIdentity, Remap, Remappings};
use crate::params::{yaml_to_parameter, ParamError, ParameterFile};

#[derive(Debug, thiserror::Error)]
pub enum ArgsError {
    #[error("--ros-args: {flag} needs a value")]
    MissingValue { flag: String },
    #[error("--ros-args: unknown argument {0:?}")]
    Unknown(String),
    #[error("--ros-args: parameter {0:?}: expected NAME:=VALUE")]
    ParamSyntax(String),
    #[error("--ros-args: parameter {name}: {problem}")]
    ParamValue { name: String, problem: String },
    // The name's problem is part of the message and deliberately not `source()`: a printed
    // cause chain (anyhow's `{:#}`, as `softmanip node` prints errors) would say it twice.
    #[error("--ros-args: {0}")]
    Name(NameError),
    #[error(transparent)]
    ParamFile(#[from] ParamError),
}

impl From<NameError> for ArgsError {
    fn from(err: NameError) -> Self {
        ArgsError::Name(err)
    }
}

/// What `--ros-args` said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-r __node:=NAME` (or `__name`).
    pub node_name: Option<String>,
    /// `-r __ns:=NS`.
    pub namespace: Option<String>,
    /// Topic remapping rules, in order.
    pub remaps: Vec<Remap>,
    /// `--params-file FILE`, in order (later files win).
    pub params_files: Vec<PathBuf>,
    /// `-p [node:]NAME:=VALUE`, in order (they win over files).
    pub params: Vec<(Option<String>, String, ParameterValue)>,
    /// `--log-level LEVEL` (or `name:=LEVEL`), as given.
    pub log_levels: Vec<String>,
    /// False after `--disable-rosout-logs`.
    pub rosout: bool,
}

fn value<'a>(
    flag: &str,
    args: &mut impl Iterator<Item = &'a String>,
) -> Result<&'a String, ArgsError> {
    args.next().ok_or_else(|| ArgsError::MissingValue {
        flag: flag.to_owned(),
    })
}

impl RosArgs {
    /// Splits a command line (without the program name) into the program's own arguments and
    /// the ROS arguments.
    pub fn split(args: &[String]) -> Result<(Vec<String>, RosArgs), ArgsError> {
        let mut own = Vec::new();
        let mut ros = RosArgs {
            rosout: true,
            ..RosArgs::default()
        };
        let mut iter = args.iter();
        let mut in_ros = false;
        while let Some(arg) = iter.next() {
            if arg == "--ros-args" {
                in_ros = true;
                continue;
            }
            if !in_ros {
                own.push(arg.clone());
                continue;
            }
            match arg.as_str() {
                "--" => in_ros = false,
                "-r" | "--remap" => ros.add_remap(value(arg, &mut iter)?)?,
                "-p" | "--param" => ros.add_param(value(arg, &mut iter)?)?,
                "--params-file" => ros.params_files.push(value(arg, &mut iter)?.into()),
                "--log-level" => ros.log_levels.push(value(arg, &mut iter)?.clone()),
                // Accepted for compatibility; these select security and logging back ends that
                // have no counterpart here.
                "-e" | "--enclave" | "--log-config-file" | "--log-file-name" => {
                    value(arg, &mut iter)?;
                }
                "--enable-rosout-logs" => ros.rosout = true,
                "--disable-rosout-logs" => ros.rosout = false,
                "--enable-stdout-logs"
                | "--disable-stdout-logs"
                | "--enable-external-lib-logs"
                | "--disable-external-lib-logs" => {}
                other => return Err(ArgsError::Unknown(other.to_owned())),
            }
        }
        Ok((own, ros))
    }

    fn add_remap(&mut self, rule: &str) -> Result<(), ArgsError> {
        let remap = Remap::parse(rule)?;
        match remap.from.as_str() {
            "__node" | "__name" => self.node_name = Some(remap.to),
            "__ns" => self.namespace = Some(remap.to),
            _ => self.remaps.push(remap),
        }
        Ok(())
    }

    fn add_param(&mut self, assignment: &str) -> Result<(), ArgsError> {
        let (lhs, text) = assignment
            .split_once(":=")
            .ok_or_else(|| ArgsError::ParamSyntax(assignment.to_owned()))?;
        let (node, name) = match lhs.split_once(':') {
            Some((node, name)) => (Some(node.to_owned()), name),
            None => (None, lhs),
        };
        if name.is_empty() {
            return Err(ArgsError::ParamSyntax(assignment.to_owned()));
        }
        // rcl reads the value as YAML, so `-p n:=3` is an integer and `-p s:=abc` a string.
        let yaml: serde_yaml::Value =
            serde_yaml::from_str(text).unwrap_or(serde_yaml::Value::String(text.to_owned()));
        let value = yaml_to_parameter(&yaml).map_err(|problem| ArgsError::ParamValue {
            name: name.to_owned(),
            problem,
        })?;
        self.params.push((node, name.to_owned(), value));
        Ok(())
    }

    /// The node's identity: the defaults the program chose, overridden by `__ns` / `__node`.
    pub fn node_identity(
        &self,
        default_namespace: &str,
        default_name: &str,
    ) -> Result<NodeIdentity, ArgsError> {
        Ok(NodeIdentity::new(
            self.namespace.as_deref().unwrap_or(default_namespace),
            self.node_name.as_deref().unwrap_or(default_name),
        )?)
    }

    pub fn remappings(&self) -> Remappings {
        Remappings::new(self.remaps.clone())
    }

    /// The node's parameter overrides: matching blocks of every params file in order, then
    /// matching `-p` assignments.
    pub fn parameters_for(
        &self,
        node: &NodeIdentity,
    ) -> Result<Vec<(String, ParameterValue)>, ArgsError> {
        let mut merged: Vec<(String, ParameterValue)> = Vec::new();
        let mut set = |name: String, value: ParameterValue| match merged
            .iter_mut()
            .find(|(existing, _)| *existing == name)
        {
            Some(slot) => slot.1 = value,
            None => merged.push((name, value)),
        };
        for path in &self.params_files {
            for (name, value) in ParameterFile::read(path)?.for_node(&node.fully_qualified()) {
                set(name, value);
            }
        }
        for (only_node, name, value) in &self.params {
            if only_node.as_deref().is_none_or(|n| n == node.name()) {
                set(name.clone(), value.clone());
            }
        }
        Ok(merged)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strings(args: &[&str]) -> Vec<String> {
        args.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn splits_and_parses_ros_args() {
        let dir = std::env::temp_dir().join(format!("softmanip-ros-args-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("params.yaml");
        std::fs::write(
            &file,
            "/**:\n  ros__parameters:\n    seed: 1\n/env2/sim:\n  ros__parameters:\n    lambda: 0.5\n",
        )
        .unwrap();
        let args = strings(&[
            "--steps",
            "100",
            "--ros-args",
            "-r",
            "__node:=sim",
            "-r",
            "__ns:=/env2",
            "-r",
            "robot/state:=/other/state",
            "--params-file",
            file.to_str().unwrap(),
            "-p",
            "seed:=9",
            "-p",
            "agent:gamma:=0.99",
            "--log-level",
            "debug",
            "--",
            "--verbose",
        ]);
        let (own, ros) = RosArgs::split(&args).unwrap();
        assert_eq!(own, strings(&["--steps", "100", "--verbose"]));
        let node = ros.node_identity("/", "simulator").unwrap();
        assert_eq!(node.fully_qualified(), "/env2/sim");
        assert_eq!(
            ros.remappings().resolve(&node, "robot/state").unwrap(),
            "/other/state"
        );
        let params = ros.parameters_for(&node).unwrap();
        assert_eq!(
            params,
            vec![
                ("seed".to_owned(), ParameterValue::Integer(9)),
                ("lambda".to_owned(), ParameterValue::Double(0.5)),
            ]
        );
        assert_eq!(ros.log_levels, ["debug"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_arguments_say_what_is_wrong() {
        let err = RosArgs::split(&strings(&["--ros-args", "-r"])).unwrap_err();
        assert_eq!(err.to_string(), "--ros-args: -r needs a value");
        let err = RosArgs::split(&strings(&["--ros-args", "--frobnicate"])).unwrap_err();
        assert_eq!(
            err.to_string(),
            "--ros-args: unknown argument \"--frobnicate\""
        );
        assert!(RosArgs::split(&strings(&["--ros-args", "-p", "x"])).is_err());
        assert!(RosArgs::split(&strings(&["--ros-args", "-p", "x:=[]"])).is_err());
        assert!(
            RosArgs::split(&strings(&["--ros-args", "-r", "__ns:=/a//b"]))
                .unwrap()
                .1
                .node_identity("/", "n")
                .is_err()
        );
        let (_, ros) = RosArgs::split(&strings(&[
            "--ros-args",
            "--params-file",
            "/nonexistent.yaml",
        ]))
        .unwrap();
        let node = ros.node_identity("/", "n").unwrap();
        assert!(ros
            .parameters_for(&node)
            .unwrap_err()
            .to_string()
            .starts_with("/nonexistent.yaml: cannot read"));
    }

    /// Issue 22: printed as a cause chain (anyhow's `{:#}`, as `softmanip node` prints errors),
    /// a bad name said its problem twice.
    #[test]
    fn a_bad_name_says_its_problem_once_in_a_printed_chain() {
        let (_, ros) = RosArgs::split(&strings(&["--ros-args", "-r", "__ns:=bad name"])).unwrap();
        let err = ros.node_identity("/", "n").unwrap_err();
        assert_eq!(
            format!("{:#}", anyhow::Error::from(err)),
            "--ros-args: invalid namespace \"bad name\": tokens may hold only letters, digits and '_'"
        );
        let err = RosArgs::split(&strings(&["--ros-args", "-r", "robot"])).unwrap_err();
        assert_eq!(
            format!("{:#}", anyhow::Error::from(err)),
            "--ros-args: invalid remapping rule \"robot\": expected FROM:=TO"
        );
    }
}
