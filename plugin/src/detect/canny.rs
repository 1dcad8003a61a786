//! Alg. 1 line 2: Canny edge detection (Gaussian smoothing, Sobel gradient,
//! non-maximum suppression, hysteresis), on a float image.
//!
//! Written for speed: every per-pixel pass is a straight loop over rows that
//! the compiler vectorises, no-data travels as NaN (which fails every
//! comparison, so it is never an edge), magnitudes stay squared, and the
//! gradient direction is computed only at the few pixels above the low
//! threshold, by comparing `|gy|` with `tan(22.5 deg) |gx|` instead of calling
//! `atan2`.

/// Buffers of [`smooth_with_holes`].
#[derive(Debug, Default)]
pub struct HoleScratch {
    numerator: Vec<f32>,
    weight: Vec<f32>,
    row_value: Vec<f32>,
    row_valid: Vec<f32>,
}

/// Normalised convolution with [`SMOOTH5`] in both directions: each pixel
/// becomes the weighted mean of the valid (not NaN) pixels of its 5 x 5
/// window, or NaN when they carry less than half the window's weight. So an
/// isolated dropout is filled from its neighbours instead of blanking every
/// filter window that touches it, and only real holes stay holes.
#[inline(always)]
pub fn smooth_with_holes(input: &[f32], w: usize, h: usize, scratch: &mut HoleScratch, out: &mut Vec<f32>) {
    const R: usize = 2;
    let HoleScratch { numerator, weight, row_value, row_valid } = scratch;
    numerator.resize(w * h, 0.0);
    weight.resize(w * h, 0.0);
    row_value.resize(w, 0.0);
    row_valid.resize(w, 0.0);
    out.resize(w * h, f32::NAN);
    if w <= 2 * R || h <= 2 * R || input.len() != w * h {
        out.fill(f32::NAN);
        return;
    }
    let n = w - 2 * R;
    for ((src, num), den) in input.chunks_exact(w).zip(numerator.chunks_exact_mut(w)).zip(weight.chunks_exact_mut(w)) {
        num[..R].fill(0.0);
        num[w - R..].fill(0.0);
        den[..R].fill(0.0);
        den[w - R..].fill(0.0);
        // Value-or-zero and valid-or-not first (one select per pixel), then two plain convolutions.
        let (rv, rm) = (&mut row_value[..], &mut row_valid[..]);
        for ((x, a), b) in src.iter().zip(rv.iter_mut()).zip(rm.iter_mut()) {
            let ok = !x.is_nan();
            *a = if ok { *x } else { 0.0 };
            *b = if ok { 1.0 } else { 0.0 };
        }
        let (rv, rm) = (&rv[..], &rm[..]);
        let vt: [&[f32]; 5] = std::array::from_fn(|t| &rv[t..t + n]);
        let mt: [&[f32]; 5] = std::array::from_fn(|t| &rm[t..t + n]);
        for (i, (a, b)) in num[R..w - R].iter_mut().zip(&mut den[R..w - R]).enumerate() {
            let (mut acc, mut wsum) = (0.0, 0.0);
            for t in 0..5 {
                acc += SMOOTH5[t] * vt[t][i];
                wsum += SMOOTH5[t] * mt[t][i];
            }
            *a = acc;
            *b = wsum;
        }
    }
    out[..R * w].fill(f32::NAN);
    out[(h - R) * w..].fill(f32::NAN);
    for v in R..h - R {
        let nums: [&[f32]; 5] = std::array::from_fn(|t| &numerator[(v + t - R) * w..(v + t - R + 1) * w]);
        let dens: [&[f32]; 5] = std::array::from_fn(|t| &weight[(v + t - R) * w..(v + t - R + 1) * w]);
        for (i, o) in out[v * w..(v + 1) * w].iter_mut().enumerate() {
            let (mut acc, mut wsum) = (0.0, 0.0);
            for t in 0..5 {
                acc += SMOOTH5[t] * nums[t][i];
                wsum += SMOOTH5[t] * dens[t][i];
            }
            *o = if wsum >= 0.5 { acc / wsum } else { f32::NAN };
        }
    }
}

