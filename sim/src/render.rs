//! The depth renderer: exact ray casting of oriented boxes, organised so
//! that each pixel only meets the faces that cover it.
//!
//! A pixel's depth is the ray-plane intersection of the nearest face its ray
//! crosses. Rather than testing every face against every ray, each visible
//! face (after view-frustum culling of its box and back-face culling) is
//! clipped to the near plane, projected, and scan-converted: its pixels are
//! exactly those whose rays cross it. Along a row, the inverse depth of a
//! plane is linear in the column, so each pixel costs one multiply-add and a
//! comparison. The cost is pixels times depth complexity plus boxes, not
//! pixels times boxes.

use nalgebra::{Isometry3, Point3, Vector3};
use stairway_plugin::PinholeCamera;

use crate::building::Solid;

/// No face at this pixel.
pub const NO_FACE: u32 = u32::MAX;
const NEAR_M: f64 = 0.02;

/// One face of a box, in the map frame.
#[derive(Clone, Debug)]
struct Face {
    corners: [Point3<f64>; 4],
    normal: Vector3<f64>,
}

/// Ideal (noise-free) render of one frame.
#[derive(Clone, Debug, Default)]
pub struct IdealFrame {
    /// Image width \[px\].
    pub width: u32,
    /// Image height \[px\].
    pub height: u32,
    /// Depth per pixel \[m\]; 0 where no surface is hit.
    pub depth_m: Vec<f32>,
    /// Index into `normals_in_camera` per pixel, or [`NO_FACE`].
    pub face: Vec<u32>,
    /// Unit normals of the faces drawn this frame, in the camera frame.
    pub normals_in_camera: Vec<Vector3<f32>>,
    inverse_depth: Vec<f32>,
}

/// Renders depth images of a fixed set of boxes.
#[derive(Clone, Debug)]
pub struct Renderer {
    faces: Vec<Face>,
    /// Per box: centre, bounding radius and its faces' range in `faces`.
    boxes: Vec<(Point3<f64>, f64, std::ops::Range<usize>)>,
}

impl Renderer {
    /// Prepares the faces of `solids`.
    pub fn new(solids: &[Solid]) -> Self {
        let mut faces = Vec::with_capacity(solids.len() * 6);
        let mut boxes = Vec::with_capacity(solids.len());
        for solid in solids {
            let start = faces.len();
            for axis in 0..3 {
                for sign in [-1.0, 1.0] {
                    faces.push(box_face(solid, axis, sign));
                }
            }
            boxes.push((solid.center, solid.bounding_radius(), start..faces.len()));
        }
        Self { faces, boxes }
    }

    /// Number of boxes.
    pub fn box_count(&self) -> usize {
        self.boxes.len()
    }

    /// Renders the ideal depth seen by `camera` at `map_from_camera` into `out`,
    /// reusing its buffers.
    pub fn render(&self, camera: &PinholeCamera, map_from_camera: &Isometry3<f64>, out: &mut IdealFrame) {
        let n = camera.width as usize * camera.height as usize;
        out.width = camera.width;
        out.height = camera.height;
        out.inverse_depth.clear();
        out.inverse_depth.resize(n, 0.0);
        out.face.clear();
        out.face.resize(n, NO_FACE);
        out.normals_in_camera.clear();
        let camera_from_map = map_from_camera.inverse();
        let frustum = Frustum::new(camera);
        for (center, radius, range) in &self.boxes {
            if !frustum.may_see(&(camera_from_map * center), *radius) {
                continue;
            }
            for face in &self.faces[range.clone()] {
                self.draw_face(face, camera, &camera_from_map, out);
            }
        }
        out.depth_m.clear();
        out.depth_m.extend(out.inverse_depth.iter().map(|&inv| if inv > 0.0 { 1.0 / inv } else { 0.0 }));
    }

    fn draw_face(&self, face: &Face, camera: &PinholeCamera, camera_from_map: &Isometry3<f64>, out: &mut IdealFrame) {
        let normal = camera_from_map.rotation * face.normal;
        let corners = face.corners.map(|c| camera_from_map * c);
        let offset = normal.dot(&corners[0].coords);
        if offset >= -1e-9 {
            return; // seen from behind or edge-on
        }
        let Some(polygon) = clip_near(&corners) else {
            return;
        };
        let pixels: Vec<(f64, f64)> = polygon.iter().filter_map(|p| camera.project(p)).collect();
        let id = out.normals_in_camera.len() as u32;
        out.normals_in_camera.push(normal.cast::<f32>());
        // Inverse depth of the plane n.X = offset along the ray of pixel (u, v).
        let a = normal.x / (camera.fx * offset);
        let b = normal.y / (camera.fy * offset);
        let c = (normal.z - normal.x * camera.cx / camera.fx - normal.y * camera.cy / camera.fy) / offset;
        scan_convex(&pixels, camera.width, camera.height, |row, u0, u1| {
            let base = b * row as f64 + c;
            let start = row * camera.width as usize;
            for u in u0..=u1 {
                let inv = (a * u as f64 + base) as f32;
                let k = start + u;
                if inv > out.inverse_depth[k] {
                    out.inverse_depth[k] = inv;
                    out.face[k] = id;
                }
            }
        });
    }

    /// Distance along a unit ray from `origin` to the first box it hits, by a
    /// plain slab test against every box (for checks, not for images).
    pub fn cast_ray(solids: &[Solid], origin: &Point3<f64>, direction: &Vector3<f64>) -> Option<f64> {
        solids.iter().filter_map(|s| ray_box(s, origin, direction)).min_by(f64::total_cmp)
    }
}

