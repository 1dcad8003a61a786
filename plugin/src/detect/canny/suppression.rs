//! Canny's non-maximum suppression and hysteresis ([`Suppression`]), row
//! by row as [`super::filter`] completes them, and the weight that holds
//! the high threshold at every range ([`NoiseWeight`]).

use super::{sobel, sobel_sums, RowSink};

/// How much of a maximum's gradient counts against the high threshold, so
/// that one threshold for the edges' seeds holds at every range: the least
/// noise of inverse depth over the noise at the maximum's depth, where that
/// is the larger.
///
/// A depth sensor's axial noise `sigma(z) = base + quadratic (z - offset)^2`
/// (Nguyen, Izadi and Lovell, 2012, measured on the Kinect v1) is, in
/// inverse depth `f`, `sigma(z) / z^2 = base f^2 + quadratic (1 - offset f)^2`.
/// That is least at `f* = quadratic offset / (base + quadratic offset^2)`
/// (1.98 m for the Kinect) and within 6 % of its least from there out to
/// the sensor's 4.5 m, but three times as large at 0.5 m. So the weight is
/// 1 beyond `1 / f*`, and below it the least over the noise at `f`: the near
/// floor's noise then seeds edges no more often than the far floor's, while
/// an edge near the camera, whose jump in the derivative grows as `1 / z^2`
/// as the noise does, stays as far above the threshold. The weight only
/// decides which maxima seed edges: which pixels are maxima (so where an
/// edge lies) and which weak ones a seed links to are decided on the
/// gradient as it is, so an edge that has a seed keeps every pixel it had.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseWeight {
    base: f32,
    quadratic: f32,
    offset: f32,
    /// `f*` \[1/m\]: nearer than its inverse, the weight falls below 1.
    pub(super) quietest: f32,
    /// `1 / f*` \[m\].
    quietest_m: f32,
    /// The noise at `f*`.
    pub(super) least: f32,
}

impl NoiseWeight {
    /// The weight of the noise model `sigma(z) = base + quadratic (z - offset)^2` \[m\]
    /// (`quadratic` \[1/m\], `offset` \[m\]), or `None` (weight 1 everywhere) when its
    /// noise in inverse depth has no least above 0 (`quadratic` or `offset` 0).
    pub fn of_model(base: f64, quadratic: f64, offset: f64) -> Option<Self> {
        let quietest = quadratic * offset / (base + quadratic * offset * offset);
        if !(quietest.is_finite() && quietest > 0.0 && base >= 0.0) {
            return None;
        }
        let (base, quadratic, offset) = (base as f32, quadratic as f32, offset as f32);
        let (quietest, quietest_m) = (quietest as f32, (1.0 / quietest) as f32);
        let mut weight = Self { base, quadratic, offset, quietest, quietest_m, least: 1.0 };
        weight.least = weight.noise(weight.quietest);
        Some(weight)
    }

    /// The noise of inverse depth at inverse depth `f` \[1/m\].
    #[inline(always)]
    fn noise(&self, f: f32) -> f32 {
        let far = 1.0 - self.offset * f;
        self.base * f * f + self.quadratic * far * far
    }

    /// The weight at inverse depth `f` \[1/m\]: 1 at and beyond the quietest
    /// range, and for NaN.
    #[inline(always)]
    pub fn at(&self, f: f32) -> f32 {
        if f > self.quietest {
            self.least / self.noise(f)
        } else {
            1.0
        }
    }

    /// The weight's square at depth `z` \[m\] (1 with no reading), for the
    /// squared gradient.
    #[inline(always)]
    pub(super) fn squared_at_depth(&self, z: f32) -> f32 {
        if z > 0.0 && z < self.quietest_m {
            let weight = self.at(1.0 / z);
            weight * weight
        } else {
            1.0
        }
    }
}

/// Scratch of [`Suppression`]: the strong candidates still to link, and
/// the weak ones.
#[derive(Debug, Default)]
pub struct LinkScratch {
    stack: Vec<u32>,
    weak: Vec<u32>,
}

