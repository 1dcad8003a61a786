//! `stairway::fuzz::run("cdr_camera_info", ..)` under libFuzzer.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| stairway::fuzz::run("cdr_camera_info", data));
