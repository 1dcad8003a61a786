//! The simulated Kinect: the ray caster against analytic depths, the noise
//! model against its formula, odometry drift, determinism.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use stairway_plugin::{DepthImage, PinholeCamera};
use stairway_sim::building::Solid;
use stairway_sim::noise::NoiseConfig;
use stairway_sim::odometry::OdometryConfig;
use stairway_sim::render::{IdealFrame, Renderer};
use stairway_sim::trajectory::{BasePose, MountConfig};

/// A camera at the origin looking along map +x, level (optical z = map x).
fn camera_along_x(height_m: f64) -> Isometry3<f64> {
    let base = Isometry3::identity();
    let mount = MountConfig { height_m, tilt_deg: 0.0, forward_m: 0.0, ..MountConfig::default() }.base_from_camera();
    base * mount
}

fn wall_at(x: f64) -> Solid {
    Solid::from_local_range(Point3::origin(), 0.0, [x, -50.0, -50.0], [x + 0.2, 50.0, 50.0])
}

/// The ground: a slab whose top is the map's z = 0, 100 m every way.
fn ground() -> Solid {
    Solid::from_local_range(Point3::origin(), 0.0, [-100.0, -100.0, -1.0], [100.0, 100.0, 0.0])
}

fn render(solids: &[Solid], pose: &Isometry3<f64>) -> IdealFrame {
    let mut frame = IdealFrame::default();
    Renderer::new(solids).render(&PinholeCamera::kinect_v1(), pose, &mut frame);
    frame
}

#[test]
fn a_wall_facing_the_camera_has_its_distance_everywhere() {
    for distance in [0.7, 2.0, 4.3] {
        let frame = render(&[wall_at(distance)], &camera_along_x(1.0));
        let worst = frame.depth_m.iter().map(|&z| (f64::from(z) - distance).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-3, "wall at {distance} m: worst error {worst} m");
    }
}

#[test]
fn the_floor_seen_level_matches_its_analytic_depth() {
    // A level camera h above the ground sees it at row v with depth h fy / (v - cy).
    let h = 0.45;
    let frame = render(&[ground()], &camera_along_x(h));
    let camera = PinholeCamera::kinect_v1();
    for v in 250..480u32 {
        let expected = h * camera.fy / (f64::from(v) - camera.cy);
        for u in [0u32, 320, 639] {
            let z = f64::from(frame.depth_m[(v * 640 + u) as usize]);
            assert!((z - expected).abs() < 1e-3 * expected.max(1.0), "row {v} col {u}: {z} vs {expected}");
        }
    }
    assert!(frame.depth_m[100 * 640 + 320] == 0.0, "above the horizon there is nothing");
}

#[test]
fn boxes_render_as_the_independent_slab_test_says() {
    // Several rotated boxes; each pixel's depth against a brute-force ray cast.
    let solids = vec![
        Solid::from_bottom(Point3::new(3.0, 0.3, 0.0), [0.8, 0.6, 0.9], 0.4, 0.0),
        Solid::from_bottom(Point3::new(2.2, -0.6, 0.2), [0.3, 0.3, 0.3], -0.3, 0.2),
        Solid::from_bottom(Point3::new(4.0, 0.0, 0.0), [0.3, 4.0, 2.0], 0.0, 0.0),
    ];
    let pose = camera_along_x(0.5);
    let frame = render(&solids, &pose);
    let camera = PinholeCamera::kinect_v1();
    let origin = pose * Point3::origin();
    for v in (0..480u32).step_by(7) {
        for u in (0..640u32).step_by(7) {
            let ray = camera.ray(f64::from(u), f64::from(v));
            let direction = pose.rotation * ray.normalize();
            let expected = Renderer::cast_ray(&solids, &origin, &direction).map_or(0.0, |t| t * ray.normalize().z);
            let z = f64::from(frame.depth_m[(v * 640 + u) as usize]);
            assert!((z - expected).abs() < 1e-3, "pixel ({u}, {v}): rendered {z}, ray cast {expected}");
        }
    }
}