/// Canny's non-maximum suppression, row by row as [`filter`] completes
/// them (its [`RowSink`]), then its hysteresis ([`Suppression::link`]):
/// edges into `edges` (1 = edge), and the indices of the edge pixels into
/// `found`.
pub struct Suppression<'a> {
    w: usize,
    h: usize,
    low2: f32,
    high2: f32,
    edges: &'a mut Vec<u8>,
    found: &'a mut Vec<u32>,
    scratch: &'a mut LinkScratch,
    /// The depth image \[m\] and the weight of a candidate's gradient at its depth.
    noise: Option<(&'a [f32], NoiseWeight)>,
}

impl<'a> Suppression<'a> {
    /// A suppression over a w x h image with the hysteresis thresholds `low`
    /// and `high`, in the units of the gradient (the Sobel sums / 8, image
    /// units per pixel).
    ///
    /// `edges` and `found` come in as the last suppression left them, or
    /// with pixels of `edges` cleared since (the boundary test and the Hough
    /// transform clear some), or `edges` of another size: then it is all
    /// cleared. Only the pixels that `found` lists are cleared otherwise,
    /// and only the candidates are written, so that a frame costs its
    /// candidates rather than two passes over its w x h mask.
    pub fn new(
        (w, h): (usize, usize),
        (low, high): (f32, f32),
        scratch: &'a mut LinkScratch,
        edges: &'a mut Vec<u8>,
        found: &'a mut Vec<u32>,
    ) -> Self {
        if edges.len() == w * h {
            for &k in found.iter() {
                if let Some(e) = edges.get_mut(k as usize) {
                    *e = 0;
                }
            }
        } else {
            edges.clear();
            edges.resize(w * h, 0);
        }
        found.clear();
        scratch.stack.clear();
        scratch.weak.clear();
        // In the squared Sobel sums' units: the gradient's times 64, a power
        // of two, which changes no comparison.
        let squared = |g: f32| (8.0 * g) * (8.0 * g);
        Self { w, h, low2: squared(low), high2: squared(high), edges, found, scratch, noise: None }
    }

    /// The same, each maximum's gradient weighted by `noise` (if any) at its
    /// depth in `depth` (w x h \[m\]) against the high threshold: [`NoiseWeight`].
    pub fn weighted(mut self, depth: &'a [f32], noise: Option<NoiseWeight>) -> Self {
        self.noise = noise.filter(|_| depth.len() == self.w * self.h).map(|n| (depth, n));
        self
    }

    /// The mark of a maximum at pixel `k` with the squared gradient `m`: 2
    /// strong when `m` weighted at its depth passes the high threshold, else
    /// 1 weak when `m` passes the low one, else 0. So only a seed must pass
    /// the noise at its depth, and an edge it seeds links on as before.
    #[inline(always)]
    fn weighted_mark(&self, k: usize, m: f32) -> u8 {
        let seed = self.noise.map_or(m, |(depth, noise)| m * noise.squared_at_depth(depth[k]));
        if seed >= self.high2 {
            2
        } else {
            u8::from(m >= self.low2)
        }
    }

