//! Alg. 1 line 2: Canny edge detection (Gaussian smoothing, Sobel gradient,
//! non-maximum suppression, hysteresis), on a float image.
//!
//! Written for speed: every per-pixel pass is a straight loop over rows that
//! the compiler vectorises, no-data travels as NaN (which fails every
//! comparison, so it is never an edge), magnitudes stay squared, and the
//! gradient direction is computed only at the few pixels above the low
//! threshold, by comparing `|gy|` with `tan(22.5 deg) |gx|` instead of calling
//! `atan2`.

/// Separable filters: `out = Kv * (Kh * input)`, both kernels centred, on a
/// w x h image. Pixels whose window leaves the image are NaN.
pub fn separable<const H: usize, const V: usize>(
    input: &[f32],
    w: usize,
    h: usize,
    kh: &[f32; H],
    kv: &[f32; V],
    tmp: &mut Vec<f32>,
    out: &mut Vec<f32>,
) {
    let (rh, rv) = (H / 2, V / 2);
    tmp.resize(w * h, f32::NAN);
    out.resize(w * h, f32::NAN);
    if w <= 2 * rh || h <= 2 * rv || input.len() != w * h {
        tmp.fill(f32::NAN);
        out.fill(f32::NAN);
        return;
    }
    let n = w - 2 * rh;
    for (src, dst) in input.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        dst[..rh].fill(f32::NAN);
        dst[w - rh..].fill(f32::NAN);
        let taps: [&[f32]; H] = std::array::from_fn(|t| &src[t..t + n]);
        for (i, d) in dst[rh..w - rh].iter_mut().enumerate() {
            let mut acc = 0.0;
            for t in 0..H {
                acc += kh[t] * taps[t][i];
            }
            *d = acc;
        }
    }
    out[..rv * w].fill(f32::NAN);
    out[(h - rv) * w..].fill(f32::NAN);
    for v in rv..h - rv {
        let rows: [&[f32]; V] = std::array::from_fn(|t| &tmp[(v + t - rv) * w..(v + t - rv + 1) * w]);
        for (i, d) in out[v * w..(v + 1) * w].iter_mut().enumerate() {
            let mut acc = 0.0;
            for t in 0..V {
                acc += kv[t] * rows[t][i];
            }
            *d = acc;
        }
    }
}

/// The 5-tap binomial kernel (a Gaussian of sigma about 1 px).
pub const SMOOTH5: [f32; 5] = [0.0625, 0.25, 0.375, 0.25, 0.0625];

/// [`SMOOTH5`] followed by the central difference `(f[k+1] - f[k-1]) / 2`, as one 7-tap kernel.
pub fn smooth_then_derivative() -> [f32; 7] {
    let mut k = [0.0; 7];
    for (i, &c) in SMOOTH5.iter().enumerate() {
        k[i] -= 0.5 * c; // f[k-1] term: tap i - 2 - 1
        k[i + 2] += 0.5 * c; // f[k+1] term: tap i - 2 + 1
    }
    k
}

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
    fn the_fused_kernel_equals_smoothing_then_differencing() {
        let (w, h) = (20, 20);
        let image: Vec<f32> =
            (0..w * h).map(|k| ((k % w) as f32 * 0.3).sin() + (k / w) as f32 * (k / w) as f32 * 0.01).collect();
        let (mut t, mut a, mut b) = (Vec::new(), Vec::new(), Vec::new());
        separable(&image, w, h, &SMOOTH5, &SMOOTH5, &mut t, &mut a);
        separable(&image, w, h, &SMOOTH5, &smooth_then_derivative(), &mut t, &mut b);
        for v in 3..h - 3 {
            for u in 2..w - 2 {
                let k = v * w + u;
                assert!((b[k] - (a[k + w] - a[k - w]) / 2.0).abs() < 1e-5, "at {u},{v}");
            }
        }
    }
}
