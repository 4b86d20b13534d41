//! Load on the real service: `caltag serve` (release build, embedded store, no Zenoh) on
//! loopback, 32 clients each on its own keep-alive connection uploading radar frames for a
//! bounded time. Run: `cargo bench --bench service_load` (CALTAG_LOAD_SECONDS, default 20 per
//! phase; CALTAG_LOAD_CLIENTS, default 32).
//!
//! Two phases, one JSON line each: paper-size frames (8 × 128 × 992 int16, 2 MB), reporting
//! frames/s, p50/p99 latency and the server's peak RSS; then 64 MiB frames
//! (8 × 4096 × 1024 int16) from every client at once, reporting the peak RSS against what 32
//! bodies held at once would take: the in-flight body budget (default 4 × the 72 MiB body
//! limit) is what keeps it bounded.
//!
//! Then 64 clients with paper frames, alone and beside 4 slow clients whose bodies trickle in at
//! 16 KiB/s: p50/p99 of the 64 in both runs and the ratio of the p99s.
//!
//! With `CALTAG_LOAD_REPLICAS=1,2,3` (and PostgreSQL on `CALTAG_TEST_POSTGRES_URL`, default
//! `postgres://postgres@127.0.0.1:5432/postgres`), a third phase per count: that many replicas
//! on one fresh PostgreSQL database, the clients spread round-robin over them, paper frames;
//! frames/s, latencies and the replicas' summed peak RSS.

#[path = "../tests/service/common.rs"]
mod common;

use caltag::formats::npy;
use caltag::radar::RadarConfig;
use caltag::sim::{RadarSim, Scene, SceneKind, Target};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One keep-alive HTTP/1.1 connection.
struct Conn {
    reader: BufReader<TcpStream>,
    writer: TcpStream,
}

impl Conn {
    fn open(addr: SocketAddr) -> Conn {
        let s = TcpStream::connect(addr).unwrap();
        s.set_nodelay(true).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(300))).unwrap();
        Conn {
            reader: BufReader::new(s.try_clone().unwrap()),
            writer: s,
        }
    }

    fn post(&mut self, path: &str, media: &str, body: &[u8]) -> std::io::Result<(u16, Vec<u8>)> {
        let head = format!(
            "POST {path} HTTP/1.1\r\nhost: caltag\r\ncontent-type: {media}\r\ncontent-length: {}\r\n\r\n",
            body.len()
        );
        self.writer.write_all(head.as_bytes())?;
        self.writer.write_all(body)?;
        let mut line = String::new();
        self.reader.read_line(&mut line)?;
        let status = line
            .split_whitespace()
            .nth(1)
            .and_then(|c| c.parse().ok())
            .ok_or_else(|| std::io::Error::other(format!("bad status line {line:?}")))?;
        let mut len = 0usize;
        loop {
            line.clear();
            self.reader.read_line(&mut line)?;
            if line == "\r\n" || line.is_empty() {
                break;
            }
            if let Some((k, v)) = line.split_once(':')
                && k.eq_ignore_ascii_case("content-length")
            {
                len = v.trim().parse().unwrap_or(0);
            }
        }
        let mut resp = vec![0; len];
        self.reader.read_exact(&mut resp)?;
        Ok((status, resp))
    }
}

