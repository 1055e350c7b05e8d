//! The DDS context, configured from the standard ROS 2 environment variables.

use std::net::{IpAddr, Ipv4Addr};

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::Context;

/// The highest domain id ROS 2 accepts (the RTPS port formula overflows above it).
pub const MAX_DOMAIN_ID: u16 = 232;

#[derive(Debug, thiserror::Error)]
pub enum EnvironmentError {
    #[error("ROS_DOMAIN_ID={0:?} is not a domain id (an integer from 0 to {MAX_DOMAIN_ID})")]
    DomainId(String),
    #[error("ROS_LOCALHOST_ONLY={0:?}: expected 0 or 1")]
    LocalhostOnly(String),
    #[error(
        "ROS_AUTOMATIC_DISCOVERY_RANGE={0:?}: expected SUBNET, LOCALHOST, OFF or SYSTEM_DEFAULT"
    )]
    DiscoveryRange(String),
    #[error("ROS_AUTOMATIC_DISCOVERY_RANGE=OFF (no automatic discovery) is not supported by softmanip nodes; use LOCALHOST")]
    DiscoveryOff,
    #[error("could not create the DDS participant on domain {domain_id}: {detail}")]
    Participant { domain_id: u16, detail: String },
}

/// Where discovery may reach.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// Every interface (ROS 2's default, `SUBNET`).
    Subnet,
    /// Loopback only.
    Localhost,
}

/// The DDS settings a ROS 2 node takes from its environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DdsEnvironment {
    pub domain_id: u16,
    pub discovery: DiscoveryRange,
}

impl DdsEnvironment {
    /// Reads `ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE` and the older `ROS_LOCALHOST_ONLY`.
    pub fn from_env() -> Result<Self, EnvironmentError> {
        Self::from_lookup(|name| std::env::var(name).ok())
    }

    /// As [`DdsEnvironment::from_env`], with the variables looked up by `lookup` (for tests and
    /// launch files that pass an environment explicitly).
    pub fn from_lookup(lookup: impl Fn(&str) -> Option<String>) -> Result<Self, EnvironmentError> {
        let domain_id = match lookup("ROS_DOMAIN_ID").map(|v| v.trim().to_owned()) {
            None => 0,
            Some(value) if value.is_empty() => 0,
            Some(value) => value
                .parse::<u16>()
                .ok()
                .filter(|id| *id <= MAX_DOMAIN_ID)
                .ok_or(EnvironmentError::DomainId(value))?,
        };
        let localhost_only = match lookup("ROS_LOCALHOST_ONLY").as_deref().map(str::trim) {
            None | Some("") | Some("0") => false,
            Some("1") => true,
            Some(other) => return Err(EnvironmentError::LocalhostOnly(other.to_owned())),
        };
        let range = lookup("ROS_AUTOMATIC_DISCOVERY_RANGE");
        let discovery = match range.as_deref().map(str::trim) {
            // ROS_LOCALHOST_ONLY=1 narrows the default; an explicit range wins (as in Jazzy).
            None | Some("") | Some("SYSTEM_DEFAULT") if localhost_only => DiscoveryRange::Localhost,
            None | Some("") | Some("SYSTEM_DEFAULT") | Some("SUBNET") => DiscoveryRange::Subnet,
            Some("LOCALHOST") => DiscoveryRange::Localhost,
            Some("OFF") => return Err(EnvironmentError::DiscoveryOff),
            Some(other) => return Err(EnvironmentError::DiscoveryRange(other.to_owned())),
        };
        Ok(Self {
            domain_id,
            discovery,
        })
    }

    /// Creates the ros2-client context. With `Localhost`, RustDDS joins multicast, sends and
    /// advertises locators on the loopback interface only.
    pub fn open_context(&self) -> Result<Context, EnvironmentError> {
        let mut builder = DomainParticipantBuilder::new(self.domain_id);
        if self.discovery == DiscoveryRange::Localhost {
            builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
        }
        let participant = builder
            .build()
            .map_err(|err| EnvironmentError::Participant {
                domain_id: self.domain_id,
                detail: err.to_string(),
            })?;
        Context::from_domain_participant(participant).map_err(|err| EnvironmentError::Participant {
            domain_id: self.domain_id,
            detail: err.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(vars: &[(&str, &str)]) -> Result<DdsEnvironment, EnvironmentError> {
        let vars: Vec<(String, String)> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        DdsEnvironment::from_lookup(|name| {
            vars.iter().find(|(k, _)| k == name).map(|(_, v)| v.clone())
        })
    }

    #[test]
    fn reads_the_ros2_variables() {
        assert_eq!(
            env(&[]).unwrap(),
            DdsEnvironment {
                domain_id: 0,
                discovery: DiscoveryRange::Subnet
            }
        );
        let local = env(&[("ROS_DOMAIN_ID", "42"), ("ROS_LOCALHOST_ONLY", "1")]).unwrap();
        assert_eq!(local.domain_id, 42);
        assert_eq!(local.discovery, DiscoveryRange::Localhost);
        let range = env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")]).unwrap();
        assert_eq!(range.discovery, DiscoveryRange::Localhost);
        let explicit = env(&[
            ("ROS_LOCALHOST_ONLY", "1"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
        ])
        .unwrap();
        assert_eq!(explicit.discovery, DiscoveryRange::Subnet);
    }

    #[test]
    fn rejects_bad_values_by_name() {
        let err = env(&[("ROS_DOMAIN_ID", "300")]).unwrap_err();
        assert_eq!(
            err.to_string(),
            "ROS_DOMAIN_ID=\"300\" is not a domain id (an integer from 0 to 232)"
        );
        assert!(env(&[("ROS_DOMAIN_ID", "x")]).is_err());
        assert!(env(&[("ROS_LOCALHOST_ONLY", "yes")]).is_err());
        assert!(matches!(
            env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")]),
            Err(EnvironmentError::DiscoveryOff)
        ));
        assert!(env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "lan")]).is_err());
    }
}
