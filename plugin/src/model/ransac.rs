//! Alg. 2 line 5: the plane of a stairway's edges by RANSAC, refit by least
//! squares on its inliers.
//!
//! Hypotheses are scored on a fixed random subset of at most
//! [`SCORE_SAMPLE`] points (the inlier fraction of a 100 000-point aggregate
//! is estimated as well from 2 000), then the best plane's inliers are taken
//! over all points. The random stream is seeded: one aggregate always gives
//! one plane.
//!
//! A hypothesis scores its inliers less [`ABOVE_WEIGHT`] times the points
//! more than the threshold above it (along its normal turned up). The edge
//! plane is the top of a flight's profile: the nosings are on it and everything else the
//! detector's lines sample at a flight (treads, the creases at their backs,
//! the feet of risers beyond a nosing's depth jump) lies under it. Counting
//! inliers alone, a plane through the creases, parallel to the right one
//! or tilted across it, can win when creases outnumber nosings; every such
//! plane has nosings above it.

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::detect::Plane;

/// What a point above a hypothesis costs it, in inliers. A plane through
/// the creases gains their points and loses the nosings' threefold, so it
/// loses unless the creases outnumber the nosings more than four to one.
pub const ABOVE_WEIGHT: i64 = 3;

/// Points a hypothesis is scored on.
pub const SCORE_SAMPLE: usize = 2000;

/// The plane with the best score (points within `threshold_m` less
/// [`ABOVE_WEIGHT`] times the points farther than that above it), after
/// `iterations` hypotheses, refit on its inliers; and which points are its
/// inliers.
pub fn fit_plane(points: &[Point3<f64>], threshold_m: f64, iterations: usize, seed: u64) -> Option<(Plane, Vec<bool>)> {
    if points.len() < 3 {
        return None;
    }
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let sample: Vec<usize> = if points.len() <= SCORE_SAMPLE {
        (0..points.len()).collect()
    } else {
        (0..SCORE_SAMPLE).map(|_| rng.random_range(0..points.len())).collect()
    };
    // The sample in three contiguous columns, so that scoring vectorises.
    let column = |k: usize| -> Vec<f64> { sample.iter().map(|&i| points[i][k]).collect() };
    let (xs, ys, zs) = (column(0), column(1), column(2));
    let mut best: Option<(i64, Vector3<f64>, Point3<f64>)> = None;
    for _ in 0..iterations {
        let [a, b, c] = [0; 3].map(|_| points[rng.random_range(0..points.len())]);
        let Some(normal) = (b - a).cross(&(c - a)).try_normalize(1e-9) else { continue };
        let normal = if normal.z < 0.0 { -normal } else { normal };
        let offset = normal.dot(&a.coords);
        let (mut inside, mut above) = (0i64, 0i64);
        for ((x, y), z) in xs.iter().zip(&ys).zip(&zs) {
            let distance = normal.x * x + normal.y * y + normal.z * z - offset;
            inside += i64::from(distance.abs() <= threshold_m);
            above += i64::from(distance > threshold_m);
        }
        let score = inside - ABOVE_WEIGHT * above;
        if best.as_ref().is_none_or(|(s, _, _)| score > *s) {
            best = Some((score, normal, a));
        }
    }
    let (_, normal, origin) = best?;
    let mut inliers: Vec<bool> = points.iter().map(|p| normal.dot(&(p - origin)).abs() <= threshold_m).collect();
    let mut plane = Plane::fit(&select(points, &inliers))?;
    // One more pass with the refined plane.
    inliers = points.iter().map(|p| plane.distance(p).abs() <= threshold_m).collect();
    plane = Plane::fit(&select(points, &inliers)).unwrap_or(plane);
    Some((plane, inliers))
}

fn select(points: &[Point3<f64>], keep: &[bool]) -> Vec<Point3<f64>> {
    points.iter().zip(keep).filter(|(_, &k)| k).map(|(p, _)| *p).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn recovers_a_known_plane_among_outliers() {
        let mut rng = Pcg64Mcg::seed_from_u64(11);
        let noise = Normal::new(0.0, 0.005).unwrap();
        let normal = Vector3::new(0.0, -37f64.to_radians().sin(), 37f64.to_radians().cos());
        let (u, v) = (Vector3::x(), normal.cross(&Vector3::x()));
        let mut points: Vec<Point3<f64>> = (0..5000)
            .map(|_| {
                let (s, t) = (rng.random_range(-0.5..0.5), rng.random_range(-1.0..1.0));
                Point3::from(u * s + v * t + normal * noise.sample(&mut rng) + Vector3::new(2.0, 1.0, 0.5))
            })
            .collect();
        for _ in 0..2000 {
            points.push(Point3::new(
                rng.random_range(0.0..4.0),
                rng.random_range(-1.0..3.0),
                rng.random_range(0.0..2.0),
            ));
        }
        let (plane, inliers) = fit_plane(&points, 0.02, 200, 1).unwrap();
        let angle = plane.normal.dot(&normal).abs().min(1.0).acos().to_degrees();
        assert!(angle < 0.3, "normal off by {angle} deg");
        assert!(plane.distance(&Point3::new(2.0, 1.0, 0.5)).abs() < 0.003);
        let kept = inliers[..5000].iter().filter(|&&k| k).count();
        assert!(kept > 4800, "{kept} of the plane's 5000 points are inliers");
        assert!(fit_plane(&points[..2], 0.02, 10, 1).is_none());
    }

    #[test]
    fn the_plane_of_the_nosings_wins_over_more_numerous_creases() {
        // Four steps of 0.15 x 0.30 m seen from above: each nosing line has
        // 300 points, the crease at the back of each tread 600.
        let (h, d) = (0.15, 0.30);
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let noise = Normal::new(0.0, 0.005).unwrap();
        let mut points = Vec::new();
        for k in 0..4 {
            let (x, z) = (k as f64 * d, (k + 1) as f64 * h);
            for (dx, count) in [(0.0, 300), (d, 600)] {
                for _ in 0..count {
                    let y = rng.random_range(-0.5..0.5);
                    points.push(Point3::new(x + dx + noise.sample(&mut rng), y, z + noise.sample(&mut rng)));
                }
            }
        }
        let (plane, _) = fit_plane(&points, 0.04, 200, 3).unwrap();
        let normal = if plane.normal.z < 0.0 { -plane.normal } else { plane.normal };
        let pitch = normal.x.abs().atan2(normal.z).to_degrees();
        let truth = (h / d).atan().to_degrees();
        assert!((pitch - truth).abs() < 1.0, "pitch {pitch} vs the nosings' {truth}");
        assert!(plane.distance(&Point3::new(d, 0.0, 2.0 * h)).abs() < 0.01, "the plane runs through the nosings");
    }
}