/// The central vertical difference `(f[v+1] - f[v-1]) / 2` of a w x h image; NaN on the first and last rows.
#[inline(always)]
pub fn vertical_derivative(input: &[f32], w: usize, h: usize, out: &mut Vec<f32>) {
    out.resize(w * h, f32::NAN);
    if h < 3 || input.len() != w * h {
        out.fill(f32::NAN);
        return;
    }
    out[..w].fill(f32::NAN);
    out[(h - 1) * w..].fill(f32::NAN);
    for v in 1..h - 1 {
        let (up, down) = (&input[(v - 1) * w..v * w], &input[(v + 1) * w..(v + 2) * w]);
        for ((o, a), b) in out[v * w..(v + 1) * w].iter_mut().zip(up).zip(down) {
            *o = (b - a) * 0.5;
        }
    }
}

/// The 5-tap binomial kernel (a Gaussian of sigma about 1 px).
pub const SMOOTH5: [f32; 5] = [0.0625, 0.25, 0.375, 0.25, 0.0625];

/// Per-pixel scratch of [`canny`], kept by the caller so frames reuse it.
pub struct Buffers<'a> {
    /// Squared gradient magnitude.
    pub magnitude: &'a mut Vec<f32>,
    /// Hysteresis stack.
    pub stack: &'a mut Vec<u32>,
}

/// Canny edges of `image` (NaN = no data, never an edge) into `edges`
/// (1 = edge), and the indices of the edge pixels into `found`. Gradient
/// magnitudes are Sobel / 8, in image units per pixel; `low` and `high` are
/// the hysteresis thresholds in those units.
#[inline(always)]
pub fn canny(
    image: &[f32],
    w: usize,
    h: usize,
    (low, high): (f32, f32),
    buffers: Buffers,
    edges: &mut Vec<u8>,
    found: &mut Vec<u32>,
) {
    let Buffers { magnitude, stack } = buffers;
    magnitude.resize(w * h, 0.0);
    edges.clear();
    edges.resize(w * h, 0);
    found.clear();
    stack.clear();
    if w < 3 || h < 3 {
        magnitude.fill(0.0);
        return;
    }
    magnitude[..w].fill(0.0);
    magnitude[(h - 1) * w..].fill(0.0);
    for v in 1..h - 1 {
        let n = w - 2;
        let (up, mid, down) =
            (&image[(v - 1) * w..v * w], &image[v * w..(v + 1) * w], &image[(v + 1) * w..(v + 2) * w]);
        // Nine shifted views of length n, so that the loop has no bounds checks.
        let [u0, u1, u2] = [&up[..n], &up[1..n + 1], &up[2..n + 2]];
        let [m0, m2] = [&mid[..n], &mid[2..n + 2]];
        let [d0, d1, d2] = [&down[..n], &down[1..n + 1], &down[2..n + 2]];
        let row = &mut magnitude[v * w..(v + 1) * w];
        row[0] = 0.0;
        row[w - 1] = 0.0;
        for (i, m) in row[1..n + 1].iter_mut().enumerate() {
            let gx = (u2[i] + 2.0 * m2[i] + d2[i] - u0[i] - 2.0 * m0[i] - d0[i]) * 0.125;
            let gy = (d0[i] + 2.0 * d1[i] + d2[i] - u0[i] - 2.0 * u1[i] - u2[i]) * 0.125;
            let g2 = gx * gx + gy * gy;
            // NaN (no data) becomes 0: never an edge.
            *m = if g2 >= 0.0 { g2 } else { 0.0 };
        }
    }
    let (low2, high2) = (low * low, high * high);
    // Magnitudes are never negative, so their bit patterns order like the
    // floats and a block's maximum is a vectorised integer reduction.
    let low_bits = low2.to_bits();
    const TAN_22_5: f32 = 0.414_213_57;
    const TAN_67_5: f32 = 2.414_213_6;
    const BLOCK: usize = 16;
    for v in 1..h - 1 {
        let row = &magnitude[v * w..(v + 1) * w];
        for (b, block) in row.chunks(BLOCK).enumerate() {
            if block.iter().fold(0u32, |a, m| a.max(m.to_bits())) < low_bits {
                continue;
            }
            for (j, &m) in block.iter().enumerate() {
                let u = b * BLOCK + j;
                if m < low2 || u == 0 || u == w - 1 {
                    continue;
                }
                let k = v * w + u;
                let (gx, gy) = sobel(&image[(v - 1) * w..], &image[v * w..], &image[(v + 1) * w..], u);
                let (ax, ay) = (gx.abs(), gy.abs());
                let (a, b) = if ay <= TAN_22_5 * ax {
                    (k - 1, k + 1)
                } else if ay >= TAN_67_5 * ax {
                    (k - w, k + w)
                } else if (gx > 0.0) == (gy > 0.0) {
                    (k - w - 1, k + w + 1)
                } else {
                    (k - w + 1, k + w - 1)
                };
                if m >= magnitude[a] && m > magnitude[b] {
                    edges[k] = if m >= high2 { 2 } else { 1 };
                    if m >= high2 {
                        stack.push(k as u32);
                    }
                }
            }
        }
    }
    // Hysteresis: weak edges survive when connected to strong ones. Every
    // surviving pixel passes through the stack exactly once.
    while let Some(k) = stack.pop() {
        found.push(k);
        let k = k as usize;
        let (u, v) = (k % w, k / w);
        for vv in v.saturating_sub(1)..=(v + 1).min(h - 1) {
            for uu in u.saturating_sub(1)..=(u + 1).min(w - 1) {
                let n = vv * w + uu;
                if edges[n] == 1 {
                    edges[n] = 2;
                    stack.push(n as u32);
                }
            }
        }
    }
    for &k in found.iter() {
        edges[k as usize] = 3;
    }
    for e in edges.iter_mut() {
        *e = u8::from(*e == 3);
    }
}

