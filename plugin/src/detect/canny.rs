//! Alg. 1 line 2: Canny edge detection (Gaussian smoothing, Sobel gradient,
//! non-maximum suppression, hysteresis), on a float image.

/// Gaussian-smoothes `input` (w x h, NaN = no data) with a 5-tap kernel
/// (sigma about 1 px) into `out`; a pixel with no data near it stays NaN.
pub fn smooth(input: &[f32], w: usize, h: usize, tmp: &mut Vec<f32>, out: &mut Vec<f32>) {
    const K: [f32; 5] = [0.0625, 0.25, 0.375, 0.25, 0.0625];
    tmp.clear();
    tmp.resize(w * h, f32::NAN);
    out.clear();
    out.resize(w * h, f32::NAN);
    for v in 0..h {
        for u in 2..w.saturating_sub(2) {
            let k = v * w + u;
            tmp[k] = K.iter().enumerate().map(|(i, c)| c * input[k + i - 2]).sum();
        }
    }
    for v in 2..h.saturating_sub(2) {
        for u in 0..w {
            let k = v * w + u;
            out[k] = K.iter().enumerate().map(|(i, c)| c * tmp[k + (i * w) - 2 * w]).sum();
        }
    }
}

/// Per-pixel scratch of [`canny`], kept by the caller so frames reuse it.
pub struct Buffers<'a> {
    /// Gradient magnitude.
    pub magnitude: &'a mut Vec<f32>,
    /// Quantised gradient direction.
    pub direction: &'a mut Vec<u8>,
}

/// Canny edges of `image` (NaN = no data, never an edge) into `edges`
/// (1 = edge). Gradient magnitudes are Sobel / 8, in image units per pixel;
/// `low` and `high` are the hysteresis thresholds in those units.
pub fn canny(image: &[f32], w: usize, h: usize, low: f32, high: f32, buffers: Buffers, edges: &mut Vec<u8>) {
    let Buffers { magnitude, direction } = buffers;
    magnitude.clear();
    magnitude.resize(w * h, 0.0);
    edges.clear();
    edges.resize(w * h, 0);
    direction.clear();
    direction.resize(w * h, 0);
    for v in 1..h.saturating_sub(1) {
        for u in 1..w.saturating_sub(1) {
            let k = v * w + u;
            let p = |dv: isize, du: isize| image[(k as isize + dv * w as isize + du) as usize];
            let gx = (p(-1, 1) + 2.0 * p(0, 1) + p(1, 1) - p(-1, -1) - 2.0 * p(0, -1) - p(1, -1)) / 8.0;
            let gy = (p(1, -1) + 2.0 * p(1, 0) + p(1, 1) - p(-1, -1) - 2.0 * p(-1, 0) - p(-1, 1)) / 8.0;
            let m = gx.hypot(gy);
            if !m.is_finite() {
                continue;
            }
            magnitude[k] = m;
            // Quantised gradient direction: 0 horizontal, 1 diagonal /, 2 vertical, 3 diagonal \.
            let angle = gy.atan2(gx).to_degrees().rem_euclid(180.0);
            direction[k] = match angle {
                a if !(22.5..157.5).contains(&a) => 0,
                a if a < 67.5 => 1,
                a if a < 112.5 => 2,
                _ => 3,
            };
        }
    }
    let mut stack = Vec::new();
    for v in 1..h.saturating_sub(1) {
        for u in 1..w.saturating_sub(1) {
            let k = v * w + u;
            let m = magnitude[k];
            if m < low {
                continue;
            }
            let (a, b) = match direction[k] {
                0 => (k - 1, k + 1),
                1 => (k - w - 1, k + w + 1),
                2 => (k - w, k + w),
                _ => (k - w + 1, k + w - 1),
            };
            if m >= magnitude[a] && m > magnitude[b] {
                edges[k] = if m >= high { 2 } else { 1 };
                if m >= high {
                    stack.push(k);
                }
            }
        }
    }
    // Hysteresis: weak edges survive when connected to strong ones.
    while let Some(k) = stack.pop() {
        let (u, v) = (k % w, k / w);
        for dv in -1isize..=1 {
            for du in -1isize..=1 {
                let (uu, vv) = (u as isize + du, v as isize + dv);
                if uu < 0 || vv < 0 || uu >= w as isize || vv >= h as isize {
                    continue;
                }
                let n = vv as usize * w + uu as usize;
                if edges[n] == 1 {
                    edges[n] = 2;
                    stack.push(n);
                }
            }
        }
    }
    for e in edges.iter_mut() {
        *e = u8::from(*e == 2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_gives_one_line_of_edges() {
        let (w, h) = (40, 30);
        let image: Vec<f32> = (0..w * h).map(|k| if k / w < 15 { 0.0 } else { 1.0 }).collect();
        let (mut m, mut d, mut e) = (Vec::new(), Vec::new(), Vec::new());
        canny(&image, w, h, 0.1, 0.2, Buffers { magnitude: &mut m, direction: &mut d }, &mut e);
        for u in 2..w - 2 {
            let rows: Vec<usize> = (0..h).filter(|&v| e[v * w + u] == 1).collect();
            assert!(rows == vec![15] || rows == vec![14], "column {u}: edges at rows {rows:?}");
        }
    }
}
