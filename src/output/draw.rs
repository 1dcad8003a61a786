//! Pictures for people: floor plans with trajectories, colourised depth.

use std::path::Path;

use image::{Rgb, RgbImage};
use stairway_plugin::DepthImage;

use stairway_sim::building::{Solid, SolidKind, StairTruth};

/// A top view of one floor at a fixed scale.
pub struct FloorPlan {
    image: RgbImage,
    extent: [f64; 4],
    px_per_m: f64,
}

impl FloorPlan {
    /// A blank plan of `extent` (`[x_min, y_min, x_max, y_max]` \[m\]).
    pub fn new(extent: [f64; 4], px_per_m: f64) -> Self {
        let margin = 0.5;
        let extent = [extent[0] - margin, extent[1] - margin, extent[2] + margin, extent[3] + margin];
        let w = (((extent[2] - extent[0]) * px_per_m).ceil() as u32).clamp(16, 4000);
        let h = (((extent[3] - extent[1]) * px_per_m).ceil() as u32).clamp(16, 4000);
        Self { image: RgbImage::from_pixel(w, h, Rgb([250, 250, 250])), extent, px_per_m }
    }

    fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        ((x - self.extent[0]) * self.px_per_m, (self.extent[3] - y) * self.px_per_m)
    }

    /// Draws the boxes of floor `floor` (and the stairs leaving it).
    pub fn draw_solids(&mut self, solids: &[Solid], floor: usize) {
        let mut ordered: Vec<&Solid> = solids.iter().filter(|s| s.floor == floor).collect();
        ordered.sort_by_key(|s| matches!(s.kind, SolidKind::Wall));
        for s in ordered {
            let color = match s.kind {
                SolidKind::Floor | SolidKind::Ceiling => continue,
                SolidKind::Wall => Rgb([60, 60, 60]),
                SolidKind::Door => Rgb([150, 100, 50]),
                SolidKind::Obstacle => Rgb([120, 140, 170]),
                SolidKind::Stair(_) => Rgb([240, 170, 60]),
                SolidKind::Railing => Rgb([110, 110, 110]),
                SolidKind::Ramp => Rgb([120, 190, 120]),
            };
            let c = s.corners();
            let polygon = [c[0], c[1], c[3], c[2]].map(|p| self.to_px(p.x, p.y));
            self.fill(&polygon, color);
        }
    }

    /// Draws the nosing edges of stairways.
    pub fn draw_stairs(&mut self, truth: &[StairTruth]) {
        for t in truth {
            for e in &t.edges_m {
                self.line([e[0][0], e[0][1]], [e[1][0], e[1][1]], Rgb([140, 60, 0]));
            }
        }
    }

    /// Draws a polyline of map positions.
    pub fn draw_path(&mut self, points: &[[f64; 2]], color: Rgb<u8>) {
        for pair in points.windows(2) {
            self.line(pair[0], pair[1], color);
        }
        if let Some(p) = points.first() {
            self.dot(*p, Rgb([0, 160, 0]));
        }
    }

    /// A filled disc at a map position.
    pub fn dot(&mut self, p: [f64; 2], color: Rgb<u8>) {
        let (cx, cy) = self.to_px(p[0], p[1]);
        for dy in -4..=4 {
            for dx in -4..=4 {
                if dx * dx + dy * dy <= 16 {
                    self.put(cx + f64::from(dx), cy + f64::from(dy), color);
                }
            }
        }
    }

    fn put(&mut self, x: f64, y: f64, color: Rgb<u8>) {
        if x >= 0.0 && y >= 0.0 && (x as u32) < self.image.width() && (y as u32) < self.image.height() {
            self.image.put_pixel(x as u32, y as u32, color);
        }
    }

    fn line(&mut self, a: [f64; 2], b: [f64; 2], color: Rgb<u8>) {
        let (p, q) = (self.to_px(a[0], a[1]), self.to_px(b[0], b[1]));
        draw_segment(&mut self.image, [p.0 as f32, p.1 as f32], [q.0 as f32, q.1 as f32], color);
    }

    fn fill(&mut self, polygon: &[(f64, f64); 4], color: Rgb<u8>) {
        let (x0, x1) = polygon.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
        let (y0, y1) = polygon.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let (w, h) = (f64::from(self.image.width()), f64::from(self.image.height()));
        let inside = |x: f64, y: f64| {
            let mut sign = 0.0f64;
            for k in 0..4 {
                let (p, q) = (polygon[k], polygon[(k + 1) % 4]);
                let cross = (q.0 - p.0) * (y - p.1) - (q.1 - p.1) * (x - p.0);
                if cross.abs() > 1e-9 {
                    if sign != 0.0 && cross.signum() != sign {
                        return false;
                    }
                    sign = cross.signum();
                }
            }
            true
        };
        for y in y0.max(0.0).floor() as u32..y1.min(h - 1.0).max(0.0).ceil() as u32 {
            for x in x0.max(0.0).floor() as u32..x1.min(w - 1.0).max(0.0).ceil() as u32 {
                if inside(f64::from(x) + 0.5, f64::from(y) + 0.5) {
                    self.image.put_pixel(x, y, color);
                }
            }
        }
    }

    /// Writes the plan as PNG.
    pub fn save(&self, path: &Path) -> image::ImageResult<()> {
        self.image.save(path)
    }
}

