//! Alg. 1 line 2: Canny edge detection (Gaussian smoothing, Sobel gradient,
//! non-maximum suppression, hysteresis), on a float image.
//!
//! Written for speed: the filters run in one pass over the rows
//! ([`filter`]), each row's intermediate results kept in rings of a few
//! rows that stay in cache, and the suppression takes each row as soon as
//! it is complete ([`Suppression`], a [`RowSink`]); the hysteresis touches
//! only the candidates; every per-pixel loop is a straight loop over a
//! row that the compiler vectorises; no-data travels as NaN (which fails
//! every comparison, so it is never an edge); magnitudes stay squared; and
//! the gradient direction is computed only at the few pixels above the low
//! threshold, by comparing `|gy|` with `tan(22.5 deg) |gx|` instead of
//! calling `atan2`.

/// The 5-tap binomial kernel (a Gaussian of sigma about 1 px).
pub const SMOOTH5: [f32; 5] = [0.0625, 0.25, 0.375, 0.25, 0.0625];
/// The smoothing kernel's radius \[px\].
const R: usize = 2;

mod suppression;
pub use suppression::{LinkScratch, NoiseWeight, Suppression};

/// Ring buffers of [`filter`]: five rows of the horizontal smoothing pass
/// (weighted values and the valid pixels' weights), three of the smoothed
/// image, four of the derivative and of its gradient magnitude; and one row
/// of each of the source's values and validity and of the windows' weights.
#[derive(Debug, Default)]
pub struct FilterScratch {
    numerator: Vec<f32>,
    count: Vec<u16>,
    smooth: Vec<f32>,
    row_value: Vec<f32>,
    valid: Vec<u16>,
    total: Vec<u16>,
    derivative: Vec<f32>,
    magnitude: Vec<f32>,
}

/// What [`filter`] writes whole, each w x h.
pub struct Filtered<'a> {
    /// The vertical derivative of the smoothed inverse depth, Canny's input,
    /// when it is wanted whole (best from [`aligned`]); its rows reach
    /// [`filter`]'s caller either way.
    pub derivative: Option<&'a mut [f32]>,
    /// 1 where the smoothed image has no value (a real hole), else 0.
    pub holes: &'a mut Vec<u8>,
}

/// The filters ahead of Canny's suppression, over a w x h depth image \[m\]
/// (0 or NaN = no reading), in one pass over the rows:
/// 1. inverse depth (NaN where there is no reading);
/// 2. a normalised convolution with [`SMOOTH5`] in both directions: each
///    pixel becomes the weighted mean of the valid pixels of its 5 x 5
///    window, or NaN when they carry less than half the window's weight, so
///    that an isolated dropout is filled from its neighbours instead of
///    blanking every filter window that touches it, and only real holes stay
///    holes;
/// 3. the central vertical difference `(f[v+1] - f[v-1]) / 2` (NaN on the
///    first and last rows);
/// 4. the Sobel sums of that squared (the squared gradient times 64; 0 on
///    the border and where any input is NaN).
///
/// Each row `v` in `1..h - 1` goes to `rows` ([`RowSink::row`]) as soon
/// as it is complete, in order, with the rows above and below it
/// (`[v - 1, v, v + 1]` of each), so that the suppression reads them while
/// they are in cache and the magnitude never takes a whole image.
///
/// The same bits as the four passes one after the other
/// ([`tests::four_passes`]), with the intermediate images reduced to rings
/// of rows.
#[inline(always)]
pub fn filter(depth: &[f32], w: usize, h: usize, scratch: &mut FilterScratch, out: Filtered, rows: &mut impl RowSink) {
    let Filtered { mut derivative, holes } = out;
    holes.resize(w * h, 1);
    let whole_fits = derivative.as_ref().is_none_or(|d| d.len() == w * h);
    if w <= 2 * R || h <= 2 * R || depth.len() != w * h || !whole_fits {
        if let Some(d) = derivative {
            d.fill(f32::NAN);
        }
        holes.fill(1);
        return;
    }
    let FilterScratch { numerator, count, smooth, row_value, valid, total, derivative: ring_d, magnitude: ring_m } =
        scratch;
    let numerator = aligned(numerator, 5 * w);
    let count = aligned(count, 5 * w);
    let smooth = aligned(smooth, 3 * w);
    let row_value = aligned(row_value, w + 2 * PAD);
    let valid = aligned(valid, w + 2 * PAD);
    let total = aligned(total, w);
    let ring_d = aligned(ring_d, 4 * w + 2 * PAD);
    let ring_m = aligned(ring_m, 4 * w + 2 * PAD);
    let row = |k: usize| k * w..(k + 1) * w;
    let slot = |k: usize| ring_row(w, k);
    ring_d[slot(0)].fill(f32::NAN);
    ring_m[slot(0)].fill(0.0);
    if let Some(whole) = derivative.as_deref_mut() {
        whole[row(0)].fill(f32::NAN);
    }
    for s in 0..h {
        let smoothed = row(s % 3);
        if s < R || s >= h - R {
            smooth[smoothed.clone()].fill(f32::NAN);
            holes[row(s)].fill(1);
        } else {
            let rings = (&mut *numerator, &mut *count);
            smooth_row(depth, (w, s), rings, (row_value, valid), total, &mut smooth[smoothed.clone()]);
            // A hole where the smoothed value is NaN: with less than half the weight.
            for (hole, &n) in holes[row(s)].iter_mut().zip(total.iter()) {
                *hole = u8::from(n < 128);
            }
        }
        if s < 2 {
            continue;
        }
        // Derivative row d, then the magnitude of row d - 1, which completes row d - 2.
        let d = s - 1;
        derivative_row(&smooth[row((s - 2) % 3)], &smooth[smoothed], &mut ring_d[slot(d)]);
        if let Some(whole) = derivative.as_deref_mut() {
            whole[row(d)].copy_from_slice(&ring_d[slot(d)]);
        }
        if d >= 2 {
            magnitude_row(wide(ring_d, w, d - 1), &mut ring_m[slot(d - 1)]);
            if d >= 3 {
                rows.row(d - 2, three(ring_d, w, d - 2), three(ring_m, w, d - 2));
            }
        }
    }
    // The last derivative row is NaN, the last magnitude row 0.
    ring_d[slot(h - 1)].fill(f32::NAN);
    if let Some(whole) = derivative {
        whole[row(h - 1)].fill(f32::NAN);
    }
    magnitude_row(wide(ring_d, w, h - 2), &mut ring_m[slot(h - 2)]);
    rows.row(h - 3, three(ring_d, w, h - 3), three(ring_m, w, h - 3));
    ring_m[slot(h - 1)].fill(0.0);
    rows.row(h - 2, three(ring_d, w, h - 2), three(ring_m, w, h - 2));
}

