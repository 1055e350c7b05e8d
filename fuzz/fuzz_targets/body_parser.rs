//! Any text as a body file (JSON or grid): a body or an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use softmanip_sim::Body;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = Body::parse(text, "fuzz");
    }
});
