//! Service configuration: defaults, then a TOML file, then `CALTAG_*` environment variables,
//! then command-line flags, merged as one TOML table and deserialised once, so every source is
//! checked by the same rules.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServiceConfig {
    pub listen: SocketAddr,
    /// Where the embedded database lives.
    pub data_dir: PathBuf,
    /// A shared database for replicas (`postgres://user@host:port/db`); unset: the embedded
    /// SQLite file in `data_dir` (`sqlite://DIR` names another directory).
    pub database_url: Option<String>,
    /// Pool size per replica: the DSP threads plus a few for reads is plenty; PostgreSQL's
    /// `max_connections` must cover every replica's pool.
    pub database_max_connections: u32,
    /// Largest accepted request body (bytes); the default fits a 64 MiB frame.
    pub max_body_bytes: usize,
    /// Request bodies held in memory at once, in bytes, across every upload: an upload waits
    /// for room before its body is read, so peak memory stays bounded however many clients
    /// send large frames at once. 0: four times `max_body_bytes`.
    pub max_inflight_body_bytes: usize,
    /// Threads for detection (0: one per core). DSP never runs on the async reactor.
    pub dsp_threads: usize,
    /// A connection's next request headers must arrive within this long of it opening or going
    /// idle (s): also the keep-alive idle timeout.
    pub header_timeout_s: f64,
    /// Longest wait for the next bytes of a request body (s).
    pub body_stall_timeout_s: f64,
    /// Longest a request body may take in all (s).
    pub body_timeout_s: f64,
    /// Listen on a non-loopback address without tokens.
    pub insecure: bool,
    /// Start an empty store where the data directory held a database that is now missing or
    /// empty (otherwise refused as damage).
    pub init: bool,
    /// Bearer token per station; empty means no authentication.
    pub tokens: BTreeMap<String, String>,
    pub zenoh: ZenohConfig,
}

/// The Zenoh door: a session opened next to HTTP, sharing sessions and store.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ZenohConfig {
    pub enabled: bool,
    /// peer, client (of the routers in `connect`) or router.
    pub mode: String,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Endpoints (routers or peers) to connect to.
    pub connect: Vec<String>,
    /// Zenoh's own JSON5 configuration (user/password authentication, TLS, access control,
    /// anything else Zenoh reads), loaded first; `mode`, `listen`, `connect` and
    /// `multicast_scouting` are set over it. With authentication configured there, endpoints
    /// off loopback need no `--insecure`.
    pub config_file: Option<PathBuf>,
    /// UDP multicast scouting: off by default, so nothing is discovered beyond `connect`.
    pub multicast_scouting: bool,
    /// First key-expression segment of every key the service uses.
    pub prefix: String,
    /// Frames waiting per session; when full the oldest is dropped and counted.
    pub queue_depth: usize,
    /// Seconds a replica's station lease lasts unrenewed (renewed every third of it): a dead
    /// replica's stations are taken over within about this long.
    pub lease_ttl_s: f64,
    /// Session settings per station (everything of a session but `station` and `id`), so a
    /// vehicle publishing to a session that does not exist yet gets one.
    pub station_defaults: BTreeMap<String, toml::Value>,
    /// LiDAR topics as ROS 2 publishes them (sensor_msgs/msg/PointCloud2 in CDR), each mapped
    /// onto one session.
    pub ros_lidar: Vec<RosLidarTopic>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RosLidarTopic {
    /// E.g. `0/points/**` (rmw_zenoh) or `rt/points` (zenoh-bridge-ros2dds).
    pub key_expr: String,
    pub station: String,
    pub session: String,
}

