//! `stairway::fuzz::run("cdr_tf", ..)` under libFuzzer.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| stairway::fuzz::run("cdr_tf", data));
