//! `stairway::fuzz::run("cdr_tf", ..)` under libFuzzer.
#![no_main]

libfuzzer_sys::fuzz_target!(
    // libfuzzer-sys aborts on every panic, even one the code under test catches on purpose
    // (the MCAP reader's panics are caught and read as corruption): only a panic that
    // escapes `run` is a crash, which libfuzzer-sys still aborts on.
    init: std::panic::set_hook(Box::new(|_| {})),
    |data: &[u8]| stairway::fuzz::run("cdr_tf", data)
);