impl Default for ZenohConfig {
    fn default() -> Self {
        ZenohConfig {
            enabled: true,
            mode: "peer".into(),
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: Vec::new(),
            config_file: None,
            multicast_scouting: false,
            prefix: "caltag".into(),
            queue_depth: 8,
            lease_ttl_s: 3.0,
            station_defaults: BTreeMap::new(),
            ros_lidar: Vec::new(),
        }
    }
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 8080)),
            data_dir: PathBuf::from("caltag-data"),
            database_url: None,
            database_max_connections: 8,
            max_body_bytes: 72 << 20,
            max_inflight_body_bytes: 0,
            dsp_threads: 0,
            header_timeout_s: 30.0,
            body_stall_timeout_s: 30.0,
            body_timeout_s: 120.0,
            insecure: false,
            init: false,
            tokens: BTreeMap::new(),
            zenoh: ZenohConfig::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("reading {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("config: {0}")]
    Invalid(String),
}

/// Environment variables read, and the config keys they set (dotted: nested; the Zenoh
/// endpoint lists are comma-separated).
pub const ENV_KEYS: [(&str, &str); 13] = [
    ("CALTAG_LISTEN", "listen"),
    ("CALTAG_DATA", "data_dir"),
    ("CALTAG_DATABASE_URL", "database_url"),
    ("CALTAG_MAX_BODY_BYTES", "max_body_bytes"),
    ("CALTAG_MAX_INFLIGHT_BODY_BYTES", "max_inflight_body_bytes"),
    ("CALTAG_DSP_THREADS", "dsp_threads"),
    ("CALTAG_INSECURE", "insecure"),
    ("CALTAG_INIT", "init"),
    ("CALTAG_ZENOH", "zenoh.enabled"),
    ("CALTAG_ZENOH_MODE", "zenoh.mode"),
    ("CALTAG_ZENOH_LISTEN", "zenoh.listen"),
    ("CALTAG_ZENOH_CONNECT", "zenoh.connect"),
    ("CALTAG_ZENOH_LEASE_TTL_S", "zenoh.lease_ttl_s"),
];