/// Row `k` of a ring of four w-wide rows. The rings are padded ([`PAD`]) at
/// both ends, so that a row with a column either side of it ([`wide`]) is
/// in the buffer.
#[inline(always)]
fn ring_row(w: usize, k: usize) -> std::ops::Range<usize> {
    PAD + k % 4 * w..PAD + (k % 4 + 1) * w
}

/// Rows `v - 1`, `v` and `v + 1` of a ring, each with a column either side.
#[inline(always)]
fn wide(ring: &[f32], w: usize, v: usize) -> [&[f32]; 3] {
    [v - 1, v, v + 1].map(|k| {
        let row = ring_row(w, k);
        &ring[row.start - 1..row.end + 1]
    })
}

/// Rows `v - 1`, `v` and `v + 1` of a ring.
#[inline(always)]
fn three(ring: &[f32], w: usize, v: usize) -> [&[f32]; 3] {
    [v - 1, v, v + 1].map(|k| &ring[ring_row(w, k)])
}

/// Smoothed row `s` (`R <= s < h - R`) of the `w`-wide `depth` into `out`,
/// with each column's weight in `total`. The horizontal pass runs R rows
/// ahead of the smoothed row, into the five-row rings `(numerator, count)`;
/// the first smoothed row fills them from row 0.
#[inline(always)]
fn smooth_row(
    depth: &[f32],
    (w, s): (usize, usize),
    (numerator, count): (&mut [f32], &mut [u16]),
    scratch: (&mut [f32], &mut [u16]),
    total: &mut [u16],
    out: &mut [f32],
) {
    let row = |k: usize| k * w..(k + 1) * w;
    let (row_value, valid) = scratch;
    let first = if s == R { 0 } else { s + R };
    for r in first..=s + R {
        let ring = row(r % 5);
        let (num, counts) = (&mut numerator[ring.clone()], &mut count[ring]);
        horizontal_row(&depth[row(r)], (num, counts), (&mut *row_value, &mut *valid));
    }
    let nums: [&[f32]; 5] = std::array::from_fn(|t| &numerator[row((s + t - R) % 5)]);
    let counts: [&[u16]; 5] = std::array::from_fn(|t| &count[row((s + t - R) % 5)]);
    sum_counts(counts, total);
    vertical_row(nums, total, out);
}

/// What takes [`filter`]'s rows.
pub trait RowSink {
    /// Row `v` of the derivative and of its squared gradient magnitude, with
    /// the rows above and below it (`[v - 1, v, v + 1]`).
    fn row(&mut self, v: usize, derivative: [&[f32]; 3], magnitude: [&[f32]; 3]);
}

