//! ROS 2 parameter files (`node: ros__parameters: {...}`), as `--params-file` reads them.
//!
//! Keys above `ros__parameters` name the node, fully qualified or with wildcards: `/**` (any
//! node), `/ns/*` (one token), and nested namespaces (`env0: simulator: ros__parameters:`).
//! Nested maps below it become dotted names (`ppo: {lr: 3e-4}` → `ppo.lr`).

use std::path::Path;

use ros2_client::ParameterValue;
use serde_yaml::Value;

#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    #[error("{source_name}: cannot read: {detail}")]
    Read { source_name: String, detail: String },
    #[error("{source_name}: not valid YAML: {detail}")]
    Yaml { source_name: String, detail: String },
    #[error("{source_name}: {place}: {problem}")]
    Shape {
        source_name: String,
        place: String,
        problem: String,
    },
}

/// Parameters for the nodes that match `pattern`.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterBlock {
    /// Fully qualified node name or wildcard pattern, always starting with `/`.
    pub pattern: String,
    pub parameters: Vec<(String, ParameterValue)>,
}

/// A parsed parameter file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParameterFile {
    pub blocks: Vec<ParameterBlock>,
}

const ROS_PARAMETERS: &str = "ros__parameters";

impl ParameterFile {
    pub fn read(path: &Path) -> Result<Self, ParamError> {
        let source_name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|err| ParamError::Read {
            source_name: source_name.clone(),
            detail: err.to_string(),
        })?;
        Self::parse(&text, &source_name)
    }

    /// Parses file text; `source_name` is used in error messages.
    pub fn parse(text: &str, source_name: &str) -> Result<Self, ParamError> {
        let root: Value = serde_yaml::from_str(text).map_err(|err| ParamError::Yaml {
            source_name: source_name.to_owned(),
            detail: err.to_string(),
        })?;
        let mut file = ParameterFile::default();
        let shape = |place: &str, problem: String| ParamError::Shape {
            source_name: source_name.to_owned(),
            place: place.to_owned(),
            problem,
        };
        let Value::Mapping(map) = root else {
            return Err(shape(
                "top level",
                "expected a map of node names".to_owned(),
            ));
        };
        collect_nodes(&map, "", &mut file, &shape)?;
        Ok(file)
    }

    /// The parameters for one node (fully qualified name), later blocks overriding earlier ones.
    pub fn for_node(&self, fully_qualified: &str) -> Vec<(String, ParameterValue)> {
        let mut merged: Vec<(String, ParameterValue)> = Vec::new();
        for block in self
            .blocks
            .iter()
            .filter(|b| pattern_matches(&b.pattern, fully_qualified))
        {
            for (name, value) in &block.parameters {
                match merged.iter_mut().find(|(existing, _)| existing == name) {
                    Some(slot) => slot.1 = value.clone(),
                    None => merged.push((name.clone(), value.clone())),
                }
            }
        }
        merged
    }
}

fn key_text(key: &Value) -> Option<String> {
    match key {
        Value::String(s) => Some(s.clone()),
        _ => None,
    }
}

fn collect_nodes(
    map: &serde_yaml::Mapping,
    prefix: &str,
    file: &mut ParameterFile,
    shape: &dyn Fn(&str, String) -> ParamError,
) -> Result<(), ParamError> {
    for (key, value) in map {
        let key = key_text(key)
            .ok_or_else(|| shape(prefix, format!("node key {key:?} is not a string")))?;
        if key == ROS_PARAMETERS {
            let pattern = if prefix.is_empty() {
                return Err(shape(
                    ROS_PARAMETERS,
                    "ros__parameters must sit under a node name".to_owned(),
                ));
            } else {
                prefix.to_owned()
            };
            let Value::Mapping(params) = value else {
                return Err(shape(&pattern, "ros__parameters is not a map".to_owned()));
            };
            let mut parameters = Vec::new();
            collect_parameters(params, "", &pattern, &mut parameters, shape)?;
            file.blocks.push(ParameterBlock {
                pattern,
                parameters,
            });
            continue;
        }
        let path = format!("{}/{}", prefix, key.trim_matches('/'));
        match value {
            Value::Mapping(inner) => collect_nodes(inner, &path, file, shape)?,
            _ => {
                return Err(shape(
                    &path,
                    "expected a node (a map holding ros__parameters)".to_owned(),
                ))
            }
        }
    }
    Ok(())
}

fn collect_parameters(
    map: &serde_yaml::Mapping,
    prefix: &str,
    node: &str,
    out: &mut Vec<(String, ParameterValue)>,
    shape: &dyn Fn(&str, String) -> ParamError,
) -> Result<(), ParamError> {
    for (key, value) in map {
        let key = key_text(key)
            .ok_or_else(|| shape(node, format!("parameter key {key:?} is not a string")))?;
        let name = if prefix.is_empty() {
            key
        } else {
            format!("{prefix}.{key}")
        };
        if let Value::Mapping(inner) = value {
            collect_parameters(inner, &name, node, out, shape)?;
        } else {
            let value = yaml_to_parameter(value)
                .map_err(|problem| shape(&format!("{node} parameter {name}"), problem))?;
            out.push((name, value));
        }
    }
    Ok(())
}

