//! ROS 2 names: validation, resolution of relative and private names, and remapping, as rcl does
//! it, so that a launch file can rename a node, move it to a namespace and rewire its topics
//! (which is how another state source replaces the simulator).

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    #[error("invalid {what} {name:?}: {why}")]
    Invalid {
        what: &'static str,
        name: String,
        why: &'static str,
    },
}

fn invalid(what: &'static str, name: &str, why: &'static str) -> NameError {
    NameError::Invalid {
        what,
        name: name.to_owned(),
        why,
    }
}

/// One token: letters, digits and underscores, not starting with a digit.
fn check_token(what: &'static str, full: &str, token: &str) -> Result<(), NameError> {
    if token.is_empty() {
        return Err(invalid(
            what,
            full,
            "it has an empty token ('//' or a trailing '/')",
        ));
    }
    if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return Err(invalid(
            what,
            full,
            "tokens may hold only letters, digits and '_'",
        ));
    }
    if token.starts_with(|c: char| c.is_ascii_digit()) {
        return Err(invalid(what, full, "a token may not start with a digit"));
    }
    Ok(())
}

/// A node's base name (`agent`).
pub fn validate_node_name(name: &str) -> Result<(), NameError> {
    if name.contains('/') {
        return Err(invalid("node name", name, "it may not contain '/'"));
    }
    check_token("node name", name, name)
}

/// A namespace: absolute, `/` alone or `/a/b`. A relative one gets a leading `/`.
pub fn normalize_namespace(namespace: &str) -> Result<String, NameError> {
    let absolute = if namespace.starts_with('/') {
        namespace.to_owned()
    } else {
        format!("/{namespace}")
    };
    if absolute == "/" {
        return Ok(absolute);
    }
    for token in absolute[1..].split('/') {
        check_token("namespace", namespace, token)?;
    }
    Ok(absolute)
}

/// A node's identity: namespace and name after `__ns` / `__node` remapping.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeIdentity {
    namespace: String,
    name: String,
}

impl NodeIdentity {
    pub fn new(namespace: &str, name: &str) -> Result<Self, NameError> {
        validate_node_name(name)?;
        Ok(Self {
            namespace: normalize_namespace(namespace)?,
            name: name.to_owned(),
        })
    }

    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// `/ns/name`.
    pub fn fully_qualified(&self) -> String {
        if self.namespace == "/" {
            format!("/{}", self.name)
        } else {
            format!("{}/{}", self.namespace, self.name)
        }
    }

    /// Expands a topic name: `/abs` stays, `~` and `~/x` are under the node, anything else is
    /// under the namespace.
    pub fn expand(&self, topic: &str) -> Result<String, NameError> {
        let expanded = if topic.starts_with('/') {
            topic.to_owned()
        } else if topic == "~" {
            self.fully_qualified()
        } else if let Some(rest) = topic.strip_prefix("~/") {
            format!("{}/{rest}", self.fully_qualified())
        } else if self.namespace == "/" {
            format!("/{topic}")
        } else {
            format!("{}/{topic}", self.namespace)
        };
        if expanded.len() < 2 {
            return Err(invalid("topic name", topic, "it is empty"));
        }
        for token in expanded[1..].split('/') {
            check_token("topic name", topic, token)?;
        }
        Ok(expanded)
    }
}

/// A remapping rule `[node:]from:=to`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    /// The rule applies only to this node (base name) when set.
    pub node: Option<String>,
    pub from: String,
    pub to: String,
}

impl Remap {
    /// Parses `from:=to` or `node:from:=to`.
    pub fn parse(rule: &str) -> Result<Self, NameError> {
        let (lhs, to) = rule
            .split_once(":=")
            .ok_or_else(|| invalid("remapping rule", rule, "expected FROM:=TO"))?;
        let (node, from) = match lhs.split_once(':') {
            Some((node, from)) => (Some(node.to_owned()), from),
            None => (None, lhs),
        };
        if from.is_empty() || to.is_empty() {
            return Err(invalid(
                "remapping rule",
                rule,
                "both sides must be non-empty",
            ));
        }
        Ok(Self {
            node,
            from: from.to_owned(),
            to: to.to_owned(),
        })
    }

    fn applies_to(&self, node: &NodeIdentity) -> bool {
        self.node.as_deref().is_none_or(|name| name == node.name())
    }
}

/// Remapping rules that rename the node itself (`__node`, `__name`, `__ns`) are taken out by
/// [`crate::RosArgs`]; these are the topic rules.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Remappings {
    rules: Vec<Remap>,
}

impl Remappings {
    pub fn new(rules: Vec<Remap>) -> Self {
        Self { rules }
    }

    /// The final topic name: expanded, then the first matching rule (in the order given) applied.
    pub fn resolve(&self, node: &NodeIdentity, topic: &str) -> Result<String, NameError> {
        let expanded = node.expand(topic)?;
        for rule in self.rules.iter().filter(|rule| rule.applies_to(node)) {
            if node.expand(&rule.from)? == expanded {
                return node.expand(&rule.to);
            }
        }
        Ok(expanded)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expands_names_like_rcl() {
        let node = NodeIdentity::new("/env3", "simulator").unwrap();
        assert_eq!(node.fully_qualified(), "/env3/simulator");
        assert_eq!(node.expand("robot/state").unwrap(), "/env3/robot/state");
        assert_eq!(node.expand("/clock").unwrap(), "/clock");
        assert_eq!(node.expand("~/debug").unwrap(), "/env3/simulator/debug");
        let root = NodeIdentity::new("", "agent").unwrap();
        assert_eq!(root.namespace(), "/");
        assert_eq!(root.expand("robot/command").unwrap(), "/robot/command");
    }

    #[test]
    fn rejects_bad_names_saying_why() {
        assert_eq!(
            NodeIdentity::new("/a//b", "x").unwrap_err().to_string(),
            "invalid namespace \"/a//b\": it has an empty token ('//' or a trailing '/')"
        );
        assert!(NodeIdentity::new("/", "9lives").is_err());
        assert!(NodeIdentity::new("/", "a-b").is_err());
        let node = NodeIdentity::new("/", "n").unwrap();
        assert!(node.expand("robot state").is_err());
        assert!(node.expand("").is_err());
        assert!(Remap::parse("robot/state").is_err());
    }

    #[test]
    fn remaps_topics() {
        let node = NodeIdentity::new("/env0", "intrinsic_reward").unwrap();
        let remaps = Remappings::new(vec![
            Remap::parse("robot/state:=/camera/robot_state").unwrap(),
            Remap::parse("agent:reward/intrinsic:=/elsewhere").unwrap(),
        ]);
        assert_eq!(
            remaps.resolve(&node, "robot/state").unwrap(),
            "/camera/robot_state"
        );
        assert_eq!(
            remaps.resolve(&node, "reward/intrinsic").unwrap(),
            "/env0/reward/intrinsic"
        );
        let agent = NodeIdentity::new("/env0", "agent").unwrap();
        assert_eq!(
            remaps.resolve(&agent, "reward/intrinsic").unwrap(),
            "/elsewhere"
        );
    }
}
