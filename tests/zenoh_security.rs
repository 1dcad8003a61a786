//! Zenoh security on loopback: user/password and access control, and
//! mutual TLS, each robot writing only its own keys.

#[cfg(feature = "tls")]
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use stairway::live::fleet::{FleetConfig, FleetService};
use stairway::live::player::wait_for_match;
use stairway::live::schema::FleetState;
use stairway::live::session::ZenohArgs;
use zenoh::{Session, Wait};

use super::zenoh::{endpoint, free_port, query, within};

fn stairway_list(ids_and_x: &[(usize, f64)]) -> Vec<u8> {
    let list: Vec<serde_json::Value> = ids_and_x
        .iter()
        .map(|&(id, x)| {
            serde_json::json!({
                "id": id, "observations": 50, "centroid_m": [x, 1.0, 1.0],
                "size_m": { "height": 2.0, "width": 1.2, "depth": 3.0 },
                "yaw_rad": 0.0, "pitch_deg": 32.0, "step_height_m": 0.175, "step_depth_m": 0.28, "step_count": 10,
                "bottom_m": [x - 1.5, 1.0, 0.0], "top_m": [x + 1.5, 1.0, 2.0],
                "std_error": { "step_height_m": 0.001, "step_depth_m": 0.002, "width_m": 0.02, "pitch_deg": 0.3 },
                "converged": true
            })
        })
        .collect();
    serde_json::to_vec(&list).expect("json")
}

/// The fleet's access rules at work, whichever way sessions prove who they are:
/// `sign_in(id)` opens the session of robot `id` (or the fleet merger, or a viewer).
/// r1 writes its own stairways, forges r2's and the fleet's (the router drops both),
/// and r2 still writes its own.
fn each_robot_writes_only_its_own_keys(sign_in: impl Fn(&str) -> Session) {
    let fleet = FleetService::start(sign_in("fleet"), FleetConfig::default()).expect("fleet");

    // A viewer sees every put that the router lets through, in the order r1 sent them.
    let viewer = sign_in("viewer");
    let seen = viewer.declare_subscriber("stairway/**").wait().expect("subscriber");
    // The merger's queryable answers once the router has its declarations, and a session's
    // declarations reach the router in order: its subscriber is known by then. Without this a
    // slow machine could let r1's puts through before the router routes them to the merger.
    within(Duration::from_secs(10), || query::<FleetState>(&viewer, "stairway/fleet/state"))
        .expect("the fleet merger's state never answered");
    let r1 = sign_in("r1");
    let put = |key: &str, bytes: Vec<u8>| {
        let p = r1.declare_publisher(key.to_owned()).wait().expect("publisher");
        assert!(wait_for_match(&p, Duration::from_secs(10)), "{key}: no subscriber matched");
        p.put(bytes).wait().expect("put");
    };
    put("stairway/r1/stairways", stairway_list(&[(0, 5.0)]));
    // r1 forges r2's stairways and the fleet's map: the router's access control drops both.
    put("stairway/r2/stairways", stairway_list(&[(7, 40.0)]));
    put("stairway/fleet/stairways", stairway_list(&[(999, 60.0)]));
    // Then its own, which must arrive after them if they had got through.
    put("stairway/r1/stairways", stairway_list(&[(0, 5.0), (1, 30.0)]));
    let mut forged = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut barrier = false;
    while let Ok(Some(sample)) = seen.recv_deadline(deadline) {
        let key = sample.key_expr().as_str().to_owned();
        let text = String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned();
        if key == "stairway/r2/stairways" || (key == "stairway/fleet/stairways" && text.contains("\"id\":999")) {
            forged.push(key.clone());
        }
        if key == "stairway/r1/stairways" && text.contains("30.0") {
            barrier = true;
            break;
        }
    }
    assert!(barrier, "r1's own update never arrived");
    assert!(forged.is_empty(), "forged puts got through: {forged:?}");
    let state = within(Duration::from_secs(10), || {
        let s = fleet.state();
        (s.stairways.len() == 2).then_some(s)
    })
    .unwrap_or_else(|| panic!("the fleet never took r1's update; it holds {:?}", fleet.state()));
    assert_eq!(state.robots.keys().collect::<Vec<_>>(), ["r1"]);
    assert!(state.stairways.iter().all(|s| s.robots.iter().all(|c| c.robot_id == "r1")));

    // r2 still writes its own.
    let r2 = sign_in("r2");
    let p = r2.declare_publisher("stairway/r2/stairways").wait().expect("publisher");
    assert!(wait_for_match(&p, Duration::from_secs(10)));
    p.put(stairway_list(&[(0, 45.0)])).wait().expect("put");
    within(Duration::from_secs(10), || fleet.state().robots.contains_key("r2").then_some(()))
        .expect("r2's update never merged");
    assert_eq!(fleet.state().stairways.len(), 3);
    drop(p);
    fleet.shutdown().expect("shutdown");
    for s in [viewer, r1, r2] {
        s.close().wait().expect("close");
    }
}

