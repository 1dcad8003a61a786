//! Alg. 1 line 4: the progressive probabilistic Hough transform (Matas,
//! Galambos and Kittler, 2000). Edge pixels are visited in a seeded random
//! order; each votes in a (theta, rho) accumulator; as soon as a bin passes
//! the threshold, the line through the pixel is followed both ways along the
//! edge mask (bridging gaps up to `max_gap_px`), its pixels are removed from
//! the mask and their votes withdrawn, and the run is kept as a segment if it
//! is long enough.

/// A line segment in image coordinates \[px\].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Segment {
    /// One end `(u, v)`.
    pub a: [f32; 2],
    /// The other end `(u, v)`.
    pub b: [f32; 2],
}

impl Segment {
    /// Length \[px\].
    pub fn length(&self) -> f32 {
        (self.b[0] - self.a[0]).hypot(self.b[1] - self.a[1])
    }

    /// Direction in `[0, 180)` degrees, image x to the right, y down.
    pub fn angle_deg(&self) -> f32 {
        (self.b[1] - self.a[1]).atan2(self.b[0] - self.a[0]).to_degrees().rem_euclid(180.0)
    }
}

/// Parameters of the transform.
#[derive(Clone, Copy, Debug)]
pub struct HoughParams {
    /// Votes a bin needs before a line is followed.
    pub threshold: u32,
    /// Shortest segment kept \[px\].
    pub min_length_px: f32,
    /// Longest gap bridged along a segment \[px\].
    pub max_gap_px: u32,
}

/// The accumulator's angle step \[deg\]. 2 would halve the votes (5 %
/// of the detector's time), but the coarser bins let a railing's and a
/// bookshelf's lines through in the negatives.
const THETA_STEP_DEG: usize = 1;
/// Angle bins over `[0, 180)` deg.
const THETAS: usize = 180 / THETA_STEP_DEG;
/// 1 in the fixed point of the votes' rho: 14 bits of fraction, so that
/// `u cos + v sin` fits an i32 for images up to [`MAX_SIDE`] px, and
/// is off from the float by at most 0.1 px for a 1,280 x 960 image.
const ONE: i32 = 1 << 14;
const SHIFT: u32 = 14;
/// The widest and tallest image the transform takes \[px\]; a larger one gives no segments.
pub const MAX_SIDE: usize = 40_000;
/// Mask value of an edge pixel whose votes are in the accumulator, plus the
/// angle its votes are centred on with gradient-directed voting (so that
/// its withdrawal finds the same bins without the normal computed again).
const VOTED: u8 = 2;

/// Reusable accumulator and tables.
#[derive(Debug, Default)]
pub struct Hough {
    /// Votes per (theta, rho), saturating at 255: a bin is followed as soon as it reaches the threshold (at most 255), so counts beyond it never matter.
    accumulator: Vec<u8>,
    cos: Vec<f32>,
    sin: Vec<f32>,
    /// `cos` and `sin` in fixed point, [`ONE`] = 1, for the votes' integer
    /// arithmetic, over two turns of 180 deg so that a window of angles
    /// across 0 is one run.
    cos_fixed: Vec<i32>,
    sin_fixed: Vec<i32>,
    /// Where each angle's row of the accumulator starts, less the row's
    /// lowest bin (modulo 2^32), over two turns too.
    base: Vec<u32>,
    /// One vote's accumulator indices and new counts, one per angle.
    bins: Vec<u32>,
    votes: Vec<u8>,
    window: usize,
    points: Vec<u32>,
    found: Vec<(f32, f32)>,
    found_before: Vec<(f32, f32)>,
    /// The image size `base` is for, and the accumulator's bins.
    size: (usize, usize),
    cells: usize,
}

impl Hough {
    with_simd! { Hough;
        /// Finds segments in `edges` (w x h, 1 = edge), which it consumes;
        /// `pixels` lists the indices of its edge pixels. With `normals` (an edge
        /// pixel's normal angle in whole degrees, `0..180`, from its index, asked
        /// once for each pixel that votes; and a window in degrees below 90), a
        /// pixel votes only for the angles within the window of its own normal
        /// (O'Gorman and Clowes' gradient-directed voting), which cuts the votes
        /// by `180 / (2 window + 1)` and the spurious peaks with them; without, it votes at every angle. An image wider or taller
        /// than [`MAX_SIDE`] gives none.
        /// With AVX2 where the CPU has it (the vote's bins eight at a time).
        pub fn segments(
            &mut self,
            edges: &mut [u8],
            pixels: &[u32],
            normals: Option<(&dyn Fn(usize) -> u8, u32)>,
            size: (usize, usize),
            params: &HoughParams,
            out: &mut Vec<Segment>,
        ) => segments_body
    }