    /// Suppresses row `v` (in `1..h - 1`) given `image`'s rows `v - 1`, `v`
    /// and `v + 1` (NaN = no data, never an edge) and their squared
    /// gradient `magnitude`, each w wide; rows of another width are skipped.
    #[inline(always)]
    pub(super) fn suppress_row(&mut self, v: usize, image: [&[f32]; 3], magnitude: [&[f32]; 3]) {
        let Self { w, h, low2, high2, .. } = *self;
        if w < 3 || v == 0 || v + 1 >= h || image.iter().chain(&magnitude).any(|r| r.len() != w) {
            return;
        }
        // Magnitudes are never negative, so their bit patterns order like the
        // floats and a block's maximum is a vectorised integer reduction: wide
        // blocks first, as most have no candidate at all, then narrow ones.
        let low_bits = low2.to_bits();
        let below = |block: &[f32]| block.iter().fold(0u32, |a, m| a.max(m.to_bits())) < low_bits;
        let mut marks = [0u8; BLOCK];
        let [m_up, m_mid, m_down] = magnitude;
        for (c, chunk) in m_mid.chunks(WIDE).enumerate() {
            if below(chunk) {
                continue;
            }
            for (b, block) in chunk.chunks(BLOCK).enumerate() {
                if below(block) {
                    continue;
                }
                let u0 = c * WIDE + b * BLOCK;
                let k0 = v * w + u0;
                if u0 > 0 && u0 + BLOCK < w {
                    // Inside the border: the whole block at once.
                    let (mut strong, mut weakly) = suppress_block(image, magnitude, u0, (low2, high2), &mut marks);
                    if self.noise.is_some() {
                        (strong, weakly) = self.reweigh(k0, &block[..BLOCK], strong | weakly, &mut marks);
                    }
                    self.edges[k0..k0 + BLOCK].copy_from_slice(&marks);
                    // The candidates' indices from the masks' set bits, lowest first.
                    let LinkScratch { stack, weak } = &mut *self.scratch;
                    for (list, mut mask) in [(stack, strong), (weak, weakly)] {
                        while mask != 0 {
                            list.push(k0 as u32 + mask.trailing_zeros());
                            mask &= mask - 1;
                        }
                    }
                    continue;
                }
                for (j, &m) in block.iter().enumerate() {
                    let (k, u) = (k0 + j, u0 + j);
                    if u == 0 || u == w - 1 || m < low2 {
                        continue;
                    }
                    let (gx, gy) = sobel(image[0], image[1], image[2], u);
                    let (a, b) = match direction(gx, gy) {
                        Direction::Across => (m_mid[u - 1], m_mid[u + 1]),
                        Direction::Down => (m_up[u], m_down[u]),
                        Direction::Falling => (m_up[u - 1], m_down[u + 1]),
                        Direction::Rising => (m_up[u + 1], m_down[u - 1]),
                    };
                    let mark = if m >= a && m > b { self.weighted_mark(k, m) } else { 0 };
                    let LinkScratch { stack, weak } = &mut *self.scratch;
                    match mark {
                        2 => stack.push(k as u32),
                        1 => weak.push(k as u32),
                        _ => continue,
                    }
                    self.edges[k] = mark;
                }
            }
        }
    }

    /// The marks of the block from pixel `k0` whose maxima over the low
    /// threshold are `candidates` (bits), their gradient `block` weighted
    /// at their depth: into `marks`, and the masks of the strong and the weak.
    #[inline(always)]
    fn reweigh(&self, k0: usize, block: &[f32], mut candidates: u32, marks: &mut [u8; BLOCK]) -> (u32, u32) {
        let mut masks = (0u32, 0u32);
        while candidates != 0 {
            let j = candidates.trailing_zeros() as usize;
            candidates &= candidates - 1;
            marks[j] = self.weighted_mark(k0 + j, block[j]);
            masks.0 |= u32::from(marks[j] == 2) << j;
            masks.1 |= u32::from(marks[j] == 1) << j;
        }
        masks
    }

    /// The hysteresis: weak edges survive when connected to strong ones.
    #[inline(always)]
    pub fn link(self) {
        let Self { w, edges, found, scratch, .. } = self;
        let LinkScratch { stack, weak } = scratch;
        // A candidate is never on the image's border, so its eight neighbours are
        // at fixed offsets, row by row (a neighbour past an end would only be
        // turned away by `get`).
        let below = [1, w.wrapping_sub(1), w, w.wrapping_add(1)];
        let above = below.map(|d| 0usize.wrapping_sub(d));
        let neighbours = [above[3], above[2], above[1], above[0], below[0], below[1], below[2], below[3]];
        // Every surviving pixel passes through the stack exactly once.
        while let Some(k) = stack.pop() {
            found.push(k);
            for d in neighbours {
                let n = (k as usize).wrapping_add(d);
                if let Some(e @ 1) = edges.get_mut(n) {
                    *e = 2;
                    stack.push(n as u32);
                }
            }
        }
        // The weak candidates left unlinked are still 1; the linked ones became 2.
        for &k in weak.iter() {
            if edges[k as usize] == 1 {
                edges[k as usize] = 0;
            }
        }
        for &k in found.iter() {
            edges[k as usize] = 1;
        }
    }
}

impl RowSink for Suppression<'_> {
    #[inline(always)]
    fn row(&mut self, v: usize, image: [&[f32]; 3], magnitude: [&[f32]; 3]) {
        self.suppress_row(v, image, magnitude);
    }
}

