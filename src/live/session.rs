//! Opening a Zenoh session from a config file and endpoint flags.

use std::path::PathBuf;

use anyhow::{anyhow, Context, Result};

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
}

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
        }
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
        for (key, value) in &self.overrides {
            set(&mut config, key, value.clone())?;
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
