//! Where the libraries meet DDS, for every node that needs it: [`dds_env::DdsEnv`] (an
//! `Environment` over a state source's topics, so the trainer runs unchanged against the
//! simulator node, a replayed bag or a real robot), the observation assembly and pairing of
//! state messages into steps, the reader tasks that count what they drop, the topic names, and
//! the RViz [`markers`] built from a simulator state.

pub mod dds_env;
pub mod markers;
pub mod sim_source;