/// Depths of a wall at `distance` through the full noise model, with the
/// effects that only remove readings switched off so every pixel counts.
fn noisy_wall(distance: f64, seed: u64) -> DepthImage {
    let frame = render(&[wall_at(distance)], &camera_along_x(1.0));
    let noise = NoiseConfig { dropout_rate: 0.0, ..NoiseConfig::default() };
    let mut out = DepthImage::empty(640, 480);
    noise.apply(&frame, &PinholeCamera::kinect_v1(), &mut Pcg64Mcg::seed_from_u64(seed), &mut out);
    out
}

#[test]
fn axial_noise_follows_the_kinect_model() {
    let noise = NoiseConfig::default();
    for distance in [1.0, 2.0, 3.0] {
        let image = noisy_wall(distance, 7);
        let values: Vec<f64> = image.data().iter().filter(|z| **z > 0.0).map(|&z| f64::from(z)).collect();
        assert!(values.len() > 250_000, "{distance} m: {} readings", values.len());
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        let sd = (values.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / values.len() as f64).sqrt();
        let model = noise.sigma_m(distance);
        assert!((sd / model - 1.0).abs() < 0.10, "{distance} m: sd {sd:.5} m, model {model:.5} m");
        assert!((mean - distance).abs() < 0.2 * model, "{distance} m: biased mean {mean}");
    }
}

#[test]
fn depth_is_quantised_in_disparity_steps() {
    let image = noisy_wall(2.0, 3);
    let mut levels: Vec<f32> = image.data().iter().copied().filter(|z| *z > 0.0).collect();
    levels.sort_by(f32::total_cmp);
    levels.dedup();
    // Near 2 m the step is about z^2 / 348 = 11.5 mm.
    let near_two: Vec<(f64, f64)> = levels
        .windows(2)
        .map(|w| (f64::from(w[0] + w[1]) / 2.0, f64::from(w[1] - w[0])))
        .filter(|(z, _)| (z - 2.0).abs() < 0.03)
        .collect();
    assert!(near_two.len() >= 3, "levels near 2 m: {near_two:?}");
    for (z, step) in near_two {
        let expected = z * z / 348.0;
        assert!((step / expected - 1.0).abs() < 0.05, "step at {z:.3} m is {step:.5} m, expected {expected:.5}");
    }
}

#[test]
fn nothing_is_read_under_half_a_metre_or_past_the_range() {
    for distance in [0.3, 0.45, 5.5] {
        let image = noisy_wall(distance, 1);
        assert_eq!(image.valid_count(), 0, "wall at {distance} m gave readings");
    }
}

#[test]
fn random_dropouts_take_the_configured_share_of_readings() {
    let frame = render(&[wall_at(2.0)], &camera_along_x(1.0));
    for rate in [0.002, 0.05] {
        let noise = NoiseConfig { dropout_rate: rate, edge_jitter_probability: 0.0, ..NoiseConfig::default() };
        let mut lost = 0;
        for seed in 0..4 {
            let mut out = DepthImage::empty(640, 480);
            noise.apply(&frame, &PinholeCamera::kinect_v1(), &mut Pcg64Mcg::seed_from_u64(seed), &mut out);
            lost += 640 * 480 - out.valid_count();
        }
        let share = lost as f64 / (4.0 * 640.0 * 480.0);
        // 4 x 307,200 Bernoulli draws: the share's standard deviation is under 2 % of the rate.
        assert!((share / rate - 1.0).abs() < 0.1, "rate {rate}: {share:.5} of the readings lost");
    }
}

