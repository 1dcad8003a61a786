//! OctoMap: the real `geb079.bt`, and an octree built from a
//! simulated sequence of the two-floor office, checked against the building.

use std::path::{Path, PathBuf};

use nalgebra::Point3;
use stairway_plugin::octomap::Occupancy;
use stairway_plugin::{OccupancyTree, OctreeConfig, OctreeMap};
use stairway_sim::building::{self, building_solids, SolidKind};
use stairway_sim::{SimConfig, SimScratch, Simulation};

const GEB079: &str = "../shared/data/real/octomap/geb079.bt";

fn temp(name: &str) -> PathBuf {
    super::common::file_in("octomap", name)
}

#[test]
fn geb079_reads_with_its_resolution_and_extent() {
    let tree = OccupancyTree::read(Path::new(GEB079)).unwrap();
    let res = tree.resolution_m();
    assert!((res - 0.08).abs() < 1e-9, "{res}");
    let (lo, hi) = tree.extent_m().unwrap();
    // Leaf centres, against the data README's figures (rounded to 0.1 m where given so).
    let centres = |v: [f64; 3], sign: f64| v.map(|x| x + sign * res / 2.0);
    let (lo, hi) = (centres(lo, 1.0), centres(hi, -1.0));
    let expected = [(-8.0, 31.0), (-7.4, 7.3), (-0.28, 2.76)];
    for (k, (a, b)) in expected.into_iter().enumerate() {
        let rounding = if k == 2 { 0.0 } else { 0.05 };
        assert!((lo[k] - a).abs() <= res + rounding, "axis {k}: min {} vs {a}", lo[k]);
        assert!((hi[k] - b).abs() <= res + rounding, "axis {k}: max {} vs {b}", hi[k]);
    }
}

#[test]
fn geb079_cells_query_as_their_leaves_say() {
    let tree = OccupancyTree::read(Path::new(GEB079)).unwrap();
    let leaves = tree.leaves();
    let (mut occupied, mut free) = (0, 0);
    for leaf in leaves.iter().step_by(97) {
        let (state, p) = tree.query(leaf.center_m);
        if leaf.probability() > 0.5 {
            assert_eq!(state, Occupancy::Occupied, "{leaf:?}");
            assert!(p > 0.5);
            occupied += 1;
        } else {
            assert_eq!(state, Occupancy::Free, "{leaf:?}");
            free += 1;
        }
    }
    assert!(occupied > 100 && free > 100, "{occupied} occupied, {free} free sampled");
    assert_eq!(tree.query([100.0, 0.0, 1.0]).0, Occupancy::Unknown);
    assert_eq!(tree.query([0.0, 0.0, 50.0]).0, Occupancy::Unknown);
}

#[test]
fn geb079_written_back_reads_identical() {
    let before = OccupancyTree::live_count_on_this_thread();
    let tree = OccupancyTree::read(Path::new(GEB079)).unwrap();
    let leaves = tree.leaf_count();
    let bt = temp("geb079-copy.bt");
    tree.write_bt(&bt).unwrap();
    assert_eq!(tree.leaf_count(), leaves, "writing must not prune the tree in place");
    let again = OccupancyTree::read(&bt).unwrap();
    assert!(again == tree, "the re-read tree differs");
    assert_eq!(again.resolution_m(), tree.resolution_m());
    assert_eq!(again.to_bt_bytes().unwrap(), tree.to_bt_bytes().unwrap());
    let ot = temp("geb079-copy.ot");
    tree.write_ot(&ot).unwrap();
    assert!(OccupancyTree::read(&ot).unwrap() == tree);
    drop((tree, again));
    assert_eq!(OccupancyTree::live_count_on_this_thread(), before, "a tree leaked");
}

#[test]
fn truncated_and_garbage_files_are_errors_naming_the_file() {
    let bytes = std::fs::read(GEB079).unwrap();
    let cut = temp("cut.bt");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let e = OccupancyTree::read(&cut).unwrap_err().to_string();
    assert!(e.contains("cut.bt"), "{e}");
    let junk = temp("junk.bt");
    std::fs::write(&junk, b"# Octomap OcTree binary file\nid OcTree\nres nan\ndata\n\x01\x02").unwrap();
    assert!(OccupancyTree::read(&junk).is_err());
    let e = OccupancyTree::read(Path::new("/nonexistent/none.bt")).unwrap_err().to_string();
    assert!(e.contains("none.bt"), "{e}");
}