/// A depth image in false colour (near red, far blue, no reading black).
pub fn colourise_depth(depth: &DepthImage, max_m: f32) -> RgbImage {
    RgbImage::from_fn(depth.width(), depth.height(), |u, v| match depth.get(u, v) {
        None => Rgb([0, 0, 0]),
        Some(z) => {
            let t = (z / max_m).clamp(0.0, 1.0);
            let channel = |centre: f32| (255.0 * (1.0 - (3.0 * (t - centre)).abs()).clamp(0.0, 1.0)) as u8;
            Rgb([channel(0.0).max(channel(0.25)), channel(0.5), channel(1.0).max(channel(0.75))])
        }
    })
}

/// The stages of Algorithm 1 on one frame, like the paper's Fig. 2, as one
/// picture of six panels: depth, Canny edges, edges without boundary edges,
/// the Hough segments, the kept lines, and their bounding box over the depth.
/// `stages` must come from a detector with `keep_stages(true)`.
pub fn detector_stages(
    depth: &DepthImage,
    stages: &stairway_plugin::detect::Stages,
    bbox: Option<[f32; 4]>,
) -> RgbImage {
    let (w, h) = (depth.width(), depth.height());
    let mut out = RgbImage::new(3 * w, 2 * h);
    let colour_depth = colourise_depth(depth, 5.0);
    let mask = |m: &[u8], k: usize| m.get(k).is_some_and(|&e| e != 0);
    for v in 0..h {
        for u in 0..w {
            let k = (v * w + u) as usize;
            let d = *colour_depth.get_pixel(u, v);
            let dim = Rgb(d.0.map(|c| c / 3));
            out.put_pixel(u, v, d);
            let on = |m: &[u8]| if mask(m, k) { Rgb([255, 255, 255]) } else { Rgb([0, 0, 0]) };
            out.put_pixel(w + u, v, on(&stages.edges));
            out.put_pixel(2 * w + u, v, on(&stages.edges_inner));
            out.put_pixel(u, h + v, if mask(&stages.edges_inner, k) { Rgb([90, 90, 90]) } else { Rgb([0, 0, 0]) });
            out.put_pixel(w + u, h + v, Rgb([0, 0, 0]));
            out.put_pixel(2 * w + u, h + v, dim);
        }
    }
    let palette = [[230, 60, 60], [60, 200, 90], [70, 120, 240], [240, 200, 40], [200, 80, 220], [60, 210, 220]];
    for (i, s) in stages.candidates.iter().enumerate() {
        draw_segment(&mut out, [s.a[0], s.a[1] + h as f32], [s.b[0], s.b[1] + h as f32], Rgb(palette[i % 6]));
    }
    for s in &stages.kept {
        let shift = |p: [f32; 2], dx: u32| [p[0] + dx as f32, p[1] + h as f32];
        draw_segment(&mut out, shift(s.a, w), shift(s.b, w), Rgb([60, 220, 90]));
        draw_segment(&mut out, shift(s.a, 2 * w), shift(s.b, 2 * w), Rgb([60, 220, 90]));
    }
    if let Some([u0, v0, u1, v1]) = bbox {
        let (x0, x1, y0, y1) = (u0 + 2.0 * w as f32, u1 + 2.0 * w as f32, v0 + h as f32, v1 + h as f32);
        for (a, b) in [([x0, y0], [x1, y0]), ([x1, y0], [x1, y1]), ([x1, y1], [x0, y1]), ([x0, y1], [x0, y0])] {
            draw_segment(&mut out, a, b, Rgb([255, 255, 255]));
        }
    }
    out
}

