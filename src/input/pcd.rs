//! Organized point clouds in PCL's binary PCD format, and the camera's
//! rotation recovered from one (as in `../shared/data/real/kinect2-mock-stairs/`,
//! whose clouds are the depth image back-projected and rotated into a
//! gravity-aligned frame).

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use stairway_plugin::{DepthImage, PinholeCamera};

/// Why a PCD file was refused.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct PcdError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub message: String,
}

/// An organized cloud: one point per pixel, NaN where there is none.
#[derive(Clone, Debug)]
pub struct OrganizedCloud {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `x y z` per pixel, row by row \[m\].
    pub points: Vec<[f32; 3]>,
}

impl OrganizedCloud {
    /// Reads a binary PCD whose fields include `x`, `y` and `z` as 4-byte floats.
    pub fn read(path: &Path) -> Result<Self, PcdError> {
        let bad = |message: String| PcdError { path: path.to_path_buf(), message };
        let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
        let (mut fields, mut sizes, mut types, mut counts) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut width, mut height, mut at) = (0u32, 0u32, 0usize);
        loop {
            let end =
                bytes[at..].iter().position(|&b| b == b'\n').ok_or_else(|| bad("the header never ends".into()))?;
            let line = std::str::from_utf8(&bytes[at..at + end]).map_err(|_| bad("the header is not text".into()))?;
            at += end + 1;
            let mut words = line.split_whitespace();
            let key = words.next().unwrap_or("");
            let rest: Vec<&str> = words.collect();
            let numbers = |what: &str| -> Result<Vec<usize>, PcdError> {
                rest.iter().map(|w| w.parse().map_err(|_| bad(format!("{what}: {w:?} is not a number")))).collect()
            };
            match key {
                "FIELDS" => fields = rest.iter().map(|s| s.to_string()).collect(),
                "SIZE" => sizes = numbers("SIZE")?,
                "TYPE" => types = rest.iter().map(|s| s.to_string()).collect(),
                "COUNT" => counts = numbers("COUNT")?,
                "WIDTH" => width = numbers("WIDTH")?.first().copied().unwrap_or(0) as u32,
                "HEIGHT" => height = numbers("HEIGHT")?.first().copied().unwrap_or(0) as u32,
                "DATA" if rest.first() == Some(&"binary") => break,
                "DATA" => return Err(bad(format!("DATA {}: only binary is read", rest.join(" ")))),
                _ => {}
            }
        }
        if counts.is_empty() {
            counts = vec![1; fields.len()];
        }
        if fields.len() != sizes.len() || fields.len() != types.len() || fields.len() != counts.len() {
            return Err(bad("FIELDS, SIZE, TYPE and COUNT disagree in length".into()));
        }
        let stride: usize = sizes.iter().zip(&counts).map(|(s, c)| s * c).sum();
        let offset_of = |name: &str| -> Result<usize, PcdError> {
            let i = fields.iter().position(|f| f == name).ok_or_else(|| bad(format!("no field {name}")))?;
            if sizes[i] != 4 || types[i] != "F" {
                return Err(bad(format!("field {name} is not a 4-byte float")));
            }
            Ok(sizes[..i].iter().zip(&counts[..i]).map(|(s, c)| s * c).sum())
        };
        let offsets = [offset_of("x")?, offset_of("y")?, offset_of("z")?];
        let n = width as usize * height as usize;
        let data = &bytes[at..];
        let need = n.checked_mul(stride);
        if n == 0 || need.is_none_or(|need| data.len() < need) {
            let need = need.map_or_else(|| "more than memory holds".to_owned(), |b| format!("{b} bytes"));
            return Err(bad(format!("{width} x {height} points of {stride} bytes need {need}, found {}", data.len())));
        }
        let read = |k: usize, o: usize| {
            let b = &data[k * stride + o..k * stride + o + 4];
            f32::from_le_bytes([b[0], b[1], b[2], b[3]])
        };
        let points = (0..n).map(|k| offsets.map(|o| read(k, o))).collect();
        Ok(Self { width, height, points })
    }

    /// The rotation `cloud_from_camera` that carries the depth image's
    /// back-projected points (through `camera`) onto this cloud's, by a
    /// least-squares fit (Kabsch) over every pixel valid in both. `None`
    /// when the sizes differ or fewer than 100 pixels are valid.
    pub fn rotation_from_camera(&self, depth: &DepthImage, camera: &PinholeCamera) -> Option<Rotation3<f64>> {
        if (self.width, self.height) != (depth.width(), depth.height()) {
            return None;
        }
        let mut pairs = Vec::new();
        for v in 0..depth.height() {
            for u in 0..depth.width() {
                let c = self.points[(v * self.width + u) as usize];
                if let (Some(z), true) = (depth.get(u, v), c.iter().all(|x| x.is_finite())) {
                    let p = camera.back_project(f64::from(u), f64::from(v), f64::from(z));
                    pairs.push((p, Point3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]))));
                }
            }
        }
        if pairs.len() < 100 {
            return None;
        }
        // Rotation only: fit the directions, so that a depth scale error does not matter.
        let mut h = Matrix3::zeros();
        for (p, q) in &pairs {
            let (a, b): (Vector3<f64>, Vector3<f64>) = (p.coords.normalize(), q.coords.normalize());
            h += b * a.transpose();
        }
        let svd = h.svd(true, true);
        let (u, v_t) = (svd.u?, svd.v_t?);
        let mut d = Matrix3::identity();
        d[(2, 2)] = (u * v_t).determinant().signum();
        Some(Rotation3::from_matrix_unchecked(u * d * v_t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A binary PCD of `width` x `height` points with fields x y z rgb,
    /// each point `(k, 2k, 3k)`, its data cut to `keep` bytes.
    fn pcd(name: &str, header: &str, points: usize, keep: Option<usize>) -> PathBuf {
        let path = std::env::temp_dir().join(format!("stairway-pcd-{}-{name}.pcd", std::process::id()));
        let mut bytes = header.as_bytes().to_vec();
        let mut data = Vec::new();
        for k in 0..points {
            for v in [k as f32, 2.0 * k as f32, 3.0 * k as f32, 0.0] {
                data.extend_from_slice(&v.to_le_bytes());
            }
        }
        data.truncate(keep.unwrap_or(data.len()));
        bytes.extend(data);
        std::fs::write(&path, bytes).expect("writes");
        path
    }

    const HEADER: &str = "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 3\nHEIGHT 2\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 6\nDATA binary\n";

    #[test]
    fn a_binary_cloud_reads_with_its_size_and_points() {
        let path = pcd("ok", HEADER, 6, None);
        let cloud = OrganizedCloud::read(&path).expect("reads");
        assert_eq!((cloud.width, cloud.height, cloud.points.len()), (3, 2, 6));
        assert_eq!(cloud.points[4], [4.0, 8.0, 12.0]);
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn bad_clouds_are_refused_naming_the_file_and_the_problem() {
        let cases = [
            ("ascii", HEADER.replace("DATA binary", "DATA ascii"), None, "only binary"),
            ("no-z", HEADER.replace("FIELDS x y z rgb", "FIELDS x y w rgb"), None, "no field z"),
            ("int-z", HEADER.replace("TYPE F F F F", "TYPE F F U F"), None, "not a 4-byte float"),
            ("cut", HEADER.to_owned(), Some(50), "need 96 bytes, found 50"),
            ("no-end", "FIELDS x y z".to_owned(), Some(0), "never ends"),
            ("mismatch", HEADER.replace("SIZE 4 4 4 4", "SIZE 4 4 4"), None, "disagree"),
            (
                "huge",
                HEADER.replace("WIDTH 3", "WIDTH 4294967295").replace("HEIGHT 2", "HEIGHT 4294967295"),
                None,
                "need",
            ),
        ];
        for (name, header, keep, want) in cases {
            let path = pcd(name, &header, 6, keep);
            let e = OrganizedCloud::read(&path).expect_err(name).to_string();
            assert!(e.contains(want) && e.contains(&path.display().to_string()), "{name}: {e}");
            let _ = std::fs::remove_file(path);
        }
    }
}
