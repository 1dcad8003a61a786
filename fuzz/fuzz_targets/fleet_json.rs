//! `stairway::fuzz::run("fleet_json", ..)` under libFuzzer.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| stairway::fuzz::run("fleet_json", data));