/// `n` values of `buffer` from its first address on a 64-byte boundary (a
/// cache line, and an AVX-512 vector), so that the rows of a w-wide ring
/// are aligned when w is a multiple of 16 and vector loads do not straddle
/// two lines. Their values are left as they were (any, the first time).
pub fn aligned<T: Copy + Default>(buffer: &mut Vec<T>, n: usize) -> &mut [T] {
    buffer.resize(n + lanes::<T>(), T::default());
    let offset = line_offset(buffer);
    &mut buffer[offset..offset + n]
}

/// The slice [`aligned`] gave out of `buffer` (not resized since), read only.
pub fn aligned_view<T>(buffer: &[T], n: usize) -> &[T] {
    let offset = line_offset(buffer);
    buffer.get(offset..offset + n).unwrap_or(&[])
}

/// Values of `T` per 64-byte line.
const fn lanes<T>() -> usize {
    64 / std::mem::size_of::<T>()
}

/// Where in `buffer` the first 64-byte boundary is, in values.
fn line_offset<T>(buffer: &[T]) -> usize {
    buffer.as_ptr().align_offset(64).min(lanes::<T>())
}

/// The horizontal pass of the normalised convolution over one row of depth
/// \[m\]: its inverse depth (0 where it has no reading) convolved into
/// `num`, and the valid pixels' weights into `count`, in sixteenths (the
/// kernel's weights times 16: 1, 4, 6, 4, 1,
/// so that a sum is a small integer and the weights cost integer adds of
/// twice as many lanes as the floats); the R columns at each end get 0.
/// `row_value` and `valid` are the row's scratch, `src.len() + 2 PAD` long.
#[inline(always)]
fn horizontal_row(src: &[f32], (num, count): (&mut [f32], &mut [u16]), (row_value, valid): (&mut [f32], &mut [u16])) {
    let w = src.len();
    // Inverse depth or 0 first, and whether it is valid, into rows padded
    // with zeros, so that the sums below run over the whole row (with no
    // scalar tail) and only its R columns at each end are set again.
    row_value[..PAD].fill(0.0);
    row_value[PAD + w..].fill(0.0);
    valid[..PAD].fill(0);
    valid[PAD + w..].fill(0);
    let (values, valids) = (&mut row_value[PAD..PAD + w], &mut valid[PAD..PAD + w]);
    for ((&z, a), ok) in src.iter().zip(values).zip(valids) {
        // A reading, as `is_valid` says, in two comparisons (false for NaN).
        let reading = z > 0.0 && z < f32::INFINITY;
        *a = if reading { 1.0 / z } else { 0.0 };
        *ok = u16::from(reading);
    }
    // The padded row's views: the window of column i starts at i - R. The
    // sums from the first product, not from 0: the same bits, as every term is at least +0.
    let [a, b, c, d, e]: [&[f32]; 5] = std::array::from_fn(|t| &row_value[PAD - R + t..PAD - R + t + w]);
    for (o, ((((&a, &b), &c), &d), &e)) in num.iter_mut().zip(a.iter().zip(b).zip(c).zip(d).zip(e)) {
        *o = SMOOTH5[0] * a + SMOOTH5[1] * b + SMOOTH5[2] * c + SMOOTH5[3] * d + SMOOTH5[4] * e;
    }
    let views: [&[u16]; 5] = std::array::from_fn(|t| &valid[PAD - R + t..PAD - R + t + w]);
    sum_counts(views, count);
    num[..R].fill(0.0);
    num[w - R..].fill(0.0);
    count[..R].fill(0);
    count[w - R..].fill(0);
}

/// Padding of [`horizontal_row`]'s scratch rows at each end: more than
/// R, and a multiple of 16, which keeps a row of floats on a 64-byte line.
const PAD: usize = 16;

/// The kernel's weights times 16, whose sums [`horizontal_row`] and
/// [`sum_counts`] count in.
const SMOOTH5_16: [u16; 5] = [1, 4, 6, 4, 1];

/// The kernel's weighted sums, in sixteenths, of five rows of counts (the
/// rows of a window, or its columns as shifted views of one row): from
/// validities (0 or 1), a window row's weight in sixteenths
/// ([`horizontal_row`]); from those, a window's weight in 256ths, at most
/// 256 (all valid).
#[inline(always)]
fn sum_counts([a, b, c, d, e]: [&[u16]; 5], out: &mut [u16]) {
    for (n, ((((&a, &b), &c), &d), &e)) in out.iter_mut().zip(a.iter().zip(b).zip(c).zip(d).zip(e)) {
        *n = SMOOTH5_16[0] * a + SMOOTH5_16[1] * b + SMOOTH5_16[2] * c + SMOOTH5_16[3] * d + SMOOTH5_16[4] * e;
    }
}