/// The gradient direction at each of `pixels` (indices into the w-wide
/// `image`, none on its border), as whole degrees in `0..180`: the normal
/// angle of the edge through the pixel, as the Hough transform measures it.
pub fn normal_angles(image: &[f32], w: usize, pixels: &[u32], out: &mut Vec<u8>) {
    out.clear();
    out.extend(pixels.iter().map(|&k| {
        let (u, v) = (k as usize % w, k as usize / w);
        let (gx, gy) = sobel(&image[(v - 1) * w..], &image[v * w..], &image[(v + 1) * w..], u);
        (gy.atan2(gx).to_degrees().rem_euclid(180.0).round() as u32 % 180) as u8
    }));
}

/// Sobel gradient / 8 at column `u` of the row `mid`, with the rows above and below.
#[inline(always)]
fn sobel(up: &[f32], mid: &[f32], down: &[f32], u: usize) -> (f32, f32) {
    let gx = (up[u + 1] + 2.0 * mid[u + 1] + down[u + 1] - up[u - 1] - 2.0 * mid[u - 1] - down[u - 1]) * 0.125;
    let gy = (down[u - 1] + 2.0 * down[u] + down[u + 1] - up[u - 1] - 2.0 * up[u] - up[u + 1]) * 0.125;
    (gx, gy)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(image: &[f32], w: usize, h: usize, low: f32, high: f32) -> Vec<u8> {
        let (mut m, mut s, mut e, mut f) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        canny(image, w, h, (low, high), Buffers { magnitude: &mut m, stack: &mut s }, &mut e, &mut f);
        assert_eq!(f.len(), e.iter().filter(|&&x| x == 1).count());
        e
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
        let mut image: Vec<f32> = (0..w * h).map(|k| (k % w) as f32 * 0.1).collect();
        image[10 * w + 10] = f32::NAN;
        for v in 20..28 {
            for u in 20..28 {
                image[v * w + u] = f32::NAN;
            }
        }
        let (mut scratch, mut out) = (HoleScratch::default(), Vec::new());
        smooth_with_holes(&image, w, h, &mut scratch, &mut out);
        // A linear ramp is kept exactly away from holes; the single hole is filled within the ramp's slope.
        for u in 3..15 {
            assert!((out[5 * w + u] - u as f32 * 0.1).abs() < 1e-5, "at {u}: {}", out[5 * w + u]);
            assert!((out[10 * w + u] - u as f32 * 0.1).abs() < 0.06, "at {u}: {}", out[10 * w + u]);
        }
        assert!(out[24 * w + 24].is_nan(), "the middle of a large hole stays a hole");
        assert!(out[w + 10].is_nan(), "the border is NaN");
    }
}
