//! `stairway::fuzz::run("mcap", ..)` under libFuzzer.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| stairway::fuzz::run("mcap", data));