    /// [`Self::segments`]'s body, inlined into both of its builds.
    #[inline(always)]
    fn segments_body(
        &mut self,
        edges: &mut [u8],
        pixels: &[u32],
        normals: Option<(&dyn Fn(usize) -> u8, u32)>,
        (w, h): (usize, usize),
        params: &HoughParams,
        out: &mut Vec<Segment>,
    ) {
        out.clear();
        if w > MAX_SIDE || h > MAX_SIDE {
            return;
        }
        if self.cos.len() != THETAS {
            let angle = |t: usize| ((t * THETA_STEP_DEG) as f32).to_radians();
            self.cos = (0..THETAS).map(|t| angle(t).cos()).collect();
            self.sin = (0..THETAS).map(|t| angle(t).sin()).collect();
            let fixed = |x: &f32| (x * ONE as f32).round() as i32;
            self.cos_fixed = self.cos.iter().chain(&self.cos).map(fixed).collect();
            self.sin_fixed = self.sin.iter().chain(&self.sin).map(fixed).collect();
        }
        if (w, h) != self.size || self.base.len() != 2 * THETAS {
            self.size = (w, h);
            self.layout(w, h);
        }
        self.window = THETAS / 2;
        let normal_of = normals.filter(|n| n.1 < 90).map(|(normal_of, window_deg)| {
            self.window = (window_deg as usize).div_ceil(THETA_STEP_DEG);
            normal_of
        });
        self.accumulator.clear();
        self.accumulator.resize(self.cells, 0);
        self.bins.resize(THETAS, 0);
        self.votes.resize(THETAS, 0);
        self.points.clear();
        self.points.extend_from_slice(pixels);
        shuffle(&mut self.points);
        for i in 0..self.points.len() {
            let k = self.points[i] as usize;
            if edges[k] == 0 {
                continue;
            }
            // The angle bin nearest the pixel's edge normal.
            let normal = normal_of.map(|f| (usize::from(f(k)) + THETA_STEP_DEG / 2) / THETA_STEP_DEG % THETAS);
            edges[k] = VOTED + normal.unwrap_or(0) as u8;
            let (u, v) = super::column_row(k, w);
            let (u, v) = (u as f32, v as f32);
            let Some(best) = self.vote(u, v, normal, params.threshold) else { continue };
            let (c, s) = (self.cos[best], self.sin[best]);
            if let Some(seg) = self.follow(edges, w, h, (u, v), (-s, c), params) {
                out.push(seg);
            }
        }
    }

    /// The accumulator's rows for a w x h image: each angle's row holds only
    /// the rho bins that the image's pixels reach at that angle, found at
    /// its corners (as the bin is monotone in `u cos + v sin`), which is
    /// half the bins of rows all as long as the widest, and half the cache
    /// lines that the votes touch.
    fn layout(&mut self, w: usize, h: usize) {
        let (x, y) = (w as i32 - 1, h as i32 - 1);
        let mut start = 0u32;
        let mut base = Vec::with_capacity(THETAS);
        for (&c, &s) in self.cos_fixed[..THETAS].iter().zip(&self.sin_fixed[..THETAS]) {
            let bins = [(0, 0), (x, 0), (0, y), (x, y)].map(|(u, v)| rho_bin(u, v, c, s));
            let (lo, hi) = (bins.iter().min().copied().unwrap_or(0), bins.iter().max().copied().unwrap_or(0));
            base.push(start.wrapping_sub(lo as u32));
            start += (hi - lo + 1) as u32;
        }
        self.cells = start as usize;
        self.base = base.iter().chain(&base).copied().collect();
    }

    /// Writes into `self.bins` the accumulator index of each angle pixel `(u, v)`
    /// votes at: every angle, or those within `window` of its edge normal.
    /// Returns the first angle and how many there are. A loop with no stores to
    /// the accumulator, so that it vectorises; the row is kept in `self` (not
    /// zeroed on the stack for every vote), each entry written before it is read.
    #[inline(always)]
    fn bins(&mut self, u: f32, v: f32, normal: Option<usize>) -> (usize, usize) {
        let (first, count) = match normal {
            Some(n) => ((n + THETAS - self.window) % THETAS, 2 * self.window + 1),
            None => (0, THETAS),
        };
        let bins = &mut self.bins[..THETAS];
        let (u, v) = (u as i32, v as i32);
        // The window's angles as one run of the tables' two turns.
        let run = first..first + count;
        let (cos, sin, base) = (&self.cos_fixed[run.clone()], &self.sin_fixed[run.clone()], &self.base[run]);
        for (((b, &c), &s), &row) in bins.iter_mut().zip(cos).zip(sin).zip(base) {
            *b = row.wrapping_add(rho_bin(u, v, c, s) as u32);
        }
        (first, count)
    }