/// A one-pixel line between two image points (clipped to the image).
fn draw_segment(image: &mut RgbImage, a: [f32; 2], b: [f32; 2], colour: Rgb<u8>) {
    let n = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil().max(1.0) as usize;
    for k in 0..=n {
        let t = k as f32 / n as f32;
        let (x, y) = ((a[0] + t * (b[0] - a[0])).round(), (a[1] + t * (b[1] - a[1])).round());
        if x >= 0.0 && y >= 0.0 && (x as u32) < image.width() && (y as u32) < image.height() {
            image.put_pixel(x as u32, y as u32, colour);
        }
    }
}

/// A line `half_width` pixels either side of the segment between two image points.
pub fn draw_thick_segment(image: &mut RgbImage, a: [f32; 2], b: [f32; 2], colour: Rgb<u8>, half_width: i32) {
    for dx in -half_width..=half_width {
        for dy in -half_width..=half_width {
            let (ox, oy) = (dx as f32, dy as f32);
            draw_segment(image, [a[0] + ox, a[1] + oy], [b[0] + ox, b[1] + oy], colour);
        }
    }
}

/// A filled disc of `radius` pixels (clipped to the image).
pub fn draw_disc(image: &mut RgbImage, centre: [f32; 2], radius: f32, colour: Rgb<u8>) {
    let r = radius.ceil() as i32;
    for dy in -r..=r {
        for dx in -r..=r {
            let (x, y) = (centre[0].round() as i32 + dx, centre[1].round() as i32 + dy);
            let inside = (dx * dx + dy * dy) as f32 <= radius * radius;
            if inside && x >= 0 && y >= 0 && (x as u32) < image.width() && (y as u32) < image.height() {
                image.put_pixel(x as u32, y as u32, colour);
            }
        }
    }
}

/// A chart of curves over `[0, x_max] x [0, y_max]`, with a light grid line every `x_step` and
/// every tenth of `y_max`: for people, without labels (the numbers are in the report).
pub fn curves(series: &[(Vec<[f64; 2]>, Rgb<u8>)], x_max: f64, x_step: f64, y_max: f64) -> RgbImage {
    const W: u32 = 720;
    const H: u32 = 360;
    const M: f32 = 12.0;
    let mut image = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
    let (x_max, y_max) = (x_max.max(1e-9), y_max.max(1e-9));
    let to_px = |p: [f64; 2]| {
        let x = M + (p[0] / x_max) as f32 * (W as f32 - 2.0 * M);
        let y = H as f32 - M - (p[1] / y_max) as f32 * (H as f32 - 2.0 * M);
        [x, y]
    };
    let grid = Rgb([225, 225, 225]);
    for k in 0..=10 {
        let y = y_max * f64::from(k) / 10.0;
        draw_segment(&mut image, to_px([0.0, y]), to_px([x_max, y]), grid);
    }
    let mut x = 0.0;
    while x_step > 0.0 && x <= x_max {
        draw_segment(&mut image, to_px([x, 0.0]), to_px([x, y_max]), grid);
        x += x_step;
    }
    let axis = Rgb([60, 60, 60]);
    draw_segment(&mut image, to_px([0.0, 0.0]), to_px([x_max, 0.0]), axis);
    draw_segment(&mut image, to_px([0.0, 0.0]), to_px([0.0, y_max]), axis);
    for (points, colour) in series {
        for pair in points.windows(2) {
            draw_thick_segment(&mut image, to_px(pair[0]), to_px(pair[1]), *colour, 1);
        }
    }
    image
}