/// Sets `a.b.c` in a table, creating the inner tables.
fn insert_dotted(table: &mut toml::Table, key: &str, value: toml::Value) {
    match key.split_once('.') {
        None => {
            table.insert(key.to_string(), value);
        }
        Some((head, rest)) => {
            let inner = table
                .entry(head.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if !inner.is_table() {
                *inner = toml::Value::Table(toml::Table::new());
            }
            if let toml::Value::Table(t) = inner {
                insert_dotted(t, rest, value);
            }
        }
    }
}

fn env_value(raw: &str) -> toml::Value {
    if let Ok(i) = raw.parse::<i64>() {
        return toml::Value::Integer(i);
    }
    match raw.parse::<f64>() {
        Ok(f) if f.is_finite() => toml::Value::Float(f),
        _ => match raw {
            "true" => toml::Value::Boolean(true),
            "false" => toml::Value::Boolean(false),
            _ => toml::Value::String(raw.to_string()),
        },
    }
}

impl ServiceConfig {
    /// Merges the sources; `flags` are (key, value) pairs already named like the file's keys.
    pub fn load(
        file: Option<&Path>,
        env: impl IntoIterator<Item = (String, String)>,
        flags: &[(&str, toml::Value)],
    ) -> Result<ServiceConfig, ConfigError> {
        let mut table = toml::Table::new();
        if let Some(path) = file {
            let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                path: path.display().to_string(),
                source,
            })?;
            table = text
                .parse::<toml::Table>()
                .map_err(|e| ConfigError::Invalid(format!("{}: {e}", path.display())))?;
        }
        let env: BTreeMap<String, String> = env.into_iter().collect();
        for (var, key) in ENV_KEYS {
            if let Some(v) = env.get(var) {
                let value = if key == "zenoh.listen" || key == "zenoh.connect" {
                    toml::Value::Array(
                        v.split(',')
                            .map(str::trim)
                            .filter(|e| !e.is_empty())
                            .map(|e| toml::Value::String(e.to_string()))
                            .collect(),
                    )
                } else {
                    env_value(v)
                };
                insert_dotted(&mut table, key, value);
            }
        }
        for (key, value) in flags {
            insert_dotted(&mut table, key, value.clone());
        }
        let config: ServiceConfig = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Invalid(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.max_body_bytes < 1024 {
            return Err(ConfigError::Invalid(
                "`max_body_bytes` must be at least 1024".into(),
            ));
        }
        if self.max_inflight_body_bytes != 0 && self.max_inflight_body_bytes < self.max_body_bytes {
            return Err(ConfigError::Invalid(
                "`max_inflight_body_bytes` must be 0 (auto) or at least `max_body_bytes`".into(),
            ));
        }
        for (name, v) in [
            ("header_timeout_s", self.header_timeout_s),
            ("body_stall_timeout_s", self.body_stall_timeout_s),
            ("body_timeout_s", self.body_timeout_s),
        ] {
            if !(0.1..=3600.0).contains(&v) {
                return Err(ConfigError::Invalid(format!(
                    "`{name}` must be 0.1–3600 seconds, not {v}"
                )));
            }
        }
        if !self.listen.ip().is_loopback() && self.tokens.is_empty() && !self.insecure {
            return Err(ConfigError::Invalid(format!(
                "refusing to listen on {} without station tokens: configure `tokens` or pass --insecure",
                self.listen
            )));
        }
        self.validate_zenoh()?;
        if let Some((station, _)) = self.tokens.iter().find(|(_, t)| t.len() < 16) {
            return Err(ConfigError::Invalid(format!(
                "token of station `{station}` is shorter than 16 characters"
            )));
        }
        if let Some(station) = self
            .tokens
            .keys()
            .find(|s| !crate::session::manager::valid_station(s))
        {
            return Err(ConfigError::Invalid(format!(
                "station `{}` in `tokens`: a station name is 1–128 characters of A–Z, a–z, 0–9, `_` and `-`",
                station.escape_debug()
            )));
        }
        let mut seen: BTreeMap<&str, &str> = BTreeMap::new();
        for (station, token) in &self.tokens {
            if let Some(other) = seen.insert(token.as_str(), station.as_str()) {
                return Err(ConfigError::Invalid(format!(
                    "stations `{other}` and `{station}` have the same token: each station needs its own"
                )));
            }
        }
        Ok(())
    }

    fn validate_zenoh(&self) -> Result<(), ConfigError> {
        let z = &self.zenoh;
        if !["peer", "client", "router"].contains(&z.mode.as_str()) {
            return Err(ConfigError::Invalid(format!(
                "zenoh.mode is peer, client or router, not `{}`",
                z.mode
            )));
        }
        if z.mode == "client" && z.connect.is_empty() {
            return Err(ConfigError::Invalid(
                "zenoh.mode = \"client\" needs zenoh.connect (the routers' endpoints)".into(),
            ));
        }
        if z.queue_depth == 0 || z.queue_depth > 1024 {
            return Err(ConfigError::Invalid(
                "zenoh.queue_depth must be 1–1024".into(),
            ));
        }
        if !(0.5..=3600.0).contains(&z.lease_ttl_s) {
            return Err(ConfigError::Invalid(format!(
                "zenoh.lease_ttl_s must be 0.5–3600 seconds, not {}",
                z.lease_ttl_s
            )));
        }
        if z.enabled && !self.insecure {
            let gate = match &z.config_file {
                Some(path) => ZenohGate::of(&zenoh_file(path)?),
                None => ZenohGate::default(),
            };
            let open = |endpoints: &[String], listening: bool| {
                endpoints
                    .iter()
                    .find(|e| !loopback_endpoint(e) && !gate.guards(e, listening))
                    .cloned()
            };
            if let Some(open) = open(&z.listen, true).or_else(|| open(&z.connect, false)) {
                return Err(ConfigError::Invalid(format!(
                    "refusing Zenoh endpoint `{open}`: it is not loopback and nothing authenticates \
                     who reaches it, so anyone there reads and writes every station's sessions; keep \
                     Zenoh on loopback (or a router there), configure Zenoh authentication in \
                     `zenoh.config_file` (transport/auth/usrpwd with a dictionary_file to listen, \
                     user and password to connect, or tls/ endpoints with enable_mtls), or pass \
                     --insecure (CALTAG_INSECURE) on a network only the vehicles reach"
                )));
            }
        }
        if z.prefix.is_empty() || z.prefix.contains(['/', '*', '$', '?', '#']) {
            return Err(ConfigError::Invalid(format!(
                "zenoh.prefix `{}` must be one key-expression segment",
                z.prefix
            )));
        }
        Ok(())
    }

    pub fn max_inflight_body_bytes(&self) -> usize {
        if self.max_inflight_body_bytes > 0 {
            self.max_inflight_body_bytes
        } else {
            self.max_body_bytes.saturating_mul(4)
        }
    }

    pub fn dsp_threads(&self) -> usize {
        if self.dsp_threads > 0 {
            self.dsp_threads
        } else {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        }
    }
}

