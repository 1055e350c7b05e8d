//! Where the libraries meet DDS, for every node that needs it: [`dds_env::DdsEnv`] (an
//! `Environment` over a state source's topics, so the trainer runs unchanged against the
//! simulator node, a replayed bag or a real robot), the observation assembly and pairing of
//! state messages into steps, the reader tasks that count what they drop, the simulator as a
//! state source ([`sim_source::SimSource`]: its states and outcomes as messages), and the RViz
//! [`markers`] built from a simulator state. The topics themselves are `softmanip_msgs::topics`.

pub mod dds_env;
pub mod markers;
pub mod sim_source;
