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
/// `u cos + v sin + w` fits an i32 for images up to [`MAX_SIDE`] px, and
/// is off from the float by at most 0.1 px for a 1,280 x 960 image.
const ONE: i32 = 1 << 14;
const SHIFT: u32 = 14;
/// The widest and tallest image the transform takes \[px\]; a larger one gives no segments.
pub const MAX_SIDE: usize = 40_000;
/// Mask value of an edge pixel whose votes are in the accumulator.
const VOTED: u8 = 2;

/// Reusable accumulator and tables.
#[derive(Debug, Default)]
pub struct Hough {
    /// Votes per (theta, rho), saturating at 255: a bin is followed as soon as it reaches the threshold (at most 255), so counts beyond it never matter.
    accumulator: Vec<u8>,
    cos: Vec<f32>,
    sin: Vec<f32>,
    /// `cos` and `sin` in fixed point, [`ONE`] = 1, for the votes' integer arithmetic.
    cos_fixed: Vec<i32>,
    sin_fixed: Vec<i32>,
    /// Where each angle's row of the accumulator starts.
    base: Vec<u32>,
    normals: Vec<u8>,
    /// One vote's accumulator indices and new counts, one per angle.
    bins: Vec<u32>,
    votes: Vec<u8>,
    window: usize,
    offset: f32,
    points: Vec<u32>,
    found: Vec<(f32, f32)>,
    found_before: Vec<(f32, f32)>,
    rhos: usize,
}

impl Hough {
    with_simd! { Hough;
        /// Finds segments in `edges` (w x h, 1 = edge), which it consumes;
        /// `pixels` lists the indices of its edge pixels. With `normals` (each
        /// pixel's edge normal angle in whole degrees, `0..180`, and a window in
        /// degrees below 90), a pixel votes only for the angles within the window
        /// of its own normal (O'Gorman and Clowes' gradient-directed voting),
        /// which cuts the votes by `180 / (2 window + 1)` and the spurious peaks
        /// with them; without, it votes at every angle. An image wider or taller
        /// than [`MAX_SIDE`] gives none.
        /// With AVX2 where the CPU has it (the vote's bins eight at a time).
        pub fn segments(
            &mut self,
            edges: &mut [u8],
            pixels: &[u32],
            normals: Option<(&[u8], u32)>,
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
        normals: Option<(&[u8], u32)>,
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
            self.cos_fixed = self.cos.iter().map(fixed).collect();
            self.sin_fixed = self.sin.iter().map(fixed).collect();
        }
        // rho = u cos + v sin lies in (-w, diagonal) for theta in [0, 180).
        let offset = w as f32;
        let rhos = w + (w as f32).hypot(h as f32).ceil() as usize + 2;
        if rhos != self.rhos || self.base.len() != THETAS {
            self.rhos = rhos;
            self.base = (0..THETAS).map(|t| (t * rhos) as u32).collect();
        }
        self.offset = offset;
        self.window = THETAS / 2;
        if let Some((normals, window_deg)) = normals.filter(|n| n.0.len() == pixels.len() && n.1 < 90) {
            self.window = (window_deg as usize).div_ceil(THETA_STEP_DEG);
            self.normals.resize(w * h, 0);
            for (&k, &n) in pixels.iter().zip(normals) {
                self.normals[k as usize] = n;
            }
        }
        self.accumulator.clear();
        self.accumulator.resize(THETAS * self.rhos, 0);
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
            edges[k] = VOTED;
            let (u, v) = ((k % w) as f32, (k / w) as f32);
            let Some(best) = self.vote(u, v, self.normal_of(k), params.threshold) else { continue };
            let (c, s) = (self.cos[best], self.sin[best]);
            if let Some(seg) = self.follow(edges, w, h, (u, v), (-s, c), params) {
                out.push(seg);
            }
        }
    }

    /// The angle bin nearest a pixel's edge normal when voting is restricted
    /// to a window around it.
    fn normal_of(&self, k: usize) -> Option<usize> {
        let bin = |n: u8| (usize::from(n) + THETA_STEP_DEG / 2) / THETA_STEP_DEG % THETAS;
        (self.window < THETAS / 2).then(|| bin(self.normals[k]))
    }

    /// Writes into `self.bins` the accumulator index of each angle pixel `(u, v)`
    /// votes at: every angle, or those within `window` of its edge normal.
    /// Returns the first angle and how many there are. A loop with no stores to
    /// the accumulator, so that it vectorises; the row is kept in `self` (not
    /// zeroed on the stack for every vote), each entry written before it is read.
    #[inline(always)]
    fn bins(&mut self, u: f32, v: f32, normal: Option<usize>) -> (usize, usize) {
        let (first, count) = match normal {
            Some(n) => (n + THETAS - self.window, 2 * self.window + 1),
            None => (0, THETAS),
        };
        let bins = &mut self.bins[..THETAS];
        // rho + offset + 0.5 in fixed point, floored by the shift (it is never negative).
        let (u, v) = (u as i32, v as i32);
        let shift = self.offset as i32 * ONE + ONE / 2;
        let (cos, sin, base) = (&self.cos_fixed[..THETAS], &self.sin_fixed[..THETAS], &self.base[..THETAS]);
        if count == THETAS {
            for (((b, &c), &s), &row) in bins.iter_mut().zip(cos).zip(sin).zip(base) {
                *b = row + ((u * c + v * s + shift) >> SHIFT) as u32;
            }
        } else {
            for (j, b) in bins[..count].iter_mut().enumerate() {
                let t = (first + j) % THETAS;
                *b = base[t] + ((u * cos[t] + v * sin[t] + shift) >> SHIFT) as u32;
            }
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
        let along = |p: &(f32, f32)| (p.0 - start.0) * dir.0 + (p.1 - start.1) * dir.1;
        let lo = found.iter().min_by(|a, b| along(a).total_cmp(&along(b))).copied().unwrap_or(start);
        let hi = found.iter().max_by(|a, b| along(a).total_cmp(&along(b))).copied().unwrap_or(start);
        let seg = Segment { a: [lo.0, lo.1], b: [hi.0, hi.1] };
        let long = seg.length() >= params.min_length_px;
        for &(x, y) in &found {
            let idx = y as usize * w + x as usize;
            let voted = edges[idx] == VOTED;
            edges[idx] = 0;
            // Only pixels that voted hold votes to withdraw.
            if long && voted {
                self.withdraw(x, y, self.normal_of(idx));
            }
        }
        self.found = found;
        self.found_before = before;
        long.then_some(seg)
    }
}