/// Reads Zenoh's own config file, so a bad one fails at start naming the file.
pub fn zenoh_file(path: &Path) -> Result<zenoh::Config, ConfigError> {
    zenoh::Config::from_file(path)
        .map_err(|e| ConfigError::Invalid(format!("zenoh.config_file {}: {e}", path.display())))
}

/// What Zenoh's own config makes a peer prove before it reaches this node's keys.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
struct ZenohGate {
    /// A user/password dictionary: every peer connecting to a listen endpoint authenticates.
    dictionary: bool,
    /// Our own user and password: a router we connect to can require them.
    credentials: bool,
    /// TLS with client certificates checked against the root CA, both ways.
    mtls: bool,
}

impl ZenohGate {
    fn of(z: &zenoh::Config) -> ZenohGate {
        let set = |key: &str| z.get_json(key).is_ok_and(|v| v != "null" && v != "\"\"");
        ZenohGate {
            dictionary: set("transport/auth/usrpwd/dictionary_file"),
            credentials: set("transport/auth/usrpwd/user") && set("transport/auth/usrpwd/password"),
            mtls: z
                .get_json("transport/link/tls/enable_mtls")
                .is_ok_and(|v| v == "true")
                && set("transport/link/tls/root_ca_certificate"),
        }
    }

    fn guards(&self, endpoint: &str, listening: bool) -> bool {
        let tls = endpoint.starts_with("tls/") || endpoint.starts_with("quic/");
        (tls && self.mtls)
            || if listening {
                self.dictionary
            } else {
                self.credentials
            }
    }
}

