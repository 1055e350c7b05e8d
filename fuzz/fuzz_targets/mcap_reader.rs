//! Any bytes as a bag: opening, `info`, reading every message and a recovery dry run must give
//! values or errors, never a panic or an allocation abort.
#![no_main]

use libfuzzer_sys::fuzz_target;
use softmanip_recorder::Bag;

fuzz_target!(|data: &[u8]| {
    let Ok(bag) = Bag::from_bytes("fuzz.mcap", data.to_vec()) else {
        return;
    };
    let _ = bag.info();
    for message in bag.messages() {
        if message.is_err() {
            break;
        }
    }
    let _ = bag.recovery_preview();
});
