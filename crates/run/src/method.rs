//! The eight exploration methods of the paper's Table I, by the names the command line, the
//! parameter files and `config.json` use.

use anyhow::{anyhow, Result};
use serde::{Deserialize, Serialize};
use softmanip_intrinsic::IntrinsicMethod;

/// Which exploration method the agent trains with (the eight methods of the paper's Table I).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Extrinsic reward only, state-independent Gaussian exploration.
    Ppo,
    /// Extrinsic reward only, generalised state-dependent exploration (SB3's `use_sde=True`).
    Gsde,
    /// Plus one RND bonus over the whole state.
    Rnd,
    /// Plus λr·RND(robot state) + λo·RND(object state) (the paper's method).
    DecomposedRnd,
    /// Plus E3B's elliptical episodic bonus.
    E3b,
    /// Plus NGU-style episodic pseudo-counts.
    PseudoCounts,
    /// Plus the variance of an ensemble of forward models.
    Disagreement,
    /// Plus NGU's lifelong (RND) × episodic (pseudo-count) bonus.
    Ngu,
}

impl Method {
    pub const ALL: [Method; 8] = [
        Method::Ppo,
        Method::Gsde,
        Method::Rnd,
        Method::DecomposedRnd,
        Method::E3b,
        Method::PseudoCounts,
        Method::Disagreement,
        Method::Ngu,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Method::Ppo => "ppo",
            Method::Gsde => "gsde",
            Method::Rnd => "rnd",
            Method::DecomposedRnd => "decomposed-rnd",
            Method::E3b => "e3b",
            Method::PseudoCounts => "pseudo-counts",
            Method::Disagreement => "disagreement",
            Method::Ngu => "ngu",
        }
    }

    /// The intrinsic reward the method adds (none for ppo and gsde).
    pub fn intrinsic(self) -> Option<IntrinsicMethod> {
        Some(match self {
            Method::Ppo | Method::Gsde => return None,
            Method::Rnd => IntrinsicMethod::Rnd,
            Method::DecomposedRnd => IntrinsicMethod::DecomposedRnd,
            Method::E3b => IntrinsicMethod::E3b,
            Method::PseudoCounts => IntrinsicMethod::PseudoCounts,
            Method::Disagreement => IntrinsicMethod::Disagreement,
            Method::Ngu => IntrinsicMethod::Ngu,
        })
    }

    /// Whether the method adds an intrinsic reward (all but ppo and gsde).
    pub fn has_intrinsic(self) -> bool {
        self.intrinsic().is_some()
    }

    /// Whether the policy explores with gSDE.
    pub fn uses_sde(self) -> bool {
        self == Method::Gsde
    }
}

impl std::str::FromStr for Method {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        Method::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Method::ALL.iter().map(|m| m.as_str()).collect();
                anyhow!(
                    "unknown method {s:?} (expected one of {})",
                    names.join(", ")
                )
            })
    }
}
