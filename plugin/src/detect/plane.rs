//! Alg. 1 line 8: the least-squares plane through a point set.

use nalgebra::{Matrix3, Point3, Vector3};

/// A plane `normal . x = offset` through `centroid`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// A point on the plane: the centroid of the points it was fit to \[m\].
    pub centroid: Point3<f64>,
}

impl Plane {
    /// The total-least-squares plane (smallest principal axis of the
    /// covariance), or `None` for fewer than three points or a degenerate set.
    pub fn fit(points: &[Point3<f64>]) -> Option<Self> {
        if points.len() < 3 {
            return None;
        }
        let (centroid, cov) = scatter(points);
        let eigen = cov.symmetric_eigen();
        let (i, _) = eigen.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
        let normal = eigen.eigenvectors.column(i).into_owned().try_normalize(1e-12)?;
        normal.iter().all(|v| v.is_finite()).then_some(Self { normal, centroid })
    }

    /// Signed distance of a point from the plane \[m\].
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&(p - self.centroid))
    }
}

/// The centroid of a point set and its scatter matrix (the sum of the outer
/// products of the offsets from the centroid).
pub fn scatter(points: &[Point3<f64>]) -> (Point3<f64>, Matrix3<f64>) {
    let n = points.len().max(1) as f64;
    let centroid = Point3::from(points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n);
    // The six distinct sums of the symmetric matrix, by hand: nalgebra's
    // outer product builds and adds all nine per point.
    let mut s = [0.0f64; 6];
    for p in points {
        let (x, y, z) = (p.x - centroid.x, p.y - centroid.y, p.z - centroid.z);
        s[0] += x * x;
        s[1] += x * y;
        s[2] += x * z;
        s[3] += y * y;
        s[4] += y * z;
        s[5] += z * z;
    }
    let cov = Matrix3::new(s[0], s[1], s[2], s[1], s[3], s[4], s[2], s[4], s[5]);
    (centroid, cov)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_an_inclined_plane_and_its_pitch() {
        // Points on z = tan(37 deg) * x with a little structure across.
        let slope = 37f64.to_radians().tan();
        let points: Vec<Point3<f64>> = (0..200)
            .map(|k| {
                let (x, y) = (f64::from(k % 20) * 0.1, f64::from(k / 20) * 0.1);
                Point3::new(x, y, slope * x)
            })
            .collect();
        let plane = Plane::fit(&points).unwrap();
        let pitch = plane.normal.dot(&Vector3::z()).abs().acos().to_degrees();
        assert!((pitch - 37.0).abs() < 1e-6, "pitch {pitch}");
        assert!(points.iter().all(|p| plane.distance(p).abs() < 1e-9));
    }
}
