//! `stairway::fuzz::run("robot_profile", ..)` under libFuzzer.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| stairway::fuzz::run("robot_profile", data));
