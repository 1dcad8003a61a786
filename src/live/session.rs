//! Opening a Zenoh session from a config file and endpoint flags.

use std::path::PathBuf;

use anyhow::{anyhow, Context, Result};

/// A Zenoh error as an `anyhow` one (zenoh's is a boxed error that
/// `anyhow` does not take with `?`).
pub fn zenoh_error(e: zenoh::Error) -> anyhow::Error {
    anyhow!("{e}")
}

/// Waits (bounded) until a publisher has a matching subscriber, on Zenoh's
/// matching listener (no polling). `listener` is the publisher's matching
/// listener; it is declared before `matching_now` is asked, so that no
/// match is missed between the two.
pub fn wait_for_matching(
    listener: zenoh::matching::MatchingListenerBuilder<'_, zenoh::handlers::DefaultHandler>,
    matching_now: impl FnOnce() -> bool,
    timeout: std::time::Duration,
) -> bool {
    use zenoh::Wait;
    let deadline = std::time::Instant::now() + timeout;
    let Ok(listener) = listener.wait() else {
        return false;
    };
    if matching_now() {
        return true;
    }
    loop {
        match listener.recv_deadline(deadline) {
            Ok(Some(status)) if status.matching() => return true,
            Ok(Some(_)) => continue,
            _ => return false,
        }
    }
}

/// How to reach the other peers.
#[derive(Clone, Debug, Default)]
pub struct ZenohArgs {
    /// A Zenoh config file (JSON5), as `zenohd` and zenoh's examples take.
    pub config: Option<PathBuf>,
    /// Endpoints to connect to (`tcp/127.0.0.1:7447`).
    pub connect: Vec<String>,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// Turns multicast scouting off (peers then meet only through the endpoints).
    pub no_multicast: bool,
    /// `peer`, `client` or `router` (default: the config's, else peer).
    pub mode: Option<String>,
    /// Further settings, `(key, JSON5 value)`, applied last
    /// (`("transport/auth/usrpwd/user", "\"r1\"")`).
    pub overrides: Vec<(String, String)>,
    /// Certificates for TLS links (`tls/HOST:PORT` endpoints); needs a build with `--features tls`.
    pub tls: Option<TlsFiles>,
}

/// The PEM files of a TLS link. Each is used both when listening and when connecting,
/// and the peer at the other end must show a certificate signed by `ca` too (mutual TLS),
/// so that access control rules can name robots by their certificate's common name.
#[derive(Clone, Debug)]
pub struct TlsFiles {
    /// The certificate authority that signed every certificate of the fleet.
    pub ca: PathBuf,
    /// This session's certificate (its common name is its robot id in the access rules).
    pub cert: PathBuf,
    /// This session's private key.
    pub key: PathBuf,
}

/// Whether this build carries Zenoh's TLS transport (`--features tls`).
pub const TLS_BUILT_IN: bool = cfg!(feature = "tls");

impl ZenohArgs {
    /// Peers that meet only on loopback: listen on `listen`, connect to `connect`, no multicast.
    pub fn loopback(listen: &[String], connect: &[String]) -> Self {
        Self {
            config: None,
            connect: connect.to_vec(),
            listen: listen.to_vec(),
            no_multicast: true,
            mode: None,
            overrides: Vec::new(),
            tls: None,
        }
    }

    /// The same, with TLS certificates.
    pub fn with_tls(mut self, tls: TlsFiles) -> Self {
        self.tls = Some(tls);
        self
    }

    /// The same, signing in as `user` with `password` (Zenoh's user/password authentication).
    pub fn with_credentials(mut self, user: &str, password: &str) -> Self {
        let quoted = |s: &str| serde_json::to_string(s).unwrap_or_default();
        self.overrides.push(("transport/auth/usrpwd/user".into(), quoted(user)));
        self.overrides.push(("transport/auth/usrpwd/password".into(), quoted(password)));
        self
    }