#[test]
fn only_signed_in_robots_write_and_only_their_own_keys() {
    let port = free_port();
    let router = ZenohArgs {
        config: Some("maps/zenoh/secure-router.json5".into()),
        listen: vec![endpoint(port)],
        ..ZenohArgs::default()
    }
    .open()
    .expect("secure router");
    let sign_in = |user: &str, password: &str| {
        ZenohArgs::loopback(&[], &[endpoint(port)]).with_mode("client").with_credentials(user, password).open()
    };
    each_robot_writes_only_its_own_keys(|user| sign_in(user, &format!("change-me-{user}")).expect("signed in"));
    // No credentials, or a wrong password: no session at all.
    assert!(ZenohArgs::loopback(&[], &[endpoint(port)]).with_mode("client").open().is_err());
    assert!(sign_in("r2", "guess").is_err());
    router.close().wait().expect("close");
}

/// Certificates made by the shipped script: a fleet CA with `ids`, in a fresh folder.
#[cfg(feature = "tls")]
fn certificates(name: &str, ids: &[&str]) -> PathBuf {
    super::common::require_program("openssl");
    let dir = super::common::fresh(&format!("certs-{name}"));
    let out = std::process::Command::new("maps/zenoh/make-certs.sh")
        .arg(&dir)
        .arg("localhost")
        .args(ids)
        .output()
        .expect("run maps/zenoh/make-certs.sh (needs openssl)");
    assert!(out.status.success(), "make-certs.sh: {}", String::from_utf8_lossy(&out.stderr));
    dir
}

#[cfg(feature = "tls")]
#[test]
fn over_mutual_tls_only_robots_certified_by_the_fleet_ca_connect_and_write_their_own_keys() {
    use stairway::live::session::TlsFiles;
    let certs = certificates("fleet", &["r1", "r2", "fleet", "viewer"]);
    // A stranger with its own CA, which even calls its certificate r1.
    let rogue = certificates("rogue", &["r1"]);
    let files = |dir: &Path, id: &str| TlsFiles {
        ca: dir.join("ca.pem"),
        cert: dir.join(format!("{id}.pem")),
        key: dir.join(format!("{id}.key")),
    };
    let port = free_port();
    let tls = format!("tls/127.0.0.1:{port}");
    let router = ZenohArgs {
        config: Some("maps/zenoh/tls-router.json5".into()),
        listen: vec![tls.clone()],
        tls: Some(files(&certs, "router")),
        ..ZenohArgs::default()
    }
    .open()
    .expect("TLS router");
    let connect = |tls_files: Option<TlsFiles>| {
        let args = ZenohArgs::loopback(&[], std::slice::from_ref(&tls)).with_mode("client");
        match tls_files {
            Some(f) => args.with_tls(f),
            None => args,
        }
        .open()
    };
    each_robot_writes_only_its_own_keys(|id| connect(Some(files(&certs, id))).expect("certified session"));

    // The stranger's r1, signed by another CA: no session.
    assert!(connect(Some(files(&rogue, "r1"))).is_err(), "a certificate of another CA was accepted");
    // A real r1 certificate, but trusting only the stranger's CA: it refuses the router.
    let mistrusting = TlsFiles { ca: rogue.join("ca.pem"), ..files(&certs, "r1") };
    assert!(connect(Some(mistrusting)).is_err(), "the client accepted a router its CA did not sign");
    // No certificate at all: the router asks for one (mutual TLS), so no session.
    let no_cert =
        ZenohArgs::loopback(&[], std::slice::from_ref(&tls)).with_mode("client").open().map(|s| s.close().wait());
    assert!(no_cert.is_err(), "a TLS client without a certificate got a session");
    // Plain TCP to the TLS port: no session either.
    assert!(client_of(&endpoint(port)).is_err());
    // A file that is not a certificate: an error naming it, before any connection.
    let bogus = certs.join("r1.key.txt");
    std::fs::write(&bogus, "not a certificate").expect("write");
    let e = connect(Some(TlsFiles { cert: bogus.clone(), ..files(&certs, "r1") })).expect_err("refused");
    assert!(e.to_string().contains(&bogus.display().to_string()), "{e}");
    router.close().wait().expect("close");
    let _ = std::fs::remove_dir_all(certs);
    let _ = std::fs::remove_dir_all(rogue);
}

/// A client session to `endpoint`, or why there is none.
#[cfg(feature = "tls")]
fn client_of(endpoint: &str) -> anyhow::Result<Session> {
    ZenohArgs::loopback(&[], &[endpoint.to_owned()]).with_mode("client").open()
}