/// Edge pixels within one pixel of the line through `start` along `dir`,
/// walking both ways until a gap longer than `max_gap` or the border.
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
    for sign in [1.0f32, -1.0] {
        let mut gap = 0;
        let mut t = 1.0f32;
        loop {
            let (x, y) = (start.0 + sign * t * dir.0, start.1 + sign * t * dir.1);
            if x < -0.5 || y < -0.5 || x > w as f32 - 0.5 || y > h as f32 - 0.5 {
                break;
            }
            let mut hit = false;
            for d in [0.0f32, -1.0, 1.0] {
                let (xi, yi) = (nearest(x + d * normal.0), nearest(y + d * normal.1));
                if xi >= 0
                    && yi >= 0
                    && (xi as usize) < w
                    && (yi as usize) < h
                    && edges[yi as usize * w + xi as usize] != 0
                {
                    found.push((xi as f32, yi as f32));
                    hit = true;
                }
            }
            if hit {
                gap = 0;
            } else {
                gap += 1;
                if gap > max_gap {
                    break;
                }
            }
            t += 1.0;
        }
    }
}

/// The integer nearest to `x`, halves up: `floor(x + 0.5)` without the
/// library call that `round` is on the baseline x86-64 target.
fn nearest(x: f32) -> i32 {
    let y = x + 0.5;
    let i = y as i32;
    i - i32::from((i as f32) > y)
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
        let normals: Vec<u8> = pixels.iter().map(|&k| normal_of(k)).collect();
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
