//! The recorder node (`softmanip node recorder`: topics into an MCAP bag with the ros2 profile)
//! and the bag player (`softmanip bag play`: a bag back onto its topics), thin ROS 2 shells over
//! `softmanip_recorder`.

pub mod player;
pub mod recorder;

pub use player::{run_bag_play, PlayArgs};