/// The vertical pass over five rows of the horizontal one, given the
/// windows' weights in 256ths (`total`, [`sum_counts`]): the weighted
/// mean, or NaN with less than half the weight. The same bits as sums of
/// the weights in floats, which are exact: multiples of 1/256 up to 1. The
/// sums from the first product, not from 0, which gives the same bits, as
/// every term is at least +0.
#[inline(always)]
fn vertical_row(nums: [&[f32]; 5], total: &[u16], out: &mut [f32]) {
    let [a, b, c, d, e] = nums;
    let columns = a.iter().zip(b).zip(c).zip(d).zip(e).zip(total);
    for (o, (((((&a, &b), &c), &d), &e), &n)) in out.iter_mut().zip(columns) {
        let acc = SMOOTH5[0] * a + SMOOTH5[1] * b + SMOOTH5[2] * c + SMOOTH5[3] * d + SMOOTH5[4] * e;
        *o = if n >= 128 { acc / (f32::from(n) * (1.0 / 256.0)) } else { f32::NAN };
    }
}

/// The central vertical difference of the rows above (`up`) and below (`down`).
#[inline(always)]
fn derivative_row(up: &[f32], down: &[f32], out: &mut [f32]) {
    for ((o, a), b) in out.iter_mut().zip(up).zip(down) {
        *o = (b - a) * 0.5;
    }
}

/// The squared Sobel magnitude of the middle row of `rows` (of the sums:
/// the gradient's times 64, without two multiplications a pixel), 0 at both
/// ends and where any input is NaN. Each row is `out`'s width plus a
/// column before and after it (whatever they hold), so that the loop runs
/// over the whole row, with no scalar tail, and only its ends are set again.
#[inline(always)]
fn magnitude_row([up, mid, down]: [&[f32]; 3], out: &mut [f32]) {
    let w = out.len();
    // Nine shifted views of length w, so that the loop has no bounds checks.
    let [u0, u1, u2] = [&up[..w], &up[1..w + 1], &up[2..w + 2]];
    let [m0, m2] = [&mid[..w], &mid[2..w + 2]];
    let [d0, d1, d2] = [&down[..w], &down[1..w + 1], &down[2..w + 2]];
    for (i, m) in out.iter_mut().enumerate() {
        let (gx, gy) = sobel_sums([u0[i], u1[i], u2[i], m0[i], m2[i], d0[i], d1[i], d2[i]]);
        let g2 = gx * gx + gy * gy;
        // NaN (no data) becomes 0: never an edge.
        *m = g2.max(0.0);
    }
    out[0] = 0.0;
    out[w - 1] = 0.0;
}

/// The direction of the gradient `(gx, gy)` modulo 180 deg, in whole
/// degrees in `0..180`: the normal angle of the edge through the pixel, as
/// the Hough transform measures it (`atan2(gy, gx)`, x right, y down). With
/// no branch and no library call, so that it vectorises: `atan` on
/// `[0, 1]` as `45 r + 15.64 r (1 - r)` deg, within 0.25 deg of it, and
/// the octant folded in by selects. No gradient (0, 0 or NaN) gives 0.
#[inline(always)]
pub fn normal_degrees(gx: f32, gy: f32) -> u8 {
    // (gx, gy) and (-gx, -gy) are one normal modulo 180 deg: fold onto gx >= 0.
    let y = if gx < 0.0 { -gy } else { gy };
    let (ax, ay) = (gx.abs(), y.abs());
    let (small, large) = (ax.min(ay), ax.max(ay));
    let r = if large > 0.0 { small / large } else { 0.0 };
    let t = r * (45.0 + 15.64 * (1.0 - r));
    let a = if ay > ax { 90.0 - t } else { t };
    let angle = if y < 0.0 { 180.0 - a } else { a };
    ((angle + 0.5) as u32 % 180) as u8
}

/// [`normal_degrees`] at index `k` of the w-wide `image` (not on its border).
pub fn normal_at(image: &[f32], w: usize, k: usize) -> u8 {
    let (u, v) = super::column_row(k, w);
    let (gx, gy) = sobel(&image[(v - 1) * w..], &image[v * w..], &image[(v + 1) * w..], u);
    normal_degrees(gx, gy)
}

/// The Sobel sums (the gradient times 8) at column `u` of the row `mid`, with the rows above and below.
#[inline(always)]
fn sobel(up: &[f32], mid: &[f32], down: &[f32], u: usize) -> (f32, f32) {
    let (l, r) = (u - 1, u + 1);
    sobel_sums([up[l], up[u], up[r], mid[l], mid[r], down[l], down[u], down[r]])
}

/// The Sobel sums (the gradient times 8) from a pixel's eight neighbours:
/// up-left, up, up-right, left, right, down-left, down, down-right. The one
/// formula of [`magnitude_row`], [`suppress_block`] and [`sobel`], so that
/// all three give the same bits.
#[inline(always)]
fn sobel_sums([ul, uc, ur, ml, mr, dl, dc, dr]: [f32; 8]) -> (f32, f32) {
    let gx = ur + 2.0 * mr + dr - ul - 2.0 * ml - dl;
    let gy = dl + 2.0 * dc + dr - ul - 2.0 * uc - ur;
    (gx, gy)
}

