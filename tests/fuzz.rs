//! The fuzz targets (`src/fuzz.rs`): every crash ever found replays
//! without a panic, and each target takes random and mutated bytes.

use proptest::prelude::*;
use rand::SeedableRng;
use stairway::fuzz::{mutate, run, seeds, TARGETS};

#[test]
fn every_kept_crash_replays_without_a_panic() {
    let Ok(dir) = std::fs::read_dir("tests/fixtures/fuzz-crashes") else {
        return;
    };
    for entry in dir {
        let path = entry.expect("entry").path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_owned();
        let target = TARGETS.iter().find(|t| name.starts_with(&format!("{t}-"))).expect("a target's file");
        let bytes = std::fs::read(&path).expect("read");
        run(target, &bytes);
    }
}

#[test]
fn the_seeds_are_valid_inputs() {
    for target in TARGETS {
        let s = seeds(target);
        assert!(!s.is_empty() && s.iter().all(|b| !b.is_empty()), "{target}: no seeds");
        for b in &s {
            run(target, b);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn targets_take_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        for target in TARGETS {
            run(target, &bytes);
        }
    }

    #[test]
    fn targets_take_mutated_seeds(seed in any::<u64>()) {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        for target in TARGETS {
            for s in seeds(target) {
                run(target, &mutate(&mut rng, &s));
            }
        }
    }
}

/// Found by the fuzzer: a record length of 7.9e18 made mcap's reader ask
/// for that many bytes and the process abort on the allocation. Now that
/// record is an error naming the file and the record's length, and reading
/// goes on at the first chunk the file's summary lists.
#[test]
fn an_mcap_record_with_an_absurd_length_is_an_error_not_an_abort() {
    let mut bytes = seeds("mcap").remove(0);
    // After the 8-byte magic: the header record's opcode, then its u64 length.
    bytes[9..17].copy_from_slice(&7_953_759_501_473_250_314u64.to_le_bytes());
    run("mcap", &bytes);
    let path = super::scratch("absurd.mcap");
    std::fs::write(&path, &bytes).expect("write");
    let mut frames = stairway::input::bag::BagFrames::open(&path, Default::default()).expect("open");
    let read = frames.by_ref().count();
    let e = frames.error.take().expect("an error").to_string();
    assert!(e.contains(&path.display().to_string()) && e.contains("7953759501473250314"), "{e}");
    assert!(e.contains("read on from the chunk at byte"), "{e}");
    assert_eq!(read, 3, "the seed's three frames, read past the damaged header");
    let _ = std::fs::remove_file(&path);
}