    /// The same in `mode` (`peer`, `client`, `router`).
    pub fn with_mode(mut self, mode: &str) -> Self {
        self.mode = Some(mode.to_owned());
        self
    }

    /// The session config: the file's (or Zenoh's defaults, a peer),
    /// with the endpoints and scouting given here on top.
    pub fn config(&self) -> Result<zenoh::Config> {
        let mut config = match &self.config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| anyhow!("{}: not a usable Zenoh config: {e}", path.display()))?,
            None => zenoh::Config::default(),
        };
        let set = |config: &mut zenoh::Config, key: &str, value: String| {
            config.insert_json5(key, &value).map_err(|e| anyhow!("Zenoh config {key} = {value}: {e}"))
        };
        if let Some(mode) = &self.mode {
            if !matches!(mode.as_str(), "peer" | "client" | "router") {
                return Err(anyhow!("Zenoh mode {mode:?}: use peer, client or router"));
            }
            set(&mut config, "mode", serde_json::to_string(mode)?)?;
        }
        if !self.connect.is_empty() {
            set(&mut config, "connect/endpoints", serde_json::to_string(&self.connect)?)?;
        }
        if !self.listen.is_empty() {
            set(&mut config, "listen/endpoints", serde_json::to_string(&self.listen)?)?;
        }
        if self.no_multicast {
            set(&mut config, "scouting/multicast/enabled", "false".into())?;
        }
        if let Some(tls) = &self.tls {
            if !TLS_BUILT_IN {
                return Err(anyhow!(
                    "TLS certificates given ({}), but this build has no TLS transport (build with `--features tls`)",
                    tls.cert.display()
                ));
            }
            for (what, path) in [("CA certificate", &tls.ca), ("certificate", &tls.cert), ("private key", &tls.key)] {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("TLS {what} {}: cannot read it", path.display()))?;
                if !text.contains("-----BEGIN ") {
                    return Err(anyhow!("TLS {what} {}: not a PEM file", path.display()));
                }
            }
            let quoted = |p: &PathBuf| serde_json::to_string(&p.display().to_string());
            set(&mut config, "transport/link/tls/root_ca_certificate", quoted(&tls.ca)?)?;
            set(&mut config, "transport/link/tls/listen_certificate", quoted(&tls.cert)?)?;
            set(&mut config, "transport/link/tls/listen_private_key", quoted(&tls.key)?)?;
            set(&mut config, "transport/link/tls/connect_certificate", quoted(&tls.cert)?)?;
            set(&mut config, "transport/link/tls/connect_private_key", quoted(&tls.key)?)?;
            set(&mut config, "transport/link/tls/enable_mtls", "true".into())?;
        }
        for (key, value) in &self.overrides {
            set(&mut config, key, value.clone())?;
        }
        if !TLS_BUILT_IN {
            for key in ["connect/endpoints", "listen/endpoints"] {
                let endpoints = config.get_json(key).unwrap_or_default();
                if endpoints.contains("\"tls/") {
                    return Err(anyhow!(
                        "{}: a tls/ endpoint, but this build has no TLS transport (build with `--features tls`)",
                        self.describe()
                    ));
                }
            }
        }
        Ok(config)
    }

    /// Opens the session.
    pub fn open(&self) -> Result<zenoh::Session> {
        use zenoh::Wait;
        let config = self.config()?;
        let what = self.describe();
        zenoh::open(config)
            .wait()
            .map_err(|e| anyhow!("{e}"))
            .with_context(|| format!("opening a Zenoh session ({what})"))
    }

    fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(c) = &self.config {
            parts.push(format!("config {}", c.display()));
        }
        if !self.connect.is_empty() {
            parts.push(format!("connect {}", self.connect.join(", ")));
        }
        if !self.listen.is_empty() {
            parts.push(format!("listen {}", self.listen.join(", ")));
        }
        if parts.is_empty() {
            "Zenoh's defaults".into()
        } else {
            parts.join("; ")
        }
    }
}