#[test]
fn readings_at_grazing_incidence_are_lost_as_configured() {
    // A level camera 0.3 m over a floor sees it up to 86 deg from its normal within the 4.5 m
    // range. Between 84 and 89 deg the chance of a loss rises linearly in the squared cosine.
    let h = 0.3;
    let frame = render(&[ground()], &camera_along_x(h));
    let camera = PinholeCamera::kinect_v1();
    let noise = NoiseConfig { dropout_rate: 0.0, edge_jitter_probability: 0.0, ..NoiseConfig::default() };
    let (start, end) = (84f64.to_radians().cos().powi(2), 89f64.to_radians().cos().powi(2));
    // Per band of incidence: readings in range, readings lost, and the expected chance of a loss.
    let bands = [(80.0, 83.5), (84.5, 85.0), (85.0, 85.5)];
    let mut counts = [(0usize, 0usize, 0f64); 3];
    for seed in 0..8 {
        let mut out = DepthImage::empty(640, 480);
        noise.apply(&frame, &camera, &mut Pcg64Mcg::seed_from_u64(seed), &mut out);
        for v in 241..480u32 {
            for u in 0..640u32 {
                let z = f64::from(frame.depth_m[(v * 640 + u) as usize]);
                if !(0.6..4.4).contains(&z) {
                    continue;
                }
                let ray =
                    Vector3::new((f64::from(u) - camera.cx) / camera.fx, (f64::from(v) - camera.cy) / camera.fy, 1.0);
                let cos2 = (ray.y / ray.norm()).powi(2);
                let incidence = cos2.sqrt().acos().to_degrees();
                if let Some(b) = bands.iter().position(|&(lo, hi)| (lo..hi).contains(&incidence)) {
                    counts[b].0 += 1;
                    counts[b].1 += usize::from(out.get(u, v).is_none());
                    counts[b].2 += ((start - cos2) / (start - end)).clamp(0.0, 1.0);
                }
            }
        }
    }
    for (&(lo, hi), &(n, lost, expected)) in bands.iter().zip(&counts) {
        assert!(n > 1000, "{lo}-{hi} deg: {n} readings");
        let (share, expected) = (lost as f64 / n as f64, expected / n as f64);
        assert!((share - expected).abs() < 0.03, "{lo}-{hi} deg: {share:.3} lost, expected {expected:.3}");
    }
}

#[test]
fn the_projector_shadow_is_left_of_a_near_object() {
    // A pole 1 m away in front of a wall at 3 m: readings vanish on its left.
    let pole = Solid::from_local_range(Point3::origin(), 0.0, [1.0, -0.05, -5.0], [1.1, 0.05, 5.0]);
    let frame = render(&[pole, wall_at(3.0)], &camera_along_x(1.0));
    let noise = NoiseConfig { dropout_rate: 0.0, edge_jitter_probability: 0.0, ..NoiseConfig::default() };
    let mut out = DepthImage::empty(640, 480);
    noise.apply(&frame, &PinholeCamera::kinect_v1(), &mut Pcg64Mcg::seed_from_u64(1), &mut out);
    let row = 240;
    let pole_left = (0..640).find(|&u| (out.get(u, row).unwrap_or(0.0) - 1.0).abs() < 0.1).expect("pole seen");
    let holes_left = (pole_left.saturating_sub(40)..pole_left).filter(|&u| out.get(u, row).is_none()).count();
    let holes_right = (pole_left + 60..pole_left + 100).filter(|&u| out.get(u, row).is_none()).count();
    // Shadow width: f b (1/z_near - 1/z_far) = 580 * 0.075 * (1/1.0 - 1/3.0) = 29 px.
    assert!((25..=33).contains(&holes_left), "shadow of {holes_left} px");
    assert_eq!(holes_right, 0);
}

fn straight_line(length_m: f64, steps: usize) -> Vec<BasePose> {
    (0..=steps).map(|k| BasePose { x: length_m * k as f64 / steps as f64, y: 0.0, z: 0.0, yaw: 0.0 }).collect()
}