    /// Adds the votes of pixel `(u, v)` (see [`Self::bins`]). Returns the first
    /// angle holding the most votes among its bins when they reach `threshold`.
    #[inline(always)]
    fn vote(&mut self, u: f32, v: f32, normal: Option<usize>, threshold: u32) -> Option<usize> {
        let (first, count) = self.bins(u, v, normal);
        let Self { bins, votes, accumulator, .. } = self;
        // Each bin's new count into `votes` in order, so that the increments carry no
        // dependency from one bin to the next and the maximum is a vectorised reduction.
        for (&b, count) in bins[..count].iter().zip(&mut votes[..count]) {
            let bin = &mut accumulator[b as usize];
            *bin = bin.saturating_add(1);
            *count = *bin;
        }
        let most = votes[..count].iter().fold(0, |a, &v| a.max(v));
        // Which angle holds the most only matters when it is followed.
        if u32::from(most) < threshold {
            return None;
        }
        let best = votes[..count].iter().position(|&v| v == most).unwrap_or(0);
        Some((first + best) % THETAS)
    }

    /// Withdraws the votes of pixel `(u, v)` (see [`Self::bins`]).
    #[inline(always)]
    fn withdraw(&mut self, u: f32, v: f32, normal: Option<usize>) {
        let (_, count) = self.bins(u, v, normal);
        for &b in &self.bins[..count] {
            let bin = &mut self.accumulator[b as usize];
            *bin = bin.saturating_sub(1);
        }
    }

    /// Follows the line through `start` with direction `dir` both ways
    /// (refining the direction from the pixels found), clears its pixels,
    /// withdraws their votes, and returns it if long enough.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn follow(
        &mut self,
        edges: &mut [u8],
        w: usize,
        h: usize,
        start: (f32, f32),
        dir: (f32, f32),
        params: &HoughParams,
    ) -> Option<Segment> {
        let mut dir = dir;
        let mut found = std::mem::take(&mut self.found);
        let mut before = std::mem::take(&mut self.found_before);
        before.clear();
        for _ in 0..3 {
            walk(edges, w, h, start, dir, params.max_gap_px, &mut found);
            // The same pixels as the walk before: the refit gives the direction that found
            // them, so a further walk would find them again.
            if found == before {
                break;
            }
            dir = refit(&found).unwrap_or(dir);
            std::mem::swap(&mut found, &mut before);
        }
        // `before` holds the last walk's pixels, refitted (or found twice).
        std::mem::swap(&mut found, &mut before);
        let (lo, hi) = extremes(&found, start, dir);
        let seg = Segment { a: [lo.0, lo.1], b: [hi.0, hi.1] };
        let long = seg.length() >= params.min_length_px;
        for &(x, y) in &found {
            let idx = y as usize * w + x as usize;
            let mark = std::mem::take(&mut edges[idx]);
            // Only pixels that voted hold votes to withdraw, around the angle they were marked with.
            if long && mark >= VOTED {
                let normal = (self.window < THETAS / 2).then(|| usize::from(mark - VOTED));
                self.withdraw(x, y, normal);
            }
        }
        self.found = found;
        self.found_before = before;
        long.then_some(seg)
    }
}

/// The first of `points` lowest along `dir` from `start`, and the last of
/// those highest (as `Iterator::min_by` and `max_by` choose, by
/// `total_cmp`), in one pass that measures each point once; `start` twice
/// without points.
#[inline(always)]
fn extremes(points: &[(f32, f32)], start: (f32, f32), dir: (f32, f32)) -> ((f32, f32), (f32, f32)) {
    let along = |p: &(f32, f32)| (p.0 - start.0) * dir.0 + (p.1 - start.1) * dir.1;
    let Some(first) = points.first() else { return (start, start) };
    let (mut lo, mut hi) = ((*first, along(first)), (*first, along(first)));
    for p in &points[1..] {
        let t = along(p);
        if t.total_cmp(&lo.1).is_lt() {
            lo = (*p, t);
        }
        if t.total_cmp(&hi.1).is_ge() {
            hi = (*p, t);
        }
    }
    (lo.0, hi.0)
}

