//! `stairway::fuzz::run("snapshot", ..)` under libFuzzer.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| stairway::fuzz::run("snapshot", data));
