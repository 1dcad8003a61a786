//! Fuzzes Stairway's decoders and parsers for a bounded time: each target
//! of `stairway::fuzz::TARGETS` gets its seeds mutated (bit flips,
//! interesting values, cut, duplicated and inserted runs) and run under
//! `catch_unwind`. A panicking input is saved to
//! `tests/fixtures/fuzz-crashes/TARGET-HASH.bin`, which `tests/fuzz.rs`
//! then replays for ever; the run exits non-zero if any was found.
//!
//! Run: `cargo run --release --example fuzz -- [--seconds 20] [TARGET ...]`
//!
//! `--write-seeds DIR` writes each target's seeds to `DIR/TARGET/` first, as the
//! starting corpus of the coverage-guided fuzzer (`fuzz/`, `.ci/fuzz`).

use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use stairway::fuzz::{mutate, run, seeds, TARGETS};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut seconds = 20.0;
    let mut targets: Vec<String> = Vec::new();
    let mut seed_dir: Option<std::path::PathBuf> = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--seconds" {
            seconds = it.next().ok_or_else(|| anyhow::anyhow!("--seconds needs a number"))?.parse()?;
        } else if a == "--write-seeds" {
            seed_dir = Some(it.next().ok_or_else(|| anyhow::anyhow!("--write-seeds needs a folder"))?.into());
        } else if TARGETS.contains(&a.as_str()) {
            targets.push(a.clone());
        } else {
            anyhow::bail!("{a}: not a target ({})", TARGETS.join(", "));
        }
    }
    if targets.is_empty() {
        targets = TARGETS.iter().map(|t| (*t).to_owned()).collect();
    }
    if let Some(dir) = &seed_dir {
        for target in &targets {
            let folder = dir.join(target);
            std::fs::create_dir_all(&folder)?;
            let all = seeds(target);
            for (i, seed) in all.iter().enumerate() {
                std::fs::write(folder.join(format!("seed-{i}")), seed)?;
            }
            println!("{target:>16}: {} seeds in {}", all.len(), folder.display());
        }
    }
    std::panic::set_hook(Box::new(|_| {}));
    let crashes_dir = std::path::Path::new("tests/fixtures/fuzz-crashes");
    let mut crashes = 0;
    println!("Fuzzing {} targets, {seconds} s each...", targets.len());
    for target in &targets {
        let mut corpus = seeds(target);
        if corpus.is_empty() {
            corpus.push(Vec::new());
        }
        let mut rng = Pcg64Mcg::seed_from_u64(0x5eed ^ target.len() as u64);
        let (started, budget) = (Instant::now(), Duration::from_secs_f64(seconds));
        let mut execs = 0u64;
        while started.elapsed() < budget {
            let base = &corpus[rng.random_range(0..corpus.len())];
            let input = if rng.random_ratio(1, 20) {
                (0..rng.random_range(0..256)).map(|_| rng.random()).collect()
            } else {
                mutate(&mut rng, base)
            };
            execs += 1;
            if std::panic::catch_unwind(|| run(target, &input)).is_err() {
                crashes += 1;
                let hash = stairway::live::snapshot::fnv1a(&input);
                std::fs::create_dir_all(crashes_dir)?;
                let path = crashes_dir.join(format!("{target}-{hash:016x}.bin"));
                std::fs::write(&path, &input)?;
                println!("  {target}: a panic, input kept in {}", path.display());
            }
            // Keep some mutants that still parse, so mutation goes deeper.
            if corpus.len() < 64 && rng.random_ratio(1, 200) {
                corpus.push(input);
            }
        }
        println!("{target:>16}: {execs} inputs in {:.1} s", started.elapsed().as_secs_f64());
    }
    if crashes > 0 {
        anyhow::bail!("{crashes} crashing inputs found");
    }
    println!("no panic");
    Ok(())
}