/// Resident set of a process, now and at its peak (bytes), from /proc.
fn rss(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
            .map_or(0, |kib| kib * 1024)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

fn create_session(addr: SocketAddr, radar: &RadarConfig) -> String {
    let body = serde_json::json!({"station": "load", "radar": radar});
    let (status, json) = common::http(
        addr,
        "POST",
        "/v1/sessions",
        &[("content-type", "application/json")],
        body.to_string().as_bytes(),
    )
    .unwrap();
    assert_eq!(status, 201, "{json}");
    json["id"].as_str().unwrap().to_string()
}

struct Phase {
    frames: u64,
    seconds: f64,
    latencies_ms: Vec<f64>,
    statuses: Vec<(u16, u64)>,
    peak_rss: u64,
    start_rss: u64,
}

/// `servers`: (address, pid) of each replica; client `c` talks to replica `c % n`.
fn run_phase(
    servers: &[(SocketAddr, u32)],
    session: &str,
    frame: Arc<Vec<u8>>,
    clients: usize,
    seconds: f64,
) -> Phase {
    run_phase_beside(servers, session, frame, clients, 0, seconds)
}

/// A slow client: announces a whole frame, then sends its body at 16 KiB/s (a 2 MB frame
/// would take two minutes), reconnecting whenever the server gives up on it.
fn trickle(addr: SocketAddr, path: String, frame: Arc<Vec<u8>>, stop: Arc<AtomicBool>) {
    while !stop.load(Ordering::Relaxed) {
        let Ok(mut s) = TcpStream::connect(addr) else {
            std::thread::sleep(Duration::from_millis(100));
            continue;
        };
        let head = format!(
            "POST {path} HTTP/1.1\r\nhost: caltag\r\ncontent-type: application/x-npy\r\ncontent-length: {}\r\n\r\n",
            frame.len()
        );
        if s.write_all(head.as_bytes()).is_err() {
            continue;
        }
        for chunk in frame.chunks(1024) {
            if stop.load(Ordering::Relaxed) || s.write_all(chunk).is_err() {
                break;
            }
            std::thread::sleep(Duration::from_millis(62));
        }
    }
}

/// As [`run_phase`], with `slow` more clients trickling bodies beside the measured ones.
fn run_phase_beside(
    servers: &[(SocketAddr, u32)],
    session: &str,
    frame: Arc<Vec<u8>>,
    clients: usize,
    slow: usize,
    seconds: f64,
) -> Phase {
    let stop = Arc::new(AtomicBool::new(false));
    let slowpokes: Vec<_> = (0..slow)
        .map(|c| {
            let (stop, frame) = (stop.clone(), frame.clone());
            let path = format!("/v1/sessions/{session}/radar?position={}", clients + c + 1);
            let addr = servers[c % servers.len()].0;
            std::thread::spawn(move || trickle(addr, path, frame, stop))
        })
        .collect();
    let frames = Arc::new(AtomicU64::new(0));
    let latencies = Arc::new(Mutex::new(Vec::new()));
    let statuses = Arc::new(Mutex::new(std::collections::BTreeMap::<u16, u64>::new()));
    let total_rss = || servers.iter().map(|s| rss(s.1).0).sum::<u64>();
    let start_rss = total_rss();
    let t0 = Instant::now();
    let workers: Vec<_> = (0..clients)
        .map(|c| {
            let (stop, frames, latencies, statuses, frame) = (
                stop.clone(),
                frames.clone(),
                latencies.clone(),
                statuses.clone(),
                frame.clone(),
            );
            let path = format!("/v1/sessions/{session}/radar?position={}", c + 1);
            let addr = servers[c % servers.len()].0;
            std::thread::spawn(move || {
                let mut conn = Conn::open(addr);
                let mut mine = Vec::new();
                while !stop.load(Ordering::Relaxed) {
                    let t = Instant::now();
                    let (status, _) = conn.post(&path, "application/x-npy", &frame).unwrap();
                    mine.push(t.elapsed().as_secs_f64() * 1e3);
                    *statuses.lock().unwrap().entry(status).or_default() += 1;
                    frames.fetch_add(1, Ordering::Relaxed);
                }
                latencies.lock().unwrap().extend(mine);
            })
        })
        .collect();
    let mut peak_rss = 0;
    while t0.elapsed().as_secs_f64() < seconds {
        std::thread::sleep(Duration::from_millis(20));
        peak_rss = peak_rss.max(total_rss());
    }
    stop.store(true, Ordering::Relaxed);
    for w in workers.into_iter().chain(slowpokes) {
        w.join().unwrap();
    }
    let elapsed = t0.elapsed().as_secs_f64();
    let mut latencies_ms = std::mem::take(&mut *latencies.lock().unwrap());
    latencies_ms.sort_by(f64::total_cmp);
    Phase {
        frames: frames.load(Ordering::Relaxed),
        seconds: elapsed,
        latencies_ms,
        statuses: statuses
            .lock()
            .unwrap()
            .iter()
            .map(|(&k, &v)| (k, v))
            .collect(),
        peak_rss: peak_rss.max(total_rss()),
        start_rss,
    }
}

fn report(name: &str, replicas: usize, p: &Phase, frame_bytes: usize, clients: usize) {
    let q = |f: f64| p.latencies_ms[((p.latencies_ms.len() as f64 - 1.0) * f).round() as usize];
    println!(
        "{}",
        serde_json::json!({
            "phase": name,
            "replicas": replicas,
            "clients": clients,
            "frame_bytes": frame_bytes,
            "seconds": p.seconds,
            "frames": p.frames,
            "frames_per_s": p.frames as f64 / p.seconds,
            "p50_ms": q(0.5),
            "p99_ms": q(0.99),
            "statuses": p.statuses.iter().map(|(s, n)| (s.to_string(), *n)).collect::<std::collections::BTreeMap<_, _>>(),
            "server_rss_before_mib": p.start_rss as f64 / 1048576.0,
            "server_peak_rss_mib": p.peak_rss as f64 / 1048576.0,
            "bodies_if_all_held_mib": (frame_bytes * clients) as f64 / 1048576.0,
        })
    );
}

fn frame_bytes(config: &RadarConfig, seed: u64) -> Vec<u8> {
    let mut sim = RadarSim::paper();
    sim.config = config.clone();
    let f = sim.simulate(
        &Scene::preset(SceneKind::Cluttered, Target::tag(7.0, -1.0)),
        seed,
    );
    npy::write(&npy::NpyArray {
        shape: f.shape.to_vec(),
        data: f.data,
    })
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let seconds: f64 = std::env::var("CALTAG_LOAD_SECONDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20.0);
    let clients: usize = std::env::var("CALTAG_LOAD_CLIENTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(32);
    let dir = std::env::temp_dir().join(format!("caltag-load-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let server = common::start(&dir.join("data"), &dir.join("server.log"));
    let (addr, pid) = (server.1, server.0.id());

    let paper = RadarConfig::paper();
    let frame = Arc::new(frame_bytes(&paper, 1));
    let session = create_session(addr, &paper);
    let p = run_phase(&[(addr, pid)], &session, frame.clone(), clients, seconds);
    report("paper_frames", 1, &p, frame.len(), clients);

    // 64 clients alone, then beside 4 clients whose bodies trickle: the slow ones hold a
    // connection and a body budget each, and must not slow the others (target: p99 ≤ 1.5×).
    let alone = run_phase_beside(&[(addr, pid)], &session, frame.clone(), 64, 0, seconds);
    report("64_clients", 1, &alone, frame.len(), 64);
    let beside = run_phase_beside(&[(addr, pid)], &session, frame.clone(), 64, 4, seconds);
    report("64_clients_beside_4_slow", 1, &beside, frame.len(), 64);
    let p99 =
        |p: &Phase| p.latencies_ms[((p.latencies_ms.len() as f64 - 1.0) * 0.99).round() as usize];
    println!(
        "{}",
        serde_json::json!({"phase": "slow_clients_p99_ratio", "ratio": p99(&beside) / p99(&alone)})
    );

    let mut big = RadarConfig::paper();
    big.chirps_per_frame = 4096;
    big.samples_per_chirp = 1024;
    big.processing.doppler_fft_size = 4096;
    let frame = Arc::new(frame_bytes(&big, 2));
    let session = create_session(addr, &big);
    let p = run_phase(&[(addr, pid)], &session, frame.clone(), clients, seconds);
    report("64_mib_frames", 1, &p, frame.len(), clients);
    drop(server);

    let counts = std::env::var("CALTAG_LOAD_REPLICAS").unwrap_or_default();
    let frame = Arc::new(frame_bytes(&paper, 1));
    for n in counts
        .split(',')
        .filter_map(|c| c.trim().parse::<usize>().ok())
    {
        let rt = tokio::runtime::Runtime::new().unwrap();
        let db = rt.block_on(common::PgDatabase::create("load"));
        let servers: Vec<common::Server> = (0..n)
            .map(|i| {
                let data = dir.join(format!("replica{i}"));
                let args = ["serve", "--no-zenoh", "--listen", "127.0.0.1:0", "--data"];
                let mut args = args.to_vec();
                args.push(data.to_str().unwrap());
                let env = [("CALTAG_DATABASE_URL", db.url.as_str())];
                common::spawn_server(&args, &env, &dir.join(format!("replica{i}.log")))
            })
            .collect();
        let ends: Vec<(SocketAddr, u32)> = servers.iter().map(|s| (s.1, s.0.id())).collect();
        let session = create_session(ends[0].0, &paper);
        let p = run_phase(&ends, &session, frame.clone(), clients, seconds);
        report("replicas_on_postgres", n, &p, frame.len(), clients);
        drop(servers);
        rt.block_on(db.drop_it());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
