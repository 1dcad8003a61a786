//! Which vector build of the detector's pixel stages runs: AVX-512, AVX2 or
//! the baseline (SSE2 on x86-64, the target's own on others). The detector
//! gives the same bits on every path; only its speed differs.
//!
//! The path is the widest the CPU has, unless forced lower, by
//! [`force`] or by the environment variable `STAIRWAY_SIMD` (`avx512`,
//! `avx2` or `baseline`), so that one machine can measure every path it has.

use std::fmt;
use std::str::FromStr;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::OnceLock;

/// The environment variable that caps the path.
pub const ENV: &str = "STAIRWAY_SIMD";

/// A vector build of the pixel stages, narrowest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SimdPath {
    /// The target's baseline (SSE2 on x86-64; NEON on aarch64).
    Baseline,
    /// AVX2 (x86-64).
    Avx2,
    /// AVX-512 F, BW and VL (x86-64): the filters only; the Hough votes stay on AVX2.
    Avx512,
}

impl SimdPath {
    /// The name used by `STAIRWAY_SIMD`, `--simd` and the `simd` keys.
    pub fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Avx2 => "avx2",
            Self::Avx512 => "avx512",
        }
    }

    /// The widest path this CPU has.
    pub fn detected() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx512f") && has!("avx512bw") && has!("avx512vl") && has!("avx2") {
                return Self::Avx512;
            }
            if has!("avx2") {
                return Self::Avx2;
            }
        }
        Self::Baseline
    }

    /// The path that runs: the one [`force`]d, else `STAIRWAY_SIMD`'s (read
    /// once; a value that is not a path, or one wider than the CPU has, is
    /// ignored with a warning on standard error), else [`Self::detected`].
    pub fn active() -> Self {
        match FORCED.load(Ordering::Relaxed) {
            1 => Self::Baseline,
            2 => Self::Avx2,
            3 => Self::Avx512,
            _ => *FROM_ENV.get_or_init(from_env),
        }
    }
}

impl fmt::Display for SimdPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not a path.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SimdError {
    /// Not one of the three names.
    #[error("{0:?} is not a SIMD path: give avx512, avx2 or baseline")]
    Unknown(String),
    /// Wider than this CPU has.
    #[error("this CPU has no {asked} (the widest path it has is {has})")]
    Unsupported {
        /// The path asked for.
        asked: SimdPath,
        /// The widest path the CPU has.
        has: SimdPath,
    },
}

impl FromStr for SimdPath {
    type Err = SimdError;

    fn from_str(s: &str) -> Result<Self, SimdError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "baseline" | "none" | "scalar" => Ok(Self::Baseline),
            "avx2" => Ok(Self::Avx2),
            "avx512" | "avx-512" => Ok(Self::Avx512),
            _ => Err(SimdError::Unknown(s.to_owned())),
        }
    }
}

/// 0: not forced; else the path's rank plus one.
static FORCED: AtomicU8 = AtomicU8::new(0);
static FROM_ENV: OnceLock<SimdPath> = OnceLock::new();

/// Makes `path` the one that runs, from now on and in every thread; an
/// error if the CPU does not have it.
pub fn force(path: SimdPath) -> Result<(), SimdError> {
    let has = SimdPath::detected();
    if path > has {
        return Err(SimdError::Unsupported { asked: path, has });
    }
    FORCED.store(path as u8 + 1, Ordering::Relaxed);
    Ok(())
}

fn from_env() -> SimdPath {
    let has = SimdPath::detected();
    let Ok(text) = std::env::var(ENV) else {
        return has;
    };
    match text.parse::<SimdPath>() {
        Ok(p) if p <= has => p,
        Ok(p) => {
            eprintln!("{ENV}={text}: {}; using {has}", SimdError::Unsupported { asked: p, has });
            has
        }
        Err(e) => {
            eprintln!("{ENV}: {e}; using {has}");
            has
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_read_back_and_order_by_width() {
        for p in [SimdPath::Baseline, SimdPath::Avx2, SimdPath::Avx512] {
            assert_eq!(p.name().parse::<SimdPath>(), Ok(p));
        }
        assert!(SimdPath::Baseline < SimdPath::Avx2 && SimdPath::Avx2 < SimdPath::Avx512);
        assert!(matches!("sse9".parse::<SimdPath>(), Err(SimdError::Unknown(_))));
    }

    #[test]
    fn a_path_wider_than_the_cpu_is_refused_and_a_narrower_one_runs() {
        let has = SimdPath::detected();
        if has < SimdPath::Avx512 {
            assert_eq!(force(SimdPath::Avx512), Err(SimdError::Unsupported { asked: SimdPath::Avx512, has }));
        }
        // Forcing is process-wide: the baseline gives the same bits, so the
        // other tests of this binary are not disturbed.
        assert_eq!(force(SimdPath::Baseline), Ok(()));
        assert_eq!(SimdPath::active(), SimdPath::Baseline);
        assert_eq!(force(has), Ok(()));
        assert_eq!(SimdPath::active(), has);
    }
}