/// A Zenoh endpoint (`tcp/127.0.0.1:7447`, `udp/[::1]:7447?…`, `unixsock-stream/…`) that only
/// this machine can reach.
fn loopback_endpoint(endpoint: &str) -> bool {
    let Some((proto, address)) = endpoint.split_once('/') else {
        return false;
    };
    if proto.starts_with("unixsock") {
        return true;
    }
    let address = address.split(['?', '#']).next().unwrap_or_default();
    let host = address.rsplit_once(':').map_or(address, |(h, _)| h);
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host.eq_ignore_ascii_case("localhost")
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_then_file_then_env_then_flags() {
        let dir = std::env::temp_dir().join(format!("caltag-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("caltag.toml");
        std::fs::write(
            &file,
            "listen = \"127.0.0.1:9000\"\ndata_dir = \"/tmp/a\"\ndsp_threads = 3\n",
        )
        .unwrap();
        let c = ServiceConfig::load(None, vec![], &[]).unwrap();
        assert_eq!(c, ServiceConfig::default());
        let c = ServiceConfig::load(Some(&file), vec![], &[]).unwrap();
        assert_eq!((c.listen.port(), c.dsp_threads), (9000, 3));
        let env = vec![
            ("CALTAG_DATA".to_string(), "/tmp/b".to_string()),
            ("CALTAG_DSP_THREADS".into(), "5".into()),
        ];
        let c = ServiceConfig::load(Some(&file), env.clone(), &[]).unwrap();
        assert_eq!((c.data_dir.to_str().unwrap(), c.dsp_threads), ("/tmp/b", 5));
        let c = ServiceConfig::load(
            Some(&file),
            env,
            &[("data_dir", toml::Value::String("/tmp/c".into()))],
        )
        .unwrap();
        assert_eq!(c.data_dir.to_str().unwrap(), "/tmp/c");
    }

    #[test]
    fn bad_values_and_open_listening_are_refused() {
        let e = ServiceConfig::load(None, vec![("CALTAG_LISTEN".into(), "nonsense".into())], &[])
            .unwrap_err();
        assert!(
            e.to_string().contains("listen") || e.to_string().contains("socket"),
            "{e}"
        );
        let e = ServiceConfig::load(
            None,
            vec![("CALTAG_LISTEN".into(), "0.0.0.0:8080".into())],
            &[],
        )
        .unwrap_err();
        assert!(e.to_string().contains("--insecure"), "{e}");
        let ok = ServiceConfig::load(
            None,
            vec![
                ("CALTAG_LISTEN".into(), "0.0.0.0:8080".into()),
                ("CALTAG_INSECURE".into(), "true".into()),
            ],
            &[],
        );
        assert!(ok.is_ok());
        let dir = std::env::temp_dir().join(format!("caltag-config-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("c.toml");
        std::fs::write(&file, "lisen = \"127.0.0.1:1\"\n").unwrap();
        assert!(
            ServiceConfig::load(Some(&file), vec![], &[])
                .unwrap_err()
                .to_string()
                .contains("lisen")
        );
    }

    #[test]
    fn shared_tokens_and_unaddressable_station_names_are_refused() {
        let with = |tokens: &[(&str, &str)]| ServiceConfig {
            tokens: tokens
                .iter()
                .map(|(s, t)| (s.to_string(), t.to_string()))
                .collect(),
            ..ServiceConfig::default()
        };
        let ok = with(&[
            ("eol-1", "aaaaaaaaaaaaaaaa1"),
            ("eol-2", "aaaaaaaaaaaaaaaa2"),
        ]);
        assert!(ok.validate().is_ok());
        let e = with(&[
            ("eol-1", "aaaaaaaaaaaaaaaa1"),
            ("eol-2", "aaaaaaaaaaaaaaaa1"),
        ])
        .validate()
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("eol-1") && e.contains("eol-2") && e.contains("same token"),
            "{e}"
        );
        for bad in ["a/b", "a*", "nul\0", "two words", ""] {
            let e = with(&[(bad, "aaaaaaaaaaaaaaaa1")])
                .validate()
                .unwrap_err()
                .to_string();
            assert!(e.contains("station name"), "{bad:?}: {e}");
        }
    }

    #[test]
    fn zenoh_off_loopback_needs_insecure() {
        for (endpoint, local) in [
            ("tcp/127.0.0.1:7447", true),
            ("udp/[::1]:7447", true),
            ("tcp/localhost:7447", true),
            ("unixsock-stream//tmp/z.sock", true),
            ("tcp/0.0.0.0:7447", false),
            ("tcp/[::]:7447", false),
            ("tcp/192.168.1.4:7447?iface=eth0", false),
            ("tls/depot.example:7447", false),
            ("garbage", false),
        ] {
            assert_eq!(loopback_endpoint(endpoint), local, "{endpoint}");
        }
        let mut c = ServiceConfig::default();
        c.zenoh.listen = vec!["tcp/0.0.0.0:7447".into()];
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("0.0.0.0") && e.contains("--insecure"), "{e}");
        c.zenoh.listen = vec!["tcp/127.0.0.1:7447".into()];
        c.zenoh.connect = vec!["tcp/10.0.0.2:7447".into()];
        assert!(
            c.validate().is_err(),
            "connecting off loopback is as open as listening"
        );
        c.insecure = true;
        assert!(c.validate().is_ok());
        c.insecure = false;
        c.zenoh.enabled = false;
        assert!(c.validate().is_ok(), "a disabled Zenoh door opens nothing");
    }
}