#[test]
fn stairway_octomap_info_and_slice() {
    let out = super::common::stairway_command().args(["octomap", "info", GEB079, "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["resolution_m"], 0.08);
    assert!(v["leaves"].as_u64().unwrap() > 100_000);
    assert_eq!(v["min_m"].as_array().unwrap().len(), 3);
    assert!(v["max_m"][0].as_f64().unwrap() > 30.0);
    let pgm = temp("slice.pgm");
    let out = super::common::stairway_command()
        .args(["octomap", "slice", GEB079, "--z", "1.0", "--out"])
        .arg(&pgm)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let image = std::fs::read(&pgm).unwrap();
    assert!(image.starts_with(b"P5\n"));
    assert!(image.contains(&0) && image.contains(&254), "a corridor slice has walls and free space");
    let yaml = std::fs::read_to_string(pgm.with_extension("yaml")).unwrap();
    assert!(yaml.contains("resolution: 0.08") && yaml.contains("image: slice.pgm"), "{yaml}");
}

/// Whether `p` lies inside one of `solids` grown by `margin` (shrunk when negative).
fn near_solid(solids: &[stairway_sim::building::Solid], p: Point3<f64>, margin: f64) -> bool {
    solids.iter().any(|s| {
        let local = s.map_from_box.inverse() * (p - s.center);
        (0..3).all(|k| local[k].abs() <= s.half_m[k] + margin)
    })
}

#[test]
fn an_octree_of_the_simulated_office_matches_the_building() {
    let b = building::load(Path::new("maps/two-floor-office/building.toml")).unwrap();
    let sim = Simulation::new(&b, SimConfig::default()).unwrap();
    let mut map = OctreeMap::new(OctreeConfig::default()).unwrap();
    let mut scratch = SimScratch::default();
    let camera = sim.config().camera;
    let mut frames = 0;
    for k in (0..sim.len()).step_by(12) {
        let f = sim.frame(k, &mut scratch).unwrap();
        map.insert_depth(&f.depth, &camera, &f.map_from_camera).unwrap();
        frames += 1;
    }
    let tree = map.tree();
    let solids: Vec<_> = building_solids(&b).into_iter().filter(|s| !matches!(s.kind, SolidKind::Ceiling)).collect();
    let all_solids = building_solids(&b);
    let leaves = tree.leaves();
    let (mut occ, mut occ_near, mut free, mut free_inside) = (0usize, 0usize, 0usize, 0usize);
    for l in leaves.iter().filter(|l| l.size_m <= 0.051) {
        let c = Point3::new(l.center_m[0], l.center_m[1], l.center_m[2]);
        if l.probability() > 0.5 {
            occ += 1;
            occ_near += usize::from(near_solid(&all_solids, c, 0.1));
        } else {
            free += 1;
            // Deeper than the sensor's noise (3 cm at 4 m) below a surface.
            free_inside += usize::from(near_solid(&solids, c, -0.1));
        }
    }
    let near = occ_near as f64 / occ as f64;
    let inside = free_inside as f64 / free as f64;
    println!("{frames} frames: {occ} occupied leaves ({near:.4} within 10 cm of a solid), {free} free ({inside:.5} over 10 cm inside one)");
    assert!(occ > 10_000 && free > 100_000, "{occ} occupied, {free} free");
    assert!(near > 0.97, "occupied leaves away from any surface: {:.2} %", 100.0 * (1.0 - near));
    assert!(inside < 0.001, "free leaves deep inside solids: {:.3} %", 100.0 * inside);
    // Unseen: inside the closed room and on the upper floor's far rooms.
    assert_eq!(tree.query([22.0, 3.0, 1.0]).0, Occupancy::Unknown);
    assert_eq!(tree.query([4.0, 11.0, 4.5]).0, Occupancy::Unknown);
}