/// Edge pixels within one pixel of the line through `start` along `dir`,
/// walking both ways until a gap longer than `max_gap` or the border.
///
/// [`STEPS`] steps at a time, with no branch on the pixels: the steps'
/// positions and their three pixels across the line (a vectorised loop),
/// whether each pixel is an edge, where the walk stops in the batch, then
/// the edge pixels before that kept in order. The same pixels, in the same
/// order, as a walk step by step ([`tests::walk_step_by_step`]), which
/// mispredicted a branch each time the line crossed from one row (or
/// column) of pixels to the next.
#[inline(always)]
fn walk(
    edges: &[u8],
    w: usize,
    h: usize,
    start: (f32, f32),
    dir: (f32, f32),
    max_gap: u32,
    found: &mut Vec<(f32, f32)>,
) {
    found.clear();
    found.push((start.0.round(), start.1.round()));
    let normal = (-dir.1, dir.0);
    let (right, bottom) = (w as f32 - 0.5, h as f32 - 0.5);
    let across = [0.0f32, -1.0, 1.0];
    let (mut xs, mut ys, mut index) = ([[0f32; 3]; STEPS], [[0f32; 3]; STEPS], [[0u32; 3]; STEPS]);
    let (mut inside, mut hits) = ([false; STEPS], [[false; 3]; STEPS]);
    let (wf, hf) = (w as f32, h as f32);
    for sign in [1.0f32, -1.0] {
        let mut gap = 0;
        let mut t0 = 1.0f32;
        loop {
            for j in 0..STEPS {
                let t = t0 + j as f32;
                let (x, y) = (start.0 + sign * t * dir.0, start.1 + sign * t * dir.1);
                inside[j] = !(x < -0.5 || y < -0.5 || x > right || y > bottom);
                for c in 0..3 {
                    let (xi, yi) = (nearest(x + across[c] * normal.0), nearest(y + across[c] * normal.1));
                    let ok = (xi >= 0.0) & (yi >= 0.0) & (xi < wf) & (yi < hf);
                    (xs[j][c], ys[j][c]) = (xi, yi);
                    // Past the mask's end for a pixel outside the image, which is no edge.
                    index[j][c] = if ok { whole(yi) * w as u32 + whole(xi) } else { u32::MAX };
                }
            }
            for j in 0..STEPS {
                for c in 0..3 {
                    hits[j][c] = edges.get(index[j][c] as usize).is_some_and(|&e| e != 0);
                }
            }
            let mut stop = STEPS;
            for j in 0..STEPS {
                let hit = hits[j][0] | hits[j][1] | hits[j][2];
                gap = if hit { 0 } else { gap + 1 };
                if !inside[j] || gap > max_gap {
                    stop = j;
                    break;
                }
            }
            // Each pixel written to the next free slot, which it keeps if it is an edge.
            let mut n = found.len();
            found.resize(n + 3 * stop, (0.0, 0.0));
            for j in 0..stop {
                for c in 0..3 {
                    found[n] = (xs[j][c], ys[j][c]);
                    n += usize::from(hits[j][c]);
                }
            }
            found.truncate(n);
            if stop < STEPS {
                break;
            }
            t0 += STEPS as f32;
        }
    }
}

/// The rho bin of pixel `(u, v)` at the angle of the fixed-point `cos`
/// and `sin`: `u cos + v sin` rounded, halves up (the shift floors, as it
/// is arithmetic). Its row of the accumulator is offset by the row's lowest
/// bin ([`Hough::layout`]).
#[inline(always)]
fn rho_bin(u: i32, v: i32, cos: i32, sin: i32) -> i32 {
    (u * cos + v * sin + ONE / 2) >> SHIFT
}

/// Steps of a walk taken at once.
const STEPS: usize = 16;

/// The integer nearest to `x`, halves up: `floor(x + 0.5)`, as a float (a
/// vectorised rounding, where a conversion to an integer with Rust's
/// saturating semantics is done lane by lane).
#[inline(always)]
fn nearest(x: f32) -> f32 {
    (x + 0.5).floor()
}

/// A whole number in `[0, 2^23)` held as a float, as an integer: added to
/// 2^23 it is the mantissa (the float's integer conversion without the
/// range checks that keep it from vectorising).
#[inline(always)]
fn whole(x: f32) -> u32 {
    const TWO_23: f32 = 8_388_608.0;
    (x + TWO_23).to_bits() - TWO_23.to_bits()
}

