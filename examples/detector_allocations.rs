//! Counts the heap allocations the detector makes per frame once it is warm
//! ("no heap allocation per frame after the first"). It runs
//! Algorithm 1 over 60 simulated frames of the Building 1 Front sweep twice
//! to size its buffers, then again, counting each frame's allocations and
//! allocated bytes with a counting global allocator, and prints the median,
//! the 90th percentile and the largest, for the frames with a detection and
//! for those without.
//!
//! Run: `cargo run --release --example detector_allocations`
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use stairway_plugin::{DetectorConfig, StairEdgeDetector};
use stairway_sim::{SimConfig, SimScratch, Simulation};

/// The system allocator, counting allocations and the bytes asked for.
struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
static BYTES: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is passed on unchanged to the system allocator, which
// upholds `GlobalAlloc`'s contract; the counters are atomics and allocate nothing.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(layout.size(), Ordering::Relaxed);
        // SAFETY: the caller's layout, as `GlobalAlloc::alloc` requires.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator, that is from `System`, with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(new_size, Ordering::Relaxed);
        // SAFETY: as for `dealloc`, and `new_size` is the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

fn main() -> anyhow::Result<()> {
    let building = stairway_sim::building::load(Path::new("maps/paper-trials/building1-front.toml"))?;
    let sim = Simulation::new(&building, SimConfig { max_frames: Some(600), ..SimConfig::default() })?;
    let mut scratch = SimScratch::default();
    let frames: Vec<_> = (0..sim.len()).step_by(10).filter_map(|k| sim.frame(k, &mut scratch)).collect();
    let camera = sim.config().camera;
    let mut detector = StairEdgeDetector::new(DetectorConfig::default())?;
    let up = |f: &stairway_sim::SimFrame| f.map_from_camera.rotation.inverse() * nalgebra::Vector3::z();
    println!("{} frames of building1-front: two passes to warm the detector, then one counted", frames.len());
    for f in frames.iter().chain(&frames) {
        detector.detect(&f.depth, &camera, Some(up(f)))?;
    }
    let (mut with, mut without) = (Vec::new(), Vec::new());
    for f in &frames {
        let (a, b) = (ALLOCATIONS.load(Ordering::Relaxed), BYTES.load(Ordering::Relaxed));
        let seen = detector.detect(&f.depth, &camera, Some(up(f)))?.is_some();
        let counted = (ALLOCATIONS.load(Ordering::Relaxed) - a, BYTES.load(Ordering::Relaxed) - b);
        if seen { &mut with } else { &mut without }.push(counted);
    }
    for (name, mut set) in [("with a detection", with), ("without", without)] {
        if set.is_empty() {
            continue;
        }
        let at = |s: &[(usize, usize)], q: f64| s[((s.len() - 1) as f64 * q).round() as usize];
        set.sort_by_key(|c| c.0);
        let (m, p, x) = (at(&set, 0.5).0, at(&set, 0.9).0, at(&set, 1.0).0);
        set.sort_by_key(|c| c.1);
        let (mb, pb, xb) = (at(&set, 0.5).1, at(&set, 0.9).1, at(&set, 1.0).1);
        println!(
            "{} frames {name}: allocations median {m}, p90 {p}, max {x}; bytes median {:.1} KB, p90 {:.1} KB, max {:.1} KB",
            set.len(),
            mb as f64 / 1e3,
            pb as f64 / 1e3,
            xb as f64 / 1e3
        );
    }
    Ok(())
}