#[test]
fn odometry_drift_grows_with_distance_as_configured() {
    let path = straight_line(16.0, 800);
    // Random walk only: the RMS position error grows like sqrt(distance).
    let walk = OdometryConfig {
        scale_error: 0.0,
        heading_noise_deg_per_sqrt_m: 0.0,
        turn_noise_deg_per_sqrt_rad: 0.0,
        initial_error_m: 0.0,
        initial_error_deg: 0.0,
        translation_noise_m_per_sqrt_m: 0.02,
    };
    let (mut at4, mut at16) = (0.0, 0.0);
    let runs = 300;
    for seed in 0..runs {
        let odom = walk.integrate(&path, &mut Pcg64Mcg::seed_from_u64(seed));
        let err = |k: usize| (odom[k].x - path[k].x).hypot(odom[k].y - path[k].y);
        at4 += err(200).powi(2);
        at16 += err(800).powi(2);
    }
    let (rms4, rms16) = ((at4 / runs as f64).sqrt(), (at16 / runs as f64).sqrt());
    // Two axes, each with sd 0.02 sqrt(d): RMS of the 2D error is 0.02 sqrt(2 d).
    assert!((rms4 / (0.02 * 8f64.sqrt()) - 1.0).abs() < 0.15, "rms at 4 m: {rms4}");
    assert!((rms16 / rms4 - 2.0).abs() < 0.3, "rms grows {rms4} -> {rms16}, not like sqrt(d)");
    // Scale error only: the error is exactly scale * distance.
    let scale = OdometryConfig { scale_error: 0.01, ..OdometryConfig::perfect() };
    let scale = OdometryConfig { initial_error_m: 0.0, initial_error_deg: 0.0, ..scale };
    let odom = scale.integrate(&path, &mut Pcg64Mcg::seed_from_u64(1));
    assert!((odom[800].x - 16.16).abs() < 1e-9, "scaled odometry ends at {}", odom[800].x);
}

#[test]
fn no_published_pose_is_the_true_one() {
    let b = stairway_sim::building::load(std::path::Path::new("maps/paper-trials/building3.toml")).expect("trial");
    let config = stairway_sim::SimConfig { max_frames: Some(400), ..Default::default() };
    let sim = stairway_sim::Simulation::new(&b, config).expect("sim");
    let (truth, odom) = sim.base_poses();
    for (k, (t, o)) in truth.iter().zip(odom).enumerate() {
        let moved = (t.x - o.x).hypot(t.y - o.y) + (t.yaw - o.yaw).abs();
        assert!(moved > 1e-6, "frame {k}: odometry equals the truth");
    }
    let end = truth.len() - 1;
    let drift = (truth[end].x - odom[end].x).hypot(truth[end].y - odom[end].y);
    assert!(drift > 0.002 && drift < 0.5, "drift after {end} frames: {drift} m");
}

#[test]
fn frames_are_deterministic_and_seeded() {
    let b =
        stairway_sim::building::load(std::path::Path::new("maps/paper-trials/building1-front.toml")).expect("trial");
    let make = |seed| {
        stairway_sim::Simulation::new(&b, stairway_sim::SimConfig { seed, max_frames: Some(50), ..Default::default() })
            .expect("sim")
    };
    let (a, again, other) = (make(5), make(5), make(6));
    let mut scratch = Default::default();
    let fa = a.frame(40, &mut scratch).expect("frame");
    let fb = again.frame(40, &mut scratch).expect("frame");
    let fc = other.frame(40, &mut scratch).expect("frame");
    assert_eq!(fa.depth, fb.depth);
    assert_eq!(fa.odom_from_camera, fb.odom_from_camera);
    assert_ne!(fa.depth, fc.depth);
    assert!(fa.depth.valid_count() > 100_000, "the camera sees the hall");
}

#[test]
fn the_camera_pose_is_the_mount_on_the_base() {
    let base = BasePose { x: 1.0, y: 2.0, z: 0.0, yaw: 0.5 };
    let mount = MountConfig::default();
    let camera = base.isometry() * mount.base_from_camera();
    let expected_origin = Point3::new(1.0 + 0.1 * 0.5f64.cos(), 2.0 + 0.1 * 0.5f64.sin(), mount.height_m);
    assert!((camera.translation.vector - expected_origin.coords).norm() < 1e-12);
    let forward = camera.rotation * Vector3::z();
    assert!((forward - Vector3::new(0.5f64.cos(), 0.5f64.sin(), 0.0)).norm() < 1e-12);
}
