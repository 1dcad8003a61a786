//! Building files: every shipped one loads; broken ones are refused with the
//! file and the key named.

use std::path::{Path, PathBuf};

use stairway_sim::building::{self, BuildingError};

fn building_files() -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![PathBuf::from("maps")];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("maps/ is readable") {
            let path = entry.expect("entry").path();
            if path.is_dir() && path.file_name().is_some_and(|n| n != "robots") {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "toml") && !path.starts_with("maps/robots") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn every_shipped_building_parses_and_validates() {
    let files = building_files();
    assert!(files.len() >= 14, "expected the paper trials, office, lab and negatives, found {files:?}");
    for path in &files {
        let b = building::load(path).unwrap_or_else(|e| panic!("{e}"));
        assert!(!b.floors.is_empty(), "{}", path.display());
    }
}

#[test]
fn the_required_scenes_have_their_stairways() {
    let count = |p: &str| building::load(Path::new(p)).expect(p).stairs.len();
    for trial in ["building1-front", "building1-rear", "building3", "davis-hall-front", "davis-hall-rear"] {
        assert_eq!(count(&format!("maps/paper-trials/{trial}.toml")), 1, "{trial}");
    }
    assert_eq!(count("maps/two-floor-office/building.toml"), 2);
    let lab = building::load(Path::new("maps/three-floor-lab/building.toml")).expect("lab");
    assert_eq!(lab.stairs.len(), 3);
    assert!(lab.stairs.iter().any(|s| s.mid_landing.is_some()), "the lobby flight has a landing");
    assert!(lab.doors.iter().any(|d| d.closed && d.floor == "second"), "the blocked flight's door");
    for (path, b) in building::load_dir(Path::new("maps/negatives")).expect("negatives") {
        assert!(b.stairs.is_empty(), "{} holds a stairway", path.display());
    }
}

#[test]
fn paper_trials_carry_table_one_ground_truth() {
    // (file, step height, step depth, width, pitch) from the paper's Table I.
    let table = [
        ("building1-front", 0.196, 0.254, 0.965, 37.6),
        ("building1-rear", 0.196, 0.254, 0.965, 37.6),
        ("building3", 0.192, 0.263, 1.015, 36.2),
        ("davis-hall-front", 0.181, 0.305, 1.226, 30.7),
        ("davis-hall-rear", 0.165, 0.292, 1.175, 29.5),
    ];
    for (name, h, d, w, p) in table {
        let b = building::load(Path::new(&format!("maps/paper-trials/{name}.toml"))).expect(name);
        let truth = building::StairTruth::of(&b.stairs[0], 0.0);
        assert!((truth.step_height_m - h).abs() < 1e-9 && (truth.step_depth_m - d).abs() < 1e-9, "{name}");
        assert!((truth.width_m - w).abs() < 1e-9, "{name}");
        assert!((truth.pitch_deg - p).abs() < 0.1, "{name}: pitch {} vs {p}", truth.pitch_deg);
    }
}

fn parse_err(text: &str) -> String {
    match building::parse(text, Path::new("maps/broken.toml")) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted a broken building"),
    }
}

const MINIMAL: &str = r#"
name = "broken"
[[floors]]
name = "ground"
elevation_m = 0.0
[[floors]]
name = "up"
elevation_m = 0.6
"#;

#[test]
fn an_unknown_key_is_refused_with_file_and_key() {
    let e = parse_err(&format!(
        "{MINIMAL}\n[[walls]]\nfloor = \"ground\"\nfrom_m = [0.0, 0.0]\nto_m = [1.0, 0.0]\ncolour = \"red\"\n"
    ));
    assert!(e.contains("maps/broken.toml") && e.contains("colour"), "{e}");
}

#[test]
fn a_bad_value_is_refused_with_file_key_and_value() {
    let stair = |rise: &str| {
        format!(
            "{MINIMAL}\n[[stairs]]\nname = \"s\"\nfloor = \"ground\"\nto_floor = \"up\"\nfoot_m = [0.0, 0.0]\nyaw_deg = 0.0\nsteps = 3\nrise_m = {rise}\nrun_m = 0.3\nwidth_m = 1.0\n"
        )
    };
    assert!(building::parse(&stair("0.2"), Path::new("ok.toml")).is_ok());
    let e = parse_err(&stair("-0.2"));
    assert!(e.contains("maps/broken.toml") && e.contains("stairs[0].rise_m") && e.contains("-0.2"), "{e}");
    let e = parse_err(&stair("0.25"));
    assert!(e.contains("stairs[0].to_floor"), "a flight that misses its floor: {e}");
    let e = parse_err(&MINIMAL.replace("elevation_m = 0.6", "elevation_m = -1.0"));
    assert!(e.contains("floors[1].elevation_m"), "{e}");
    let e = parse_err(&format!("{MINIMAL}\n[[doors]]\nfloor = \"attic\"\nposition_m = [0.0, 0.0]\n"));
    assert!(e.contains("doors[0].floor") && e.contains("attic"), "{e}");
}

#[test]
fn a_missing_file_names_the_file() {
    let e = building::load(Path::new("maps/no-such-building.toml")).expect_err("missing");
    assert!(matches!(e, BuildingError::Io { .. }) && e.to_string().contains("no-such-building"), "{e}");
}