/// Converts one YAML value to a ROS 2 parameter value, as rcl_yaml_param_parser types it.
pub fn yaml_to_parameter(value: &Value) -> Result<ParameterValue, String> {
    match value {
        Value::Bool(b) => Ok(ParameterValue::Boolean(*b)),
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                Ok(ParameterValue::Integer(i))
            } else {
                n.as_f64()
                    .map(ParameterValue::Double)
                    .ok_or_else(|| format!("number {n} is out of range"))
            }
        }
        Value::String(s) => Ok(ParameterValue::String(s.clone())),
        Value::Sequence(items) => sequence_to_parameter(items),
        Value::Null => Err("has no value (null); ROS 2 parameters need one".to_owned()),
        Value::Mapping(_) => Err("is a map, expected a value".to_owned()),
        Value::Tagged(tagged) => yaml_to_parameter(&tagged.value),
    }
}

fn sequence_to_parameter(items: &[Value]) -> Result<ParameterValue, String> {
    let Some(first) = items.first() else {
        return Err("is an empty list, whose element type ROS 2 cannot tell".to_owned());
    };
    let mixed = || "mixes element types; ROS 2 arrays hold one type".to_owned();
    match first {
        Value::Bool(_) => items
            .iter()
            .map(|v| v.as_bool().ok_or_else(mixed))
            .collect::<Result<_, _>>()
            .map(ParameterValue::BooleanArray),
        Value::String(_) => items
            .iter()
            .map(|v| v.as_str().map(str::to_owned).ok_or_else(mixed))
            .collect::<Result<_, _>>()
            .map(ParameterValue::StringArray),
        Value::Number(n) if n.is_i64() => items
            .iter()
            .map(|v| v.as_i64().ok_or_else(mixed))
            .collect::<Result<_, _>>()
            .map(ParameterValue::IntegerArray),
        Value::Number(_) => items
            .iter()
            // rcl reads `[1.5, 2]` as doubles: integers are promoted in a double array.
            .map(|v| v.as_f64().ok_or_else(mixed))
            .collect::<Result<_, _>>()
            .map(ParameterValue::DoubleArray),
        _ => Err("holds lists or maps; ROS 2 arrays hold plain values".to_owned()),
    }
}

/// rcl's node-name wildcards: `*` matches one token, `**` any number (including none).
pub fn pattern_matches(pattern: &str, fully_qualified: &str) -> bool {
    let pattern: Vec<&str> = pattern.trim_start_matches('/').split('/').collect();
    let name: Vec<&str> = fully_qualified.trim_start_matches('/').split('/').collect();
    fn matches(pattern: &[&str], name: &[&str]) -> bool {
        match (pattern.first(), name.first()) {
            (None, None) => true,
            (Some(&"**"), _) => {
                matches(&pattern[1..], name) || (!name.is_empty() && matches(pattern, &name[1..]))
            }
            (Some(&"*"), Some(_)) => matches(&pattern[1..], &name[1..]),
            (Some(p), Some(n)) if p == n => matches(&pattern[1..], &name[1..]),
            _ => false,
        }
    }
    matches(&pattern, &name)
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = r#"
/**:
  ros__parameters:
    use_sim_time: true
    seed: 1
intrinsic_reward:
  ros__parameters:
    lambda_robot: 0.5
    lambda_object: 1
    rnd:
      hidden: [64, 64]
      lr: 1.0e-4
env0:
  simulator:
    ros__parameters:
      task: "Pusher-v0"
      seed: 7
      weights: [1.0, 2]
"#;

    #[test]
    fn parses_rcl_style_files() {
        let file = ParameterFile::parse(FILE, "test.yaml").unwrap();
        assert_eq!(file.blocks.len(), 3);
        let reward = file.for_node("/intrinsic_reward");
        assert!(reward.contains(&("use_sim_time".into(), ParameterValue::Boolean(true))));
        assert!(reward.contains(&("lambda_object".into(), ParameterValue::Integer(1))));
        assert!(reward.contains(&(
            "rnd.hidden".into(),
            ParameterValue::IntegerArray(vec![64, 64])
        )));
        assert!(reward.contains(&("rnd.lr".into(), ParameterValue::Double(1.0e-4))));
        let sim = file.for_node("/env0/simulator");
        assert!(sim.contains(&("seed".into(), ParameterValue::Integer(7))));
        assert!(sim.contains(&(
            "weights".into(),
            ParameterValue::DoubleArray(vec![1.0, 2.0])
        )));
        assert_eq!(sim.iter().filter(|(n, _)| n == "seed").count(), 1);
        assert!(!file
            .for_node("/env1/simulator")
            .iter()
            .any(|(n, _)| n == "task"));
    }

    #[test]
    fn wildcards() {
        assert!(pattern_matches("/**", "/a/b/c"));
        assert!(pattern_matches("/*/simulator", "/env3/simulator"));
        assert!(!pattern_matches("/*/simulator", "/simulator"));
        assert!(pattern_matches("/**/simulator", "/simulator"));
        assert!(!pattern_matches("/agent", "/env0/agent"));
    }

    #[test]
    fn bad_files_name_the_problem() {
        let err =
            ParameterFile::parse("node:\n  ros__parameters:\n    x: []\n", "p.yaml").unwrap_err();
        assert_eq!(
            err.to_string(),
            "p.yaml: /node parameter x: is an empty list, whose element type ROS 2 cannot tell"
        );
        let err = ParameterFile::parse("node:\n  ros__parameters:\n    x: [1, a]\n", "p.yaml")
            .unwrap_err();
        assert!(err.to_string().contains("mixes element types"), "{err}");
        assert!(ParameterFile::parse("node: 3\n", "p.yaml").is_err());
        assert!(ParameterFile::parse("- a\n", "p.yaml").is_err());
        assert!(ParameterFile::parse("a: [\n", "p.yaml")
            .unwrap_err()
            .to_string()
            .starts_with("p.yaml: not valid YAML"));
    }
}
