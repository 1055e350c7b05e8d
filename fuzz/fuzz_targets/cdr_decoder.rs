//! Any bytes as a CDR payload of each of our message types: a value or an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use softmanip_msgs::{
    ActuatorCommand, IntrinsicReward, ObjectState, RobotState, RosMessage, StepOutcome,
};

fuzz_target!(|data: &[u8]| {
    let _ = RobotState::from_cdr(data);
    let _ = ObjectState::from_cdr(data);
    let _ = ActuatorCommand::from_cdr(data);
    let _ = IntrinsicReward::from_cdr(data);
    let _ = StepOutcome::from_cdr(data);
});