/// Pixels per block of the suppression's scan, and per wide block (a
/// multiple of `BLOCK`).
const BLOCK: usize = 16;
const WIDE: usize = 64;

/// A gradient's direction, to the nearest of four, as the neighbours it
/// points to: left and right, up and down, up-left and down-right, up-right
/// and down-left.
pub(super) enum Direction {
    Across,
    Down,
    Falling,
    Rising,
}

/// The nearest of the four directions to the gradient `(gx, gy)`, by comparing
/// `|gy|` with `tan(22.5 deg) |gx|` and `tan(67.5 deg) |gx|` instead of calling `atan2`.
#[inline(always)]
pub(super) fn direction(gx: f32, gy: f32) -> Direction {
    let (ax, ay) = (gx.abs(), gy.abs());
    if ay <= TAN_22_5 * ax {
        Direction::Across
    } else if ay >= TAN_67_5 * ax {
        Direction::Down
    } else if (gx > 0.0) == (gy > 0.0) {
        Direction::Falling
    } else {
        Direction::Rising
    }
}

const TAN_22_5: f32 = 0.414_213_57;
const TAN_67_5: f32 = 2.414_213_6;

/// Non-maximum suppression of the [`BLOCK`] pixels from column `u0` of
/// the middle one of three `image` rows (none on its border), given their
/// squared gradient `magnitude`: into `marks`, 2 for a strong edge (at
/// least `high2`), 1 for a weak one (at least `low2`), else 0; returned
/// as masks too, bit j for pixel j: the strong ones and the weak ones. The
/// per-pixel test, in one straight loop that the compiler vectorises.
#[inline(always)]
fn suppress_block(
    [up, mid, down]: [&[f32]; 3],
    [m_up, m_mid, m_down]: [&[f32]; 3],
    u0: usize,
    (low2, high2): (f32, f32),
    marks: &mut [u8; BLOCK],
) -> (u32, u32) {
    // The block's pixels and their left and right neighbours.
    fn at(x: &[f32], u0: usize) -> [&[f32]; 3] {
        [&x[u0 - 1..u0 - 1 + BLOCK], &x[u0..u0 + BLOCK], &x[u0 + 1..u0 + 1 + BLOCK]]
    }
    let [ul, uc, ur] = at(up, u0);
    let [ml, _, mr] = at(mid, u0);
    let [dl, dc, dr] = at(down, u0);
    let [m_ul, m_u, m_ur] = at(m_up, u0);
    let [m_l, m, m_r] = at(m_mid, u0);
    let [m_dl, m_d, m_dr] = at(m_down, u0);
    let mut masks = (0u32, 0u32);
    for j in 0..BLOCK {
        let (gx, gy) = sobel_sums([ul[j], uc[j], ur[j], ml[j], mr[j], dl[j], dc[j], dr[j]]);
        // `direction`'s choice, as selects of values all loaded.
        let (ax, ay) = (gx.abs(), gy.abs());
        let (across, down, falling) = (ay <= TAN_22_5 * ax, ay >= TAN_67_5 * ax, (gx > 0.0) == (gy > 0.0));
        // The neighbours' values loaded first and then chosen among: choosing
        // their addresses instead would make the compiler gather.
        let [ul, dr, ur, dl] = [m_ul[j], m_dr[j], m_ur[j], m_dl[j]];
        let [u, d, l, r] = [m_u[j], m_d[j], m_l[j], m_r[j]];
        let (diagonal_a, diagonal_b) = (pick(falling, ul, ur), pick(falling, dr, dl));
        let (straight_a, straight_b) = (pick(down, u, diagonal_a), pick(down, d, diagonal_b));
        let (a, b) = (pick(across, l, straight_a), pick(across, r, straight_b));
        let x = m[j];
        let keep = x >= low2 && x >= a && x > b;
        let strong = keep && x >= high2;
        marks[j] = u8::from(keep) + u8::from(strong);
        masks.0 |= u32::from(strong) << j;
        masks.1 |= u32::from(keep && !strong) << j;
    }
    masks
}

/// `yes` if `condition`, else `no`: a select of two values.
#[inline(always)]
fn pick(condition: bool, yes: f32, no: f32) -> f32 {
    if condition {
        yes
    } else {
        no
    }
}