#[cfg(test)]
mod tests {
    use super::suppression::{direction, Direction};
    use super::*;
    use crate::depth::is_valid;

    /// A seeded generator of uniform values in `[0, 1)` (a linear congruential one).
    fn uniform(seed: u32) -> impl FnMut() -> f32 {
        let mut state = seed;
        move || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32
        }
    }

    /// Rows `v - 1`, `v` and `v + 1` of a w-wide image.
    fn rows(image: &[f32], w: usize, v: usize) -> [&[f32]; 3] {
        [v - 1, v, v + 1].map(|r| &image[r * w..(r + 1) * w])
    }

    /// The squared Sobel magnitude of a whole image, 0 on its border.
    fn magnitude_of(image: &[f32], w: usize, h: usize) -> Vec<f32> {
        let mut m = vec![0.0; w * h];
        // The image with a value before and after it, so that each row has a column either side.
        let padded: Vec<f32> = [0.0].iter().chain(image).chain(&[0.0]).copied().collect();
        for v in 1..h - 1 {
            let wide = [v - 1, v, v + 1].map(|r| &padded[r * w..(r + 1) * w + 2]);
            magnitude_row(wide, &mut m[v * w..(v + 1) * w]);
        }
        m
    }

    /// The suppression of whole images, row by row, then the hysteresis.
    fn suppress_and_link(
        image: &[f32],
        magnitude: &[f32],
        (w, h): (usize, usize),
        thresholds: (f32, f32),
        scratch: &mut LinkScratch,
        edges: &mut Vec<u8>,
        found: &mut Vec<u32>,
    ) {
        let mut suppression = Suppression::new((w, h), thresholds, scratch, edges, found);
        for v in 1..h - 1 {
            suppression.suppress_row(v, rows(image, w, v), rows(magnitude, w, v));
        }
        suppression.link();
    }

    fn run(image: &[f32], w: usize, h: usize, low: f32, high: f32) -> Vec<u8> {
        let (mut s, mut e, mut f) = (LinkScratch::default(), Vec::new(), Vec::new());
        let m = magnitude_of(image, w, h);
        suppress_and_link(image, &m, (w, h), (low, high), &mut s, &mut e, &mut f);
        assert_eq!(f.len(), e.iter().filter(|&&x| x == 1).count());
        e
    }

    /// The normalised convolution of a whole image (NaN = invalid, every
    /// valid value positive), pixel by pixel in floats: the horizontal sums
    /// of values and of valid weights, then their vertical sums, each from 0
    /// and in the kernel's order, and the weighted mean where the weight is
    /// at least half.
    fn smooth_with_holes(input: &[f32], w: usize, h: usize) -> Vec<f32> {
        let (mut num, mut den) = (vec![0.0f32; w * h], vec![0.0f32; w * h]);
        for v in 0..h {
            for u in R..w - R {
                let (mut acc, mut wsum) = (0.0, 0.0);
                for t in 0..5 {
                    let x = input[v * w + u + t - R];
                    let x = if x.is_nan() { 0.0 } else { x };
                    acc += SMOOTH5[t] * x;
                    wsum += if x > 0.0 { SMOOTH5[t] } else { 0.0 };
                }
                (num[v * w + u], den[v * w + u]) = (acc, wsum);
            }
        }
        let mut out = vec![f32::NAN; w * h];
        for v in R..h - R {
            for u in 0..w {
                let (mut acc, mut wsum) = (0.0, 0.0);
                for t in 0..5 {
                    acc += SMOOTH5[t] * num[(v + t - R) * w + u];
                    wsum += SMOOTH5[t] * den[(v + t - R) * w + u];
                }
                out[v * w + u] = if wsum >= 0.5 { acc / wsum } else { f32::NAN };
            }
        }
        out
    }

    /// The Kinect v1's noise model's weight.
    fn kinect() -> NoiseWeight {
        NoiseWeight::of_model(0.0012, 0.0019, 0.4).expect("a least above 0")
    }

    #[test]
    fn the_noise_weight_evens_out_the_noise_of_inverse_depth() {
        let weight = kinect();
        // The quietest range, from the model's least in inverse depth.
        assert!((1.0 / weight.quietest - 1.98).abs() < 0.01, "{}", 1.0 / weight.quietest);
        for z in [0.5f32, 0.7, 1.0, 1.5, 1.9] {
            let f = 1.0 / z;
            let sigma = 0.0012 + 0.0019 * (z - 0.4).powi(2);
            // The weighted noise is the least at every range nearer than the quietest.
            let weighted = weight.at(f) * sigma / (z * z);
            assert!((weighted / weight.least - 1.0).abs() < 1e-4, "z {z}: {weighted} against {}", weight.least);
        }
        assert!((weight.at(2.0) - 1.0 / 3.18).abs() < 0.01, "three times the noise at 0.5 m: {}", weight.at(2.0));
        for f in [1.0 / 2.0, 1.0 / 4.5, 0.0, f32::NAN, f32::NEG_INFINITY] {
            assert_eq!(weight.at(f), 1.0, "f {f}");
        }
        for (base, quadratic, offset) in [(0.001, 0.0, 0.4), (0.001, 0.002, 0.0), (f64::NAN, 0.001, 0.4)] {
            assert_eq!(NoiseWeight::of_model(base, quadratic, offset), None);
        }
    }

    /// [`filter`]'s four steps as four passes over whole images: its reference.
    pub(super) fn four_passes(depth: &[f32], w: usize, h: usize) -> (Vec<f32>, Vec<f32>, Vec<u8>) {
        let inverse: Vec<f32> = depth.iter().map(|&z| if is_valid(z) { 1.0 / z } else { f32::NAN }).collect();
        let smooth = smooth_with_holes(&inverse, w, h);
        let mut derivative = vec![f32::NAN; w * h];
        for v in 1..h - 1 {
            let (up, down) = (&smooth[(v - 1) * w..v * w], &smooth[(v + 1) * w..(v + 2) * w]);
            derivative_row(up, down, &mut derivative[v * w..(v + 1) * w]);
        }
        let magnitude = magnitude_of(&derivative, w, h);
        (derivative, magnitude, smooth.iter().map(|x| u8::from(x.is_nan())).collect())
    }

    /// [`filter`]'s rows as they come, into whole images of each, and in which order.
    struct Collect {
        w: usize,
        derivative: Vec<f32>,
        magnitude: Vec<f32>,
        order: Vec<usize>,
    }

    impl RowSink for Collect {
        fn row(&mut self, v: usize, derivative: [&[f32]; 3], magnitude: [&[f32]; 3]) {
            let w = self.w;
            for (r, (d, m)) in derivative.iter().zip(magnitude).enumerate() {
                self.derivative[(v + r - 1) * w..(v + r) * w].copy_from_slice(d);
                self.magnitude[(v + r - 1) * w..(v + r) * w].copy_from_slice(m);
            }
            self.order.push(v);
        }
    }

    #[test]
    fn the_one_pass_filter_gives_the_bits_of_the_four_passes() {
        // A noisy ramp with dropouts, a hole and invalid readings, at a few sizes.
        let mut next = uniform(7);
        let mut scratch = FilterScratch::default();
        for (w, h) in [(5, 5), (6, 9), (64, 48), (17, 31)] {
            let depth: Vec<f32> = (0..w * h)
                .map(|k| {
                    let (u, v) = (k % w, k / w);
                    let r = next();
                    match () {
                        _ if r < 0.03 => 0.0,
                        _ if r < 0.04 => f32::NAN,
                        _ if r < 0.045 => f32::INFINITY,
                        _ if r < 0.05 => -1.0,
                        _ if (10..20).contains(&u) && (5..12).contains(&v) => 0.0,
                        _ => 1.0 + 0.02 * v as f32 + 0.3 * f32::from(v > h / 2) + 0.01 * r,
                    }
                })
                .collect();
            let (d0, m0, holes0) = four_passes(&depth, w, h);
            let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            for whole in [true, false] {
                let (mut d, mut holes) = (vec![0.0; w * h], Vec::new());
                // The rows as they come, into whole images of each, and in which order.
                let mut rows =
                    Collect { w, derivative: vec![f32::NAN; w * h], magnitude: vec![0.0; w * h], order: vec![] };
                let out = Filtered { derivative: whole.then_some(&mut d[..]), holes: &mut holes };
                filter(&depth, w, h, &mut scratch, out, &mut rows);
                let Collect { derivative: d_rows, magnitude: m_rows, order, .. } = rows;
                assert_eq!(order, (1..h - 1).collect::<Vec<_>>(), "rows, {w} x {h}");
                if whole {
                    assert_eq!(bits(&d), bits(&d0), "derivative, {w} x {h}");
                }
                assert_eq!(bits(&d_rows), bits(&d0), "derivative rows, {w} x {h}");
                assert_eq!(bits(&m_rows), bits(&m0), "magnitude rows, {w} x {h}");
                assert_eq!(holes, holes0, "holes, {w} x {h}");
            }
        }
    }

    #[test]
    fn the_suppression_by_blocks_marks_what_the_per_pixel_test_marks() {
        // Noise with NaN holes, at widths with and without a partial last block.
        let mut next = uniform(11);
        for (w, h) in [(100, 37), (64, 20), (130, 9)] {
            let image: Vec<f32> = (0..w * h).map(|_| if next() < 0.02 { f32::NAN } else { next() }).collect();
            let m = magnitude_of(&image, w, h);
            let (low, high) = (0.1, 0.2);
            let mut expected = vec![0u8; w * h];
            for v in 1..h - 1 {
                for u in 1..w - 1 {
                    let k = v * w + u;
                    let (gx, gy) = sobel(&image[(v - 1) * w..], &image[v * w..], &image[(v + 1) * w..], u);
                    let (a, b) = match direction(gx, gy) {
                        Direction::Across => (k - 1, k + 1),
                        Direction::Down => (k - w, k + w),
                        Direction::Falling => (k - w - 1, k + w + 1),
                        Direction::Rising => (k - w + 1, k + w - 1),
                    };
                    expected[k] = u8::from(m[k] >= 64.0 * low * low && m[k] >= m[a] && m[k] > m[b]);
                }
            }
            // Every candidate strong: the hysteresis then keeps them all.
            let (mut s, mut e, mut f) = (LinkScratch::default(), Vec::new(), Vec::new());
            suppress_and_link(&image, &m, (w, h), (low, low), &mut s, &mut e, &mut f);
            assert_eq!(e, expected, "{w} x {h}");
            assert!(e.contains(&1), "{w} x {h}: some edges");
            // With a higher strong threshold, no more than those.
            let weak_linked = run(&image, w, h, low, high);
            assert!(weak_linked.iter().zip(&expected).all(|(&x, &y)| x <= y), "{w} x {h}");
            // Weighted by the noise at each pixel's depth (0.4-3.4 m, some with no reading): the
            // same maxima, strong where the weighted gradient passes the high threshold, weak
            // where it does not but the gradient passes the low one; seeds lost only near.
            let depth: Vec<f32> = (0..w * h).map(|_| if next() < 0.05 { 0.0 } else { 0.4 + 3.0 * next() }).collect();
            let weight = kinect();
            let marks: Vec<u8> = (0..w * h)
                .map(|k| match expected[k] {
                    0 => 0,
                    _ if m[k] * weight.squared_at_depth(depth[k]) >= 64.0 * high * high => 2,
                    _ => u8::from(m[k] >= 64.0 * low * low),
                })
                .collect();
            let (mut s, mut e, mut f) = (LinkScratch::default(), Vec::new(), Vec::new());
            let mut suppression =
                Suppression::new((w, h), (low, high), &mut s, &mut e, &mut f).weighted(&depth, Some(weight));
            for v in 1..h - 1 {
                suppression.suppress_row(v, rows(&image, w, v), rows(&m, w, v));
            }
            assert_eq!(e, marks, "{w} x {h}, weighted");
            let unweighted = |k: usize| m[k] >= 64.0 * high * high;
            let lost = (0..w * h).filter(|&k| marks[k] == 1 && unweighted(k));
            assert!(lost.clone().count() > 0, "{w} x {h}: some seeds too weak for their depth");
            assert!(lost.clone().all(|k| depth[k] > 0.0 && depth[k] < 1.98), "{w} x {h}: only near ones");
        }
    }

    #[test]
    fn the_hysteresis_keeps_the_candidates_eight_connected_to_a_strong_one() {
        let mut next = uniform(13);
        for (w, h) in [(60, 40), (33, 17)] {
            let image: Vec<f32> = (0..w * h).map(|_| if next() < 0.02 { f32::NAN } else { next() }).collect();
            let m = magnitude_of(&image, w, h);
            let (low, high) = (0.1, 0.25);
            // The candidates (all kept when every one is strong), then a flood from the strong ones.
            let candidates = run(&image, w, h, low, low);
            let mut expected: Vec<u8> =
                (0..w * h).map(|k| u8::from(candidates[k] == 1 && m[k] >= 64.0 * high * high)).collect();
            let mut todo: Vec<usize> = (0..w * h).filter(|&k| expected[k] == 1).collect();
            assert!(!todo.is_empty() && todo.len() < candidates.iter().filter(|&&c| c == 1).count());
            while let Some(k) = todo.pop() {
                let (u, v) = ((k % w) as i64, (k / w) as i64);
                for (du, dv) in (-1..=1).flat_map(|dv| (-1..=1).map(move |du| (du, dv))) {
                    let (uu, vv) = (u + du, v + dv);
                    if (0..w as i64).contains(&uu) && (0..h as i64).contains(&vv) {
                        let n = (vv * w as i64 + uu) as usize;
                        if candidates[n] == 1 && expected[n] == 0 {
                            expected[n] = 1;
                            todo.push(n);
                        }
                    }
                }
            }
            assert_eq!(run(&image, w, h, low, high), expected, "{w} x {h}");
        }
    }

    #[test]
    fn a_second_frame_on_the_same_buffers_gives_what_a_fresh_one_gives() {
        // Two noise frames in a row; between them some edges are cleared, as
        // the boundary test and the Hough transform do.
        let mut next = uniform(3);
        let (w, h) = (90, 40);
        let (mut s, mut e, mut f) = (LinkScratch::default(), Vec::new(), Vec::new());
        for frame in 0..3 {
            let image: Vec<f32> = (0..w * h).map(|_| if next() < 0.02 { f32::NAN } else { next() }).collect();
            let m = magnitude_of(&image, w, h);
            suppress_and_link(&image, &m, (w, h), (0.1, 0.2), &mut s, &mut e, &mut f);
            let fresh = run(&image, w, h, 0.1, 0.2);
            assert_eq!(e, fresh, "frame {frame}");
            assert!(fresh.contains(&1), "frame {frame}: some edges");
            for &k in f.iter().step_by(3) {
                e[k as usize] = 0;
            }
        }
        // A mask of another size is cleared whole.
        let mut wrong = vec![1u8; 7];
        let image = vec![0.5f32; w * h];
        suppress_and_link(&image, &magnitude_of(&image, w, h), (w, h), (0.1, 0.2), &mut s, &mut wrong, &mut f);
        assert!(wrong.len() == w * h && wrong.iter().all(|&x| x == 0) && f.is_empty());
    }

    #[test]
    fn the_normal_is_within_a_degree_of_atan2() {
        let mut next = uniform(5);
        for _ in 0..100_000 {
            let (gx, gy) = (next() - 0.5, next() - 0.5);
            let exact = gy.atan2(gx).to_degrees().rem_euclid(180.0);
            let d = (f32::from(normal_degrees(gx, gy)) - exact).abs();
            assert!(d.min(180.0 - d) <= 0.75, "({gx}, {gy}): {} against {exact}", normal_degrees(gx, gy));
        }
        for (gx, gy, deg) in
            [(1.0, 0.0, 0), (0.0, 1.0, 90), (-1.0, 0.0, 0), (1.0, 1.0, 45), (1.0, -1.0, 135), (0.0, 0.0, 0)]
        {
            assert_eq!(normal_degrees(gx, gy), deg, "({gx}, {gy})");
        }
        assert_eq!(normal_degrees(f32::NAN, 1.0), normal_degrees(f32::NAN, 1.0));
    }

    #[test]
    fn a_step_gives_one_line_of_edges() {
        let (w, h) = (40, 30);
        let image: Vec<f32> = (0..w * h).map(|k| if k / w < 15 { 0.0 } else { 1.0 }).collect();
        let e = run(&image, w, h, 0.1, 0.2);
        for u in 2..w - 2 {
            let rows: Vec<usize> = (0..h).filter(|&v| e[v * w + u] == 1).collect();
            assert!(rows == vec![15] || rows == vec![14], "column {u}: edges at rows {rows:?}");
        }
    }

    #[test]
    fn a_diagonal_step_is_thin_and_no_data_is_never_an_edge() {
        let (w, h) = (40, 40);
        let image: Vec<f32> = (0..w * h)
            .map(|k| {
                let (u, v) = (k % w, k / w);
                if u < 5 {
                    f32::NAN
                } else if u + v < 40 {
                    0.0
                } else {
                    1.0
                }
            })
            .collect();
        let e = run(&image, w, h, 0.1, 0.2);
        for v in 5..h - 5 {
            let cols: Vec<usize> = (0..w).filter(|&u| e[v * w + u] == 1).collect();
            assert!(cols.len() <= 2 && cols.iter().all(|&u| u > 5), "row {v}: edges at {cols:?}");
        }
        // Weak edges alone (below high everywhere) give nothing.
        assert!(run(&image, w, h, 0.1, 10.0).iter().all(|&x| x == 0));
    }

    #[test]
    fn smoothing_fills_isolated_holes_and_keeps_large_ones() {
        let (w, h) = (30, 30);
        // Positive, as inverse depth is.
        let mut image: Vec<f32> = (0..w * h).map(|k| 1.0 + (k % w) as f32 * 0.1).collect();
        image[10 * w + 10] = f32::NAN;
        for v in 20..28 {
            for u in 20..28 {
                image[v * w + u] = f32::NAN;
            }
        }
        let out = smooth_with_holes(&image, w, h);
        // A linear ramp is kept exactly away from holes; the single hole is filled within the ramp's slope.
        for u in 3..15 {
            assert!((out[5 * w + u] - 1.0 - u as f32 * 0.1).abs() < 1e-5, "at {u}: {}", out[5 * w + u]);
            assert!((out[10 * w + u] - 1.0 - u as f32 * 0.1).abs() < 0.06, "at {u}: {}", out[10 * w + u]);
        }
        assert!(out[24 * w + 24].is_nan(), "the middle of a large hole stays a hole");
        assert!(out[w + 10].is_nan(), "the border is NaN");
    }
}