fn box_face(solid: &Solid, axis: usize, sign: f64) -> Face {
    let r = solid.map_from_box.matrix();
    let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
    let normal: Vector3<f64> = r.column(axis) * sign;
    let center = solid.center + normal * solid.half_m[axis];
    let ei: Vector3<f64> = r.column(i) * solid.half_m[i];
    let ej: Vector3<f64> = r.column(j) * solid.half_m[j];
    Face { corners: [center - ei - ej, center + ei - ej, center + ei + ej, center - ei + ej], normal }
}

fn ray_box(solid: &Solid, origin: &Point3<f64>, direction: &Vector3<f64>) -> Option<f64> {
    let to_box = solid.map_from_box.inverse();
    let o = to_box * (origin - solid.center);
    let d = to_box * direction;
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-12 {
            if o[k].abs() > solid.half_m[k] {
                return None;
            }
            continue;
        }
        let (a, b) = ((-solid.half_m[k] - o[k]) / d[k], (solid.half_m[k] - o[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}

/// Sutherland-Hodgman clip of a camera-frame quad to `z >= NEAR_M`.
fn clip_near(corners: &[Point3<f64>; 4]) -> Option<Vec<Point3<f64>>> {
    if corners.iter().all(|c| c.z >= NEAR_M) {
        return Some(corners.to_vec());
    }
    let mut out = Vec::with_capacity(6);
    for k in 0..4 {
        let (p, q) = (corners[k], corners[(k + 1) % 4]);
        if p.z >= NEAR_M {
            out.push(p);
        }
        if (p.z >= NEAR_M) != (q.z >= NEAR_M) {
            let t = (NEAR_M - p.z) / (q.z - p.z);
            out.push(p + (q - p) * t);
        }
    }
    (out.len() >= 3).then_some(out)
}

/// Calls `span(row, first, last)` for each image row that the convex polygon
/// covers, with the inclusive range of pixel columns whose centres it holds.
fn scan_convex(polygon: &[(f64, f64)], width: u32, height: u32, mut span: impl FnMut(usize, usize, usize)) {
    const EPS: f64 = 1e-7;
    let (mut y_min, mut y_max) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(_, y) in polygon {
        y_min = y_min.min(y);
        y_max = y_max.max(y);
    }
    let first = (y_min - EPS).ceil().max(0.0);
    let last = (y_max + EPS).floor().min(f64::from(height) - 1.0);
    if first.is_nan() || last.is_nan() || first > last {
        return;
    }
    for row in first as usize..=last as usize {
        let y = row as f64;
        let (mut x_min, mut x_max) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..polygon.len() {
            let (p, q) = (polygon[k], polygon[(k + 1) % polygon.len()]);
            let (lo, hi) = if p.1 <= q.1 { (p, q) } else { (q, p) };
            if y < lo.1 - EPS || y > hi.1 + EPS {
                continue;
            }
            if hi.1 - lo.1 < 1e-12 {
                x_min = x_min.min(lo.0.min(hi.0));
                x_max = x_max.max(lo.0.max(hi.0));
                continue;
            }
            let x = lo.0 + (y - lo.1) * (hi.0 - lo.0) / (hi.1 - lo.1);
            x_min = x_min.min(x);
            x_max = x_max.max(x);
        }
        let u0 = (x_min - EPS).ceil().max(0.0);
        let u1 = (x_max + EPS).floor().min(f64::from(width) - 1.0);
        if u0 <= u1 {
            span(row, u0 as usize, u1 as usize);
        }
    }
}

/// The four side planes of the view frustum, as inward normals through the
/// camera centre.
struct Frustum {
    normals: [Vector3<f64>; 4],
}

impl Frustum {
    fn new(camera: &PinholeCamera) -> Self {
        let (w, h) = (f64::from(camera.width), f64::from(camera.height));
        let n = |v: Vector3<f64>| v.normalize();
        Self {
            normals: [
                n(Vector3::new(camera.fx, 0.0, camera.cx + 0.5)),
                n(Vector3::new(-camera.fx, 0.0, w - 0.5 - camera.cx)),
                n(Vector3::new(0.0, camera.fy, camera.cy + 0.5)),
                n(Vector3::new(0.0, -camera.fy, h - 0.5 - camera.cy)),
            ],
        }
    }

    fn may_see(&self, center_in_camera: &Point3<f64>, radius: f64) -> bool {
        center_in_camera.z + radius >= NEAR_M && self.normals.iter().all(|n| n.dot(&center_in_camera.coords) >= -radius)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_clip_keeps_a_quad_in_front() {
        let quad = [
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(1.0, 0.0, 1.0),
            Point3::new(1.0, 1.0, 1.0),
            Point3::new(0.0, 1.0, 1.0),
        ];
        assert_eq!(clip_near(&quad).unwrap().len(), 4);
    }

    #[test]
    fn near_clip_cuts_a_quad_across_the_plane() {
        let quad = [
            Point3::new(0.0, 0.0, -1.0),
            Point3::new(1.0, 0.0, -1.0),
            Point3::new(1.0, 0.0, 1.0),
            Point3::new(0.0, 0.0, 1.0),
        ];
        let clipped = clip_near(&quad).unwrap();
        assert!(clipped.iter().all(|p| p.z >= NEAR_M - 1e-12));
        assert_eq!(clipped.len(), 4);
    }

    #[test]
    fn scan_covers_a_square_exactly() {
        let square = [(1.5, 1.5), (4.5, 1.5), (4.5, 4.5), (1.5, 4.5)];
        let mut count = 0;
        scan_convex(&square, 10, 10, |_, a, b| count += b - a + 1);
        assert_eq!(count, 9);
    }
}
