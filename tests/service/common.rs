//! Helpers for tests that run the real `caltag` binary.
#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Kills the server if a test assertion fails first.
pub struct Server(pub Child, pub SocketAddr);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[cfg(feature = "cli")]
pub fn start(data: &Path, log: &Path) -> Server {
    let mut args = vec!["serve", "--no-zenoh", "--listen", "127.0.0.1:0", "--data"];
    args.push(data.to_str().unwrap());
    spawn_server(&args, &[], log)
}

/// Runs `caltag ARGS` with `env` added, logging to `log`, and waits for its HTTP address.
#[cfg(feature = "cli")]
pub fn spawn_server(args: &[&str], env: &[(&str, &str)], log: &Path) -> Server {
    let out = std::fs::File::create(log).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_caltag"))
        .args(args)
        .envs(env.iter().copied())
        .env("RUST_LOG", "info")
        .stdout(out.try_clone().unwrap())
        .stderr(out)
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    // Owned by the guard at once, so a failed start still kills and reaps it.
    let mut server = Server(child, SocketAddr::from(([0, 0, 0, 0], 0)));
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        if let Some(rest) = text.split("addr=").nth(1) {
            server.1 = rest.split_whitespace().next().unwrap().parse().unwrap();
            return server;
        }
        assert!(
            server.0.try_wait().unwrap().is_none() && Instant::now() < deadline,
            "server did not start:\n{text}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A PostgreSQL database of a test's own on `CALTAG_TEST_POSTGRES_URL` (default
/// `postgres://postgres@127.0.0.1:5432/postgres`), dropped by [`PgDatabase::drop_it`]. Without
/// a server the test fails, naming the URL: it never passes without the database (README's
/// test command, `bash .ci/test`, starts the machine's server when it is down).
#[cfg(feature = "service")]
pub struct PgDatabase {
    pub admin: String,
    pub name: String,
    pub url: String,
}

#[cfg(feature = "service")]
impl PgDatabase {
    pub async fn create(tag: &str) -> PgDatabase {
        use sqlx::Connection;
        let admin = std::env::var("CALTAG_TEST_POSTGRES_URL")
            .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/postgres".into());
        let mut conn = sqlx::PgConnection::connect(&admin)
            .await
            .unwrap_or_else(|e| {
                panic!(
                    "test `{tag}` needs PostgreSQL at {admin} (set CALTAG_TEST_POSTGRES_URL; \
                     `bash .ci/test` starts the machine's server): {e}"
                )
            });
        let name = format!("caltag_{tag}_{}", std::process::id());
        for sql in [
            format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)"),
            format!("CREATE DATABASE {name}"),
        ] {
            sqlx::raw_sql(sqlx::AssertSqlSafe(sql))
                .execute(&mut conn)
                .await
                .unwrap();
        }
        let base = admin.rsplit_once('/').map_or(admin.as_str(), |(b, _)| b);
        let url = format!("{base}/{name}");
        PgDatabase { admin, name, url }
    }

    pub async fn drop_it(self) {
        use sqlx::Connection;
        if let Ok(mut c) = sqlx::PgConnection::connect(&self.admin).await {
            let _ = sqlx::raw_sql(sqlx::AssertSqlSafe(format!(
                "DROP DATABASE IF EXISTS {} WITH (FORCE)",
                self.name
            )))
            .execute(&mut c)
            .await;
        }
    }
}

/// One HTTP/1.1 exchange on a fresh connection: (status, body).
pub fn http(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> std::io::Result<(u16, serde_json::Value)> {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(5))?;
    s.set_read_timeout(Some(Duration::from_secs(30)))?;
    let mut head = format!(
        "{method} {path} HTTP/1.1\r\nhost: {addr}\r\nconnection: close\r\ncontent-length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    s.write_all(head.as_bytes())?;
    // A server may answer before the body is all sent (a size it refuses) and close: read that
    // answer, as curl does, rather than fail on the write.
    let sent = s.write_all(body);
    let mut resp = Vec::new();
    let read = s.read_to_end(&mut resp);
    if resp.is_empty() {
        sent?;
        read?;
    }
    let split = resp
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or_else(|| std::io::Error::other("truncated response"))?;
    let status = std::str::from_utf8(&resp[..split])
        .ok()
        .and_then(|h| h.split_whitespace().nth(1))
        .and_then(|c| c.parse().ok())
        .ok_or_else(|| std::io::Error::other("no status line"))?;
    let body = &resp[split + 4..];
    let json = serde_json::from_slice(body)
        .unwrap_or_else(|_| serde_json::Value::String(String::from_utf8_lossy(body).into_owned()));
    Ok((status, json))
}

/// A tool the test needs from outside Rust: `$VAR`, else `name` on PATH. Missing, the test
/// fails saying so: it never passes without running (`bash .ci/test` installs every tool).
pub fn external_tool(var: &str, name: &str) -> std::path::PathBuf {
    let found = std::env::var_os(var)
        .map(std::path::PathBuf::from)
        .or_else(|| {
            std::env::var_os("PATH").and_then(|paths| {
                std::env::split_paths(&paths)
                    .map(|d| d.join(name))
                    .find(|p| p.is_file())
            })
        });
    found.unwrap_or_else(|| {
        panic!(
            "{name} not found: set {var} or put it on PATH (`bash .ci/test`, README's test \
             command, installs it from .ci/requirements.txt)"
        )
    })
}

/// Nine places on a 3 × 3 pattern in the radar's view (2.5–7 m, ±30°), nudged clear of the
/// cluttered scene's objects, in scene (= LiDAR) coordinates.
pub fn places(radar_pose: caltag::sim::Pose2) -> Vec<[f64; 2]> {
    use caltag::sim::{Scene, SceneKind, Target};
    let empty = Scene::preset(SceneKind::Cluttered, Target::None);
    let mut out = Vec::new();
    for r in [2.5, 4.5, 7.0] {
        for a in [-30f64, 0.0, 30.0] {
            let mut p = radar_pose.to_scene([r * a.to_radians().cos(), r * a.to_radians().sin()]);
            while !(empty.is_clear(p, 0.6) && empty.has_clear_view([0.0, 0.0], p, 0.2)) {
                p[0] += 0.3;
            }
            out.push(p);
        }
    }
    out
}

/// A vehicle at a station ([`caltag::experiment::Geometry::Station`]): a 64-beam LiDAR on the
/// roof 1.9 m up and the radar in the bumper 2 m ahead of it, 0.3 m right; the tag on a photo
/// tripod at the radar's height (0.5 m).
pub fn station_lidar() -> caltag::sim::lidar::LidarSim {
    caltag::experiment::Geometry::Station.lidar()
}

/// Nine places on a 3 × 3 pattern ahead of a bumper radar (3/6/9.5 m, ±30°), turned further
/// round until clear of the cluttered hall's objects and in sight of both sensors, in scene
/// (= LiDAR) coordinates.
pub fn station_places(radar_pose: caltag::sim::Pose2) -> Vec<[f64; 2]> {
    use caltag::sim::{Scene, SceneKind, Target};
    let empty = Scene::preset(SceneKind::Cluttered, Target::None);
    let radar_xy = [radar_pose.x, radar_pose.y];
    let mut places = Vec::new();
    for r in [3.0, 6.0, 9.5] {
        for a in [-30f64, 0.0, 30.0] {
            let mut a = a;
            let p = loop {
                let p = radar_pose.to_scene([r * a.to_radians().cos(), r * a.to_radians().sin()]);
                if empty.is_clear(p, 0.7)
                    && empty.has_clear_view([0.0, 0.0], p, 0.25)
                    && empty.has_clear_view(radar_xy, p, 0.25)
                {
                    break p;
                }
                a += 3.0;
            };
            places.push(p);
        }
    }
    places
}

/// The station's scene with the tag at place `p`: the cluttered hall as found (ramp, ceiling,
/// distractors), laid out once for all of `station_places` so that nothing but the tag moves
/// between places; the tag on its tripod at the radar's height facing the radar.
pub fn station_scene(radar_pose: caltag::sim::Pose2, p: [f64; 2]) -> caltag::sim::Scene {
    use caltag::experiment::STATION_RADAR_HEIGHT_M;
    use caltag::sim::{Scene, SceneKind, Target};
    let facing = [radar_pose.x, radar_pose.y];
    let mut s = Scene::station_for(
        SceneKind::Cluttered,
        &station_places(radar_pose),
        STATION_RADAR_HEIGHT_M,
        &[[0.0, 0.0], facing],
        7,
    )
    .facing(facing);
    s.target = Target::tag(p[0], p[1]);
    s
}

/// A solution's distance from the simulated pose: translation (m) and yaw (degrees, for the
/// failure message a person reads), the yaw wrapped to ±180°.
pub fn pose_error(sol: &serde_json::Value, truth: caltag::sim::Pose2) -> (f64, f64) {
    let num = |k: &str| {
        sol[k]
            .as_f64()
            .unwrap_or_else(|| panic!("no number `{k}` in the solution {sol}"))
    };
    let t = (num("x_m") - truth.x).hypot(num("y_m") - truth.y);
    let d = num("yaw_rad") - truth.yaw;
    (t, d.sin().atan2(d.cos()).abs().to_degrees())
}

/// The bound on a station's solved pose: 8 mm and 0.1°. A position's LiDAR centroid is known
/// to about half a column spacing (≈ 5 mm at 7 m for a 2048-column head) and its radar fix to
/// about a millimetre, so nine positions 2.5–7 m away leave the fit a few mm and a few
/// hundredths of a degree (measured up to 6.1 mm and 0.072° across the doors and the fleet).
pub fn assert_pose(terr_m: f64, yaw_err_deg: f64, sol: &serde_json::Value) {
    assert!(
        terr_m < 0.008 && yaw_err_deg < 0.1,
        "pose off by {:.2} mm, {yaw_err_deg:.4}°: {sol}",
        terr_m * 1e3
    );
}

/// The bound on a pose solved from three tags at three placements of the station: 5 mm and
/// 0.08°. A pair's residual is ≈ 4 mm rms (the LiDAR board centroid's 3–4 mm, the radar's ≈ 1 mm;
/// 3.8 mm measured over Zenoh), so nine pairs leave σ ≈ 4/√9 = 1.3 mm per axis, and the yaw
/// σ ≈ 4 mm / (√9 × 3.5 m, the places' rms distance from their centroid) = 0.022°; both bounds
/// at the 99.9 % point, 3.7σ (measured 0.8–4.0 mm and 0.011–0.025° over HTTP, recordings and
/// Zenoh).
pub fn assert_three_tag_pose(terr_m: f64, yaw_err_deg: f64, sol: &serde_json::Value) {
    assert!(
        terr_m < 0.005 && yaw_err_deg < 0.08,
        "pose off by {:.2} mm, {yaw_err_deg:.4}°: {sol}",
        terr_m * 1e3
    );
}

/// One query's first reply: its payload, or the error reply's text (or "no reply: …" when no
/// replica answered within 60 s).
#[cfg(feature = "service")]
pub async fn query(
    z: &zenoh::Session,
    selector: &str,
    payload: Option<Vec<u8>>,
) -> Result<Vec<u8>, String> {
    let mut get = z.get(selector).timeout(Duration::from_secs(60));
    if let Some(p) = payload {
        get = get.payload(p);
    }
    let replies = get.await.unwrap();
    let reply = replies
        .recv_async()
        .await
        .map_err(|e| format!("no reply: {e}"))?;
    match reply.into_result() {
        Ok(s) => Ok(s.payload().to_bytes().into_owned()),
        Err(e) => Err(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned()),
    }
}

/// A Zenoh peer connected to `endpoints`, retried until one of them answers (a service's
/// listener comes up inside `run`, after the test started it).
#[cfg(feature = "service")]
pub async fn zenoh_peer(endpoints: &[String]) -> zenoh::Session {
    let config = caltag::api::zenoh::zenoh_config(&caltag::config::ZenohConfig {
        listen: vec![],
        connect: endpoints.to_vec(),
        ..Default::default()
    })
    .unwrap();
    let z = connect_within(config, 100)
        .await
        .unwrap_or_else(|| panic!("no Zenoh endpoint of {endpoints:?} came up"));
    zenoh_replicas(&z, 1).await;
    z
}

/// Waits until `z` sees `n` replicas' liveliness tokens (`caltag/_replicas/*`): each replica
/// declares its token after its subscribers and queryable, so from then on its subscriptions
/// are routed to `z`.
#[cfg(feature = "service")]
pub async fn zenoh_replicas(z: &zenoh::Session, n: usize) {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let replies = z
            .liveliness()
            .get("caltag/_replicas/*")
            .timeout(Duration::from_secs(5))
            .await
            .unwrap();
        let mut seen = 0;
        while let Ok(r) = replies.recv_async().await {
            seen += usize::from(r.result().is_ok());
        }
        if seen >= n {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {n} Zenoh replicas (seen {seen})"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// A Unix-socket Zenoh endpoint of its own for a test, so no port is chosen, released and
/// bound again by someone else in between; a stale socket of an earlier run is removed.
pub fn zenoh_socket(tag: &str) -> String {
    let path = std::env::temp_dir().join(format!("caltag-{tag}-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_file(path.with_extension("sock.lock"));
    format!("unixsock-stream/{}", path.display())
}

/// A Zenoh session that reached a peer within `tries` attempts 50 ms apart, or `None` (also
/// when every attempt to open failed).
#[cfg(feature = "service")]
pub async fn connect_within(config: zenoh::Config, tries: usize) -> Option<zenoh::Session> {
    for _ in 0..tries {
        if let Ok(s) = zenoh::open(config.clone()).await {
            if s.info().peers_zid().await.next().is_some() {
                return Some(s);
            }
            s.close().await.unwrap();
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    None
}

/// A port free on loopback now, for the tests whose subject is a TCP listener that Zenoh binds
/// itself (Zenoh 1.10 reports no loopback locator for a port-0 listener); every other listener
/// is handed over bound, or is a [`zenoh_socket`].
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The detection id in an upload's answer (found: the record; not found: the error's detail).
pub fn detection_id(v: &serde_json::Value) -> Option<i64> {
    v["id"]
        .as_i64()
        .or_else(|| v["error"]["detail"]["id"].as_i64())
}

/// `caltag::server::run` in this process on a port-0 listener, stopped by [`InProcess::stop`].
#[cfg(feature = "service")]
pub struct InProcess {
    pub http: SocketAddr,
    stop: tokio::sync::oneshot::Sender<()>,
    server: tokio::task::JoinHandle<Result<(), caltag::server::ServerError>>,
}

#[cfg(feature = "service")]
impl InProcess {
    pub async fn start(config: caltag::config::ServiceConfig) -> InProcess {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let http = listener.local_addr().unwrap();
        let (stop, rx) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(caltag::server::run(config, listener, async {
            let _ = rx.await;
        }));
        InProcess { http, stop, server }
    }

    /// A server on `data_dir` serving HTTP alone: no Zenoh peer to start or wait for.
    pub async fn http_only(data_dir: &Path) -> InProcess {
        InProcess::start(caltag::config::ServiceConfig {
            data_dir: data_dir.to_path_buf(),
            zenoh: caltag::config::ZenohConfig {
                enabled: false,
                ..Default::default()
            },
            ..Default::default()
        })
        .await
    }

    /// Graceful shutdown; panics if the server had already stopped or `run` failed.
    /// Tells the server to stop and returns its task, for a test that watches what happens
    /// meanwhile.
    pub fn begin_stop(self) -> tokio::task::JoinHandle<Result<(), caltag::server::ServerError>> {
        self.stop
            .send(())
            .expect("the server stopped before it was told to");
        self.server
    }

    pub async fn stop(self) {
        self.stop
            .send(())
            .expect("the server stopped before it was told to");
        self.server.await.unwrap().unwrap();
    }
}

/// Polls `ready` until it holds; past 30 s the test fails, naming `what`. The deadline only
/// ever fails a test: nothing proceeds on time alone.
pub async fn wait_until(what: &str, mut ready: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while !ready() {
        assert!(Instant::now() < deadline, "timed out waiting until {what}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}