/// Principal direction of a pixel set.
fn refit(points: &[(f32, f32)]) -> Option<(f32, f32)> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f32;
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
    let (mut sxx, mut sxy, mut syy) = (0.0f32, 0.0f32, 0.0f32);
    for p in points {
        let (dx, dy) = (p.0 - mx, p.1 - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    Some((angle.cos(), angle.sin()))
}

/// Fisher-Yates with a fixed-seed xorshift: the same image always gives the
/// same segments.
fn shuffle(points: &mut [u32]) {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    for i in (1..points.len()).rev() {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let j = (state % (i as u64 + 1)) as usize;
        points.swap(i, j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_extremes_are_those_min_by_and_max_by_choose() {
        // Points on a grid, so that several lie equally far along a direction.
        let mut state = 9u32;
        let mut next = move || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 20) as f32 % 7.0
        };
        for dir in [(1.0, 0.0), (0.0, 1.0), (0.6, 0.8), (-0.8, 0.6)] {
            let points: Vec<(f32, f32)> = (0..40).map(|_| (next(), next())).collect();
            let start = (3.0, 2.0);
            let along = |p: &(f32, f32)| (p.0 - start.0) * dir.0 + (p.1 - start.1) * dir.1;
            let lo = points.iter().min_by(|a, b| along(a).total_cmp(&along(b))).copied();
            let hi = points.iter().max_by(|a, b| along(a).total_cmp(&along(b))).copied();
            assert_eq!(Some(extremes(&points, start, dir)), lo.zip(hi), "{dir:?}");
            let ties = points.iter().filter(|p| along(p) == along(&lo.unwrap_or(start))).count();
            assert!(dir.0 * dir.1 != 0.0 || ties > 1, "{dir:?}: ties to choose among");
        }
        assert_eq!(extremes(&[], (1.0, 2.0), (1.0, 0.0)), ((1.0, 2.0), (1.0, 2.0)));
    }

    fn draw(edges: &mut [u8], w: usize, a: (f32, f32), b: (f32, f32)) {
        let n = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize;
        for k in 0..=n {
            let t = k as f32 / n as f32;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            edges[y.round() as usize * w + x.round() as usize] = 1;
        }
    }

    /// Distance of a point from the segment's line \[px\].
    fn distance(line: &((f32, f32), (f32, f32)), u: f32, v: f32) -> f32 {
        let ((x0, y0), (x1, y1)) = *line;
        let (dx, dy) = (x1 - x0, y1 - y0);
        ((u - x0) * dy - (v - y0) * dx).abs() / dx.hypot(dy)
    }

    /// The walk one step at a time: [`walk`]'s reference.
    pub(super) fn walk_step_by_step(
        edges: &[u8],
        (w, h): (usize, usize),
        start: (f32, f32),
        dir: (f32, f32),
        max_gap: u32,
    ) -> Vec<(f32, f32)> {
        let mut found = vec![(start.0.round(), start.1.round())];
        let normal = (-dir.1, dir.0);
        for sign in [1.0f32, -1.0] {
            let (mut gap, mut t) = (0, 1.0f32);
            loop {
                let (x, y) = (start.0 + sign * t * dir.0, start.1 + sign * t * dir.1);
                if x < -0.5 || y < -0.5 || x > w as f32 - 0.5 || y > h as f32 - 0.5 {
                    break;
                }
                let mut hit = false;
                for d in [0.0f32, -1.0, 1.0] {
                    let (xi, yi) = ((x + d * normal.0 + 0.5).floor() as i64, (y + d * normal.1 + 0.5).floor() as i64);
                    let inside = xi >= 0 && yi >= 0 && (xi as usize) < w && (yi as usize) < h;
                    if inside && edges[yi as usize * w + xi as usize] != 0 {
                        found.push((xi as f32, yi as f32));
                        hit = true;
                    }
                }
                gap = if hit { 0 } else { gap + 1 };
                if gap > max_gap {
                    break;
                }
                t += 1.0;
            }
        }
        found
    }

    #[test]
    fn the_walk_by_batches_finds_the_pixels_of_the_walk_step_by_step() {
        // Random masks, dense and sparse, lines in every direction from anywhere, to the borders.
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let (mut found, mut walks) = (Vec::new(), 0);
        for (w, h) in [(64, 48), (17, 100), (200, 5)] {
            for density in [0.05, 0.4, 0.9] {
                let edges: Vec<u8> = (0..w * h).map(|_| u8::from(next() < density)).collect();
                for _ in 0..200 {
                    let start = (next() * w as f32, next() * h as f32);
                    let angle = next() * std::f32::consts::TAU;
                    let max_gap = (next() * 6.0) as u32;
                    walk(&edges, w, h, start, (angle.cos(), angle.sin()), max_gap, &mut found);
                    let expected = walk_step_by_step(&edges, (w, h), start, (angle.cos(), angle.sin()), max_gap);
                    assert_eq!(found, expected, "{w} x {h}, density {density}, from {start:?} at {angle} rad");
                    walks += usize::from(found.len() > 2 * STEPS);
                }
            }
        }
        assert!(walks > 100, "{walks} walks longer than a batch");
    }

    #[test]
    fn each_angle_has_a_row_of_the_bins_its_pixels_reach_and_no_more() {
        for (w, h) in [(37, 23), (1, 1), (64, 3), (2, 90)] {
            let mut hough = Hough::default();
            hough.segments(
                &mut vec![0; w * h],
                &[],
                None,
                (w, h),
                &HoughParams { threshold: 20, min_length_px: 25.0, max_gap_px: 3 },
                &mut Vec::new(),
            );
            let mut rows = vec![(usize::MAX, 0); THETAS];
            for (u, v) in (0..w * h).map(|k| (k % w, k / w)) {
                hough.bins(u as f32, v as f32, None);
                for (row, &b) in rows.iter_mut().zip(&hough.bins) {
                    *row = (row.0.min(b as usize), row.1.max(b as usize));
                }
            }
            // In order, end to end, from 0 to the last bin.
            assert_eq!(rows[0].0, 0, "{w} x {h}");
            assert!(rows.windows(2).all(|p| p[1].0 == p[0].1 + 1), "{w} x {h}: {rows:?}");
            assert_eq!(rows[THETAS - 1].1 + 1, hough.accumulator.len(), "{w} x {h}");
        }
    }

    #[test]
    fn recovers_known_segments() {
        let (w, h) = (200, 150);
        let mut edges = vec![0u8; w * h];
        let truth = [((20.0, 30.0), (180.0, 40.0)), ((30.0, 100.0), (150.0, 100.0)), ((100.0, 10.0), (120.0, 140.0))];
        for (a, b) in truth {
            draw(&mut edges, w, a, b);
        }
        let mut hough = Hough::default();
        let mut out = Vec::new();
        let params = HoughParams { threshold: 30, min_length_px: 30.0, max_gap_px: 3 };
        let pixels: Vec<u32> = (0..w * h).filter(|&k| edges[k] != 0).map(|k| k as u32).collect();
        let mut directed = edges.clone();
        hough.segments(&mut edges, &pixels, None, (w, h), &params, &mut out);
        // Gradient-directed voting, each pixel given the normal of its true line.
        let normal_of = |k: u32| {
            let (u, v) = ((k as usize % w) as f32, (k as usize / w) as f32);
            let line = truth.iter().min_by(|x, y| distance(x, u, v).total_cmp(&distance(y, u, v))).unwrap();
            let dir = (line.1 .0 - line.0 .0, line.1 .1 - line.0 .1);
            ((dir.1.atan2(dir.0).to_degrees() + 90.0).rem_euclid(180.0).round() as u32 % 180) as u8
        };
        let normals = |k: usize| normal_of(k as u32);
        let mut out_directed = Vec::new();
        hough.segments(&mut directed, &pixels, Some((&normals, 10)), (w, h), &params, &mut out_directed);
        for ((a, b), out) in truth.iter().flat_map(|&t| [(t, &out), (t, &out_directed)]) {
            let expected = Segment { a: [a.0, a.1], b: [b.0, b.1] };
            let found = out.iter().find(|s| {
                let d = (s.angle_deg() - expected.angle_deg()).abs();
                d.min(180.0 - d) < 1.0 && (s.length() - expected.length()).abs() < 2.0
            });
            let s = found.unwrap_or_else(|| panic!("segment {a:?}-{b:?} not found in {out:?}"));
            let close = |p: [f32; 2], q: (f32, f32)| (p[0] - q.0).hypot(p[1] - q.1) <= 1.0;
            assert!((close(s.a, a) && close(s.b, b)) || (close(s.a, b) && close(s.b, a)), "{s:?} vs {a:?}-{b:?}");
        }
    }
}
