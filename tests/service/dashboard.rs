//! The station dashboard in a real browser: Debian's Chromium, headless, driven through
//! chromedriver's W3C WebDriver protocol, on a live server (`server::run`, station tokens on)
//! while a simulated calibration uploads frames and scans over HTTP.
#![cfg(feature = "service")]

use crate::common::{self, InProcess, external_tool, http};
use caltag::sim::lidar::LidarSim;
use caltag::sim::{Pose2, RadarSim, Scene, SceneKind, Target};
use serde_json::{Value, json};
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const TOKEN_A: &str = "dashboard-token-aaaaaaaa";
const TOKEN_B: &str = "dashboard-token-bbbbbbbb";
/// W3C WebDriver's key for an element reference.
const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

struct Browser {
    driver: Child,
    addr: SocketAddr,
    session: String,
}

impl Browser {
    /// chromedriver on a port it picks itself (read from its first lines), then one headless
    /// Chromium session.
    fn start() -> Browser {
        let chromedriver = external_tool("CALTAG_CHROMEDRIVER", "chromedriver");
        let chromium = external_tool("CALTAG_CHROMIUM", "chromium");
        let mut driver = Command::new(chromedriver)
            .arg("--port=0")
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver starts");
        let mut lines = BufReader::new(driver.stdout.take().unwrap()).lines();
        let port: u16 = loop {
            let line = lines
                .next()
                .expect("chromedriver exited before naming its port")
                .unwrap();
            if let Some(rest) = line.split("started successfully on port ").nth(1) {
                break rest.trim().trim_end_matches('.').parse().unwrap();
            }
        };
        // Drained so that chromedriver never blocks on a full pipe.
        std::thread::spawn(move || lines.for_each(drop));
        let addr = SocketAddr::from(([127, 0, 0, 1], port));
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": chromium,
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu",
                         "--disable-dev-shm-usage", "--window-size=1280,2400"],
            },
        }}});
        let (s, v) = webdriver(addr, "POST", "/session", caps.to_string().as_bytes());
        assert_eq!(s, 200, "new WebDriver session: {v}");
        let session = v["value"]["sessionId"].as_str().unwrap().to_string();
        Browser {
            driver,
            addr,
            session,
        }
    }

    fn cmd(&self, method: &str, path: &str, body: Value) -> Value {
        let body = if method == "GET" {
            Vec::new()
        } else {
            body.to_string().into_bytes()
        };
        let (s, v) = webdriver(
            self.addr,
            method,
            &format!("/session/{}{path}", self.session),
            &body,
        );
        assert_eq!(s, 200, "WebDriver {method} {path}: {v}");
        v["value"].clone()
    }

    fn goto(&self, url: &str) {
        self.cmd("POST", "/url", json!({ "url": url }));
    }

    fn js(&self, script: &str) -> Value {
        self.cmd(
            "POST",
            "/execute/sync",
            json!({ "script": script, "args": [] }),
        )
    }

    /// A script whose last argument is its callback (a promise's result).
    fn js_async(&self, script: &str) -> Value {
        self.cmd(
            "POST",
            "/execute/async",
            json!({ "script": script, "args": [] }),
        )
    }

    fn find(&self, css: &str) -> String {
        let v = self.cmd(
            "POST",
            "/element",
            json!({"using": "css selector", "value": css}),
        );
        v[ELEMENT]
            .as_str()
            .unwrap_or_else(|| panic!("no element `{css}`: {v}"))
            .to_string()
    }

    /// A real click: WebDriver moves the pointer to the element and presses. An element the
    /// page replaced between finding and clicking (a live page redraws) is found again.
    fn click(&self, css: &str) {
        for _ in 0..5 {
            let e = self.find(css);
            let (s, v) = webdriver(
                self.addr,
                "POST",
                &format!("/session/{}/element/{e}/click", self.session),
                b"{}",
            );
            if s == 200 {
                return;
            }
            assert_eq!(
                v["value"]["error"], "stale element reference",
                "click {css}: {v}"
            );
        }
        panic!("`{css}` kept being replaced");
    }

    fn type_into(&self, css: &str, text: &str) {
        let e = self.find(css);
        self.cmd(
            "POST",
            &format!("/element/{e}/value"),
            json!({ "text": text }),
        );
    }

    fn text(&self, css: &str) -> String {
        let e = self.find(css);
        self.cmd("GET", &format!("/element/{e}/text"), Value::Null)
            .as_str()
            .unwrap()
            .to_string()
    }

    fn press_tab(&self) {
        self.cmd(
            "POST",
            "/actions",
            json!({"actions": [{"type": "key", "id": "keyboard", "actions": [
                {"type": "keyDown", "value": "\u{E004}"}, {"type": "keyUp", "value": "\u{E004}"}
            ]}]}),
        );
    }

    /// Polls `expr` (a JavaScript expression) until it is truthy and returns it; past 60 s
    /// the test fails, naming `what` (the deadline never lets a test pass).
    fn wait(&self, what: &str, expr: &str) -> Value {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let v = self.js(&format!("return ({expr});"));
            let truthy = match &v {
                Value::Null => false,
                Value::Bool(b) => *b,
                Value::Number(n) => n.as_f64() != Some(0.0),
                Value::String(s) => !s.is_empty(),
                _ => true,
            };
            if truthy {
                return v;
            }
            assert!(
                Instant::now() < deadline,
                "timed out waiting until {what} (last: {v})"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn screenshot(&self, path: &std::path::Path) {
        let b64 = self.cmd("GET", "/screenshot", Value::Null);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, base64_decode(b64.as_str().unwrap())).unwrap();
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let (addr, path) = (self.addr, format!("/session/{}", self.session));
        let _ = std::panic::catch_unwind(move || webdriver(addr, "DELETE", &path, b""));
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// One WebDriver exchange: chromedriver keeps connections open whatever the request says, so
/// the answer is read to its `Content-Length`, not to the connection's end.
fn webdriver(addr: SocketAddr, method: &str, path: &str, body: &[u8]) -> (u16, Value) {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    let head = format!(
        "{method} {path} HTTP/1.1\r\nhost: {addr}\r\ncontent-type: application/json\r\n\
         content-length: {}\r\nconnection: close\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).unwrap();
    s.write_all(body).unwrap();
    let mut resp = Vec::new();
    let mut chunk = [0u8; 65536];
    let (split, length) = loop {
        let n = s.read(&mut chunk).unwrap();
        assert!(
            n > 0,
            "chromedriver closed before answering {method} {path}"
        );
        resp.extend_from_slice(&chunk[..n]);
        if let Some(split) = resp.windows(4).position(|w| w == b"\r\n\r\n") {
            let headers = String::from_utf8_lossy(&resp[..split]).to_ascii_lowercase();
            let length = headers
                .lines()
                .find_map(|l| l.strip_prefix("content-length:"))
                .and_then(|v| v.trim().parse::<usize>().ok())
                .expect("a Content-Length");
            break (split, length);
        }
    };
    while resp.len() < split + 4 + length {
        let n = s.read(&mut chunk).unwrap();
        assert!(
            n > 0,
            "chromedriver's answer to {method} {path} was cut short"
        );
        resp.extend_from_slice(&chunk[..n]);
    }
    let status = String::from_utf8_lossy(&resp[..split])
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap();
    let v = serde_json::from_slice(&resp[split + 4..split + 4 + length]).unwrap();
    (status, v)
}

fn base64_decode(s: &str) -> Vec<u8> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let clean: Vec<u8> = s.bytes().filter(|&c| c != b'=' && c != b'\n').collect();
    let mut out = Vec::with_capacity(clean.len() * 3 / 4);
    for chunk in clean.chunks(4) {
        let v: Vec<u32> = chunk.iter().map(|&c| value(c) as u32).collect();
        let n = v.iter().fold(0u32, |acc, &x| acc << 6 | x) << (6 * (4 - v.len()));
        out.extend_from_slice(&n.to_be_bytes()[1..v.len()]);
    }
    out
}

/// One station's HTTP call with its token: (status, body).
fn call(addr: SocketAddr, method: &str, path: &str, ct: &str, body: &[u8]) -> (u16, Value) {
    let auth = format!("Bearer {TOKEN_A}");
    http(
        addr,
        method,
        path,
        &[("authorization", &auth), ("content-type", ct)],
        body,
    )
    .unwrap()
}

fn create(addr: SocketAddr, station: &str, token: &str) -> String {
    let body = json!({"station": station, "vehicle": "VIN-DASH-1",
                      "radar": caltag::radar::RadarConfig::paper()});
    let auth = format!("Bearer {token}");
    let (s, v) = http(
        addr,
        "POST",
        "/v1/sessions",
        &[
            ("authorization", &auth),
            ("content-type", "application/json"),
        ],
        body.to_string().as_bytes(),
    )
    .unwrap();
    assert_eq!(s, 201, "{v}");
    v["id"].as_str().unwrap().to_string()
}

/// A person opens `/ui/sessions/{id}`, enters the token once, and watches nine placements
/// arrive: the positions map and the table fill position by position, the heatmap draws each
/// newest radar frame's region (from the event stream, not by polling), "Exclude" excludes
/// that correspondence in the store, "Solve" shows the verdict the API stored. The page is
/// keyboard-reachable, labelled and of sufficient contrast; a screenshot is written under
/// `target/dashboard/`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_follows_a_calibration_in_a_real_browser() {
    let dir = std::env::temp_dir().join(format!("caltag-dashboard-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut config = caltag::config::ServiceConfig {
        data_dir: dir.clone(),
        zenoh: caltag::config::ZenohConfig {
            enabled: false,
            ..Default::default()
        },
        ..Default::default()
    };
    config.tokens = [
        ("eol-1".to_string(), TOKEN_A.to_string()),
        ("eol-2".to_string(), TOKEN_B.to_string()),
    ]
    .into();
    let server = InProcess::start(config).await;
    let addr = server.http;
    let outcome = tokio::task::spawn_blocking(move || scenario(addr)).await;
    server.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
    outcome.unwrap();
}

fn scenario(addr: SocketAddr) {
    let id = create(addr, "eol-1", TOKEN_A);
    let other = create(addr, "eol-2", TOKEN_B);
    let b = Browser::start();
    b.goto(&format!("http://{addr}/ui/sessions/{id}"));
    // The token is asked for once and kept for the tab.
    b.wait(
        "the token form shows",
        "getComputedStyle(document.getElementById('token-form')).display !== 'none'",
    );
    eprintln!("dashboard: token form shown");
    b.type_into("#token", TOKEN_A);
    b.click("#token-form button");
    b.wait(
        "the event stream is subscribed",
        "document.getElementById('live').textContent.startsWith('Live')",
    );
    assert!(b.text("#title").contains(&id));
    assert!(b.text("#subtitle").contains("eol-1"));
    assert_eq!(
        b.js("return sessionStorage.getItem('caltag.token')"),
        TOKEN_A
    );
    let hidden = "getComputedStyle(document.getElementById('token-form')).display === 'none'";
    assert_eq!(
        b.js(&format!("return {hidden}")),
        true,
        "the token form stays"
    );

    let radar_pose = Pose2::new(-0.08, 0.12, 4f64.to_radians());
    let mut rsim = RadarSim::paper();
    rsim.pose = radar_pose;
    let lsim = LidarSim::default();
    let places = common::places(radar_pose);
    for (k, p) in places.iter().enumerate() {
        let scene = Scene::preset(SceneKind::Cluttered, Target::tag(p[0], p[1]))
            .facing([radar_pose.x, radar_pose.y]);
        let mut last_radar = 0;
        for f in 0..2 {
            let frame = rsim.simulate(&scene, 100 * k as u64 + f);
            let (s, v) = call(
                addr,
                "POST",
                &format!("/v1/sessions/{id}/radar?position={k}"),
                "application/x-npy",
                &caltag::formats::npy::write(&frame.to_npy()),
            );
            assert_eq!(s, 200, "{v}");
            last_radar = v["id"].as_i64().unwrap();
        }
        for f in 0..4 {
            let scan = lsim.simulate(&scene, 1000 * k as u64 + f);
            let (s, v) = call(
                addr,
                "POST",
                &format!("/v1/sessions/{id}/lidar?position={k}"),
                "application/x-pcd",
                &caltag::formats::pcd::write(
                    &scan.cloud.points,
                    None,
                    caltag::formats::pcd::Encoding::Binary,
                ),
            );
            assert!(
                s == 200 || v["error"]["code"] == "fiducial_not_found",
                "{v}"
            );
        }
        let n = k + 1;
        eprintln!("dashboard: placement {k} uploaded");
        b.wait(
            &format!("position {k} is on the map and in the table"),
            &format!(
                "document.querySelectorAll('#correspondences tbody tr').length === {n} \
                 && document.getElementById('positions').dataset.points === '{n}'"
            ),
        );
        b.wait(
            &format!("the heatmap shows radar detection {last_radar}"),
            &format!("document.getElementById('heatmap').dataset.drawn === '{last_radar}'"),
        );
    }
    // The heatmap is a picture, not a blank canvas: many colours, and the caption says what
    // was found.
    let colours = b.js("const c = document.getElementById('heatmap'); \
         const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; \
         const seen = new Set(); \
         for (let i = 0; i < d.length; i += 4) seen.add(d[i] << 16 | d[i+1] << 8 | d[i+2]); \
         return seen.size;");
    assert!(colours.as_u64().unwrap() > 50, "{colours} colours");
    assert!(b.text("#heatmap-caption").contains("upper harmonic found"));
    // Coverage: the grid shows the service's counts, and the advice is the sector it names.
    let (_, cov) = call(addr, "GET", &format!("/v1/sessions/{id}/coverage"), "", b"");
    let next = b.text("#next");
    let label = cov["next"]["label"]
        .as_str()
        .expect("a sector to fill next");
    assert!(
        next.starts_with(&format!("Place the tag here next: {label}")),
        "{next} vs {cov}"
    );
    let shown = b.js(
        "return [...document.querySelectorAll('#coverage td[title]')].map((td) => [td.title, parseInt(td.textContent)]);",
    );
    let mut shown: Vec<(String, u64)> = shown
        .as_array()
        .unwrap()
        .iter()
        .map(|v| (v[0].as_str().unwrap().into(), v[1].as_u64().unwrap()))
        .collect();
    let mut want: Vec<(String, u64)> = cov["sectors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["label"].as_str().unwrap().into(),
                s["count"].as_u64().unwrap(),
            )
        })
        .collect();
    shown.sort();
    want.sort();
    assert_eq!(shown, want);
    assert_eq!(want.iter().map(|w| w.1).sum::<u64>(), 9);

    eprintln!("dashboard: nine placements shown");
    // Solve: the verdict shown is the solution the API stored.
    b.click("#solve");
    b.wait(
        "the verdict appears",
        "/^(PASS|FAIL)/.test(document.getElementById('verdict').textContent)",
    );
    let (_, sol) = call(
        addr,
        "GET",
        &format!("/v1/sessions/{id}/extrinsics"),
        "",
        b"",
    );
    let verdict = b.text("#verdict");
    let word = if sol["verdict"]["pass"] == true {
        "PASS"
    } else {
        "FAIL"
    };
    assert!(verdict.starts_with(word), "{verdict} vs {}", sol["verdict"]);
    assert!(
        verdict.contains(&format!("solution {}", sol["solution_id"])),
        "{verdict}"
    );
    assert!(verdict.contains("over 9 pairs"), "{verdict}");
    let checks = b.js("return document.querySelectorAll('#checks tbody tr').length");
    assert_eq!(
        checks.as_u64().unwrap() as usize,
        sol["verdict"]["checks"].as_array().unwrap().len()
    );
    b.wait(
        "the residual arrows are drawn",
        "document.getElementById('positions').dataset.arrows === '9'",
    );

    // Exclude position 4 by its button: the store says so, and the next solve leaves it out.
    b.click("button[aria-label='Exclude position 4 tag 0']");
    b.wait(
        "position 4 shows as excluded",
        "document.querySelector(\"#correspondences tr[data-position='4']\").classList.contains('excluded')",
    );
    let (_, corr) = call(
        addr,
        "GET",
        &format!("/v1/sessions/{id}/correspondences"),
        "",
        b"",
    );
    let excluded: Vec<i64> = corr
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["excluded"] == true)
        .map(|c| c["position"].as_i64().unwrap())
        .collect();
    assert_eq!(excluded, [4]);
    b.click("#solve");
    let first = sol["solution_id"].as_i64().unwrap();
    b.wait(
        "the second solve's verdict",
        &format!(
            "document.getElementById('verdict').textContent.includes('solution {}')",
            first + 1
        ),
    );
    assert!(b.text("#verdict").contains("over 8 pairs"));

    // Every export downloads with the tab's token.
    let statuses = b.js_async(
        "const done = arguments[arguments.length - 1]; \
         const auth = {Authorization: 'Bearer ' + sessionStorage.getItem('caltag.token')}; \
         Promise.all([...document.querySelectorAll('#downloads a')].map( \
           (a) => fetch(a.href, {headers: auth}).then((r) => r.status))).then(done);",
    );
    assert_eq!(statuses, json!([200, 200, 200, 200, 200, 200]));

    // Accessibility: every control is labelled, the keyboard reaches Solve and the buttons
    // with a visible focus ring, and text contrast is at least 4.5:1 (WCAG AA).
    let unlabelled = b.js(
        "return [...document.querySelectorAll('input, select')].filter((e) => !e.labels || !e.labels.length).length \
         + [...document.querySelectorAll('button')].filter((e) => !(e.getAttribute('aria-label') || e.textContent.trim())).length \
         + [...document.querySelectorAll('canvas')].filter((e) => !e.getAttribute('aria-label')).length;",
    );
    assert_eq!(unlabelled, 0);
    b.js("document.activeElement.blur(); window.scrollTo(0, 0);");
    let mut reached = Vec::new();
    for _ in 0..40 {
        b.press_tab();
        let v = b.js(
            "const e = document.activeElement; const s = getComputedStyle(e); \
             return [e.id || e.getAttribute('aria-label') || e.tagName, s.outlineStyle, s.outlineWidth];",
        );
        let name = v[0].as_str().unwrap().to_string();
        if name == "solve" || name.starts_with("Exclude") || name.starts_with("Include") {
            assert_ne!(v[1], "none", "{name} has no focus outline");
        }
        reached.push(name);
    }
    assert!(reached.iter().any(|n| n == "solve"), "{reached:?}");
    assert!(
        reached
            .iter()
            .any(|n| n.starts_with("Exclude") || n.starts_with("Include")),
        "{reached:?}"
    );
    let worst = b.js(
        "const lum = (c) => { const v = c.match(/[\\d.]+/g).slice(0, 3).map(Number).map((x) => { x /= 255; \
           return x <= 0.03928 ? x / 12.92 : Math.pow((x + 0.055) / 1.055, 2.4); }); \
           return 0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2]; }; \
         const bg = (e) => { for (; e; e = e.parentElement) { const b = getComputedStyle(e).backgroundColor; \
           if (b !== 'rgba(0, 0, 0, 0)' && b !== 'transparent') return b; } return 'rgb(255, 255, 255)'; }; \
         let worst = 21; \
         for (const e of document.querySelectorAll('h1, h2, p, th, td, button, a, label, caption')) { \
           if (!e.textContent.trim()) continue; \
           const a = lum(getComputedStyle(e).color), b = lum(bg(e)); \
           worst = Math.min(worst, (Math.max(a, b) + 0.05) / (Math.min(a, b) + 0.05)); } \
         return worst;",
    );
    assert!(worst.as_f64().unwrap() >= 4.5, "contrast {worst}");

    // Entered once: nothing asked for it again.
    assert_eq!(
        b.js(&format!("return {hidden}")),
        true,
        "the token was asked again"
    );
    b.js("window.scrollTo(0, 0);");
    let shot =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/dashboard/session.png");
    b.screenshot(&shot);
    let png = std::fs::read(&shot).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");

    // The sessions page lists this station's sessions only.
    b.goto(&format!("http://{addr}/ui"));
    b.wait(
        "the sessions list",
        "document.querySelectorAll('#sessions tbody tr').length > 0",
    );
    let listed = b.text("#sessions tbody");
    assert!(listed.contains(&id), "{listed}");
    assert!(!listed.contains(&other), "{listed}");
    // Another station's session is refused on its page, saying why.
    b.goto(&format!("http://{addr}/ui/sessions/{other}"));
    let refused = b.wait(
        "the other station's session is refused",
        "document.getElementById('live').className === 'error' && document.getElementById('live').textContent",
    );
    assert!(refused.as_str().unwrap().contains("forbidden"), "{refused}");
}

/// A viewer's open event stream does not hold a graceful shutdown: the service ends the stream
/// as it stops accepting connections, and `run` returns.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_open_event_stream_ends_when_the_service_stops() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let dir = std::env::temp_dir().join(format!("caltag-dashboard-stop-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let server = InProcess::http_only(&dir).await;
    let addr = server.http;
    let body = json!({"station": "eol-1", "radar": caltag::radar::RadarConfig::paper()});
    let (s, v) = tokio::task::spawn_blocking(move || {
        http(
            addr,
            "POST",
            "/v1/sessions",
            &[("content-type", "application/json")],
            body.to_string().as_bytes(),
        )
        .unwrap()
    })
    .await
    .unwrap();
    assert_eq!(s, 201, "{v}");
    let id = v["id"].as_str().unwrap().to_string();
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    stream
        .write_all(
            format!("GET /v1/sessions/{id}/events HTTP/1.1\r\nhost: x\r\naccept: text/event-stream\r\n\r\n")
                .as_bytes(),
        )
        .await
        .unwrap();
    let mut seen = Vec::new();
    let mut chunk = [0u8; 4096];
    let deadline = Duration::from_secs(30);
    while !String::from_utf8_lossy(&seen).contains("event: ready") {
        let n = tokio::time::timeout(deadline, stream.read(&mut chunk))
            .await
            .expect("no `ready` event")
            .unwrap();
        assert!(n > 0, "closed before `ready`");
        seen.extend_from_slice(&chunk[..n]);
    }
    tokio::time::timeout(deadline, server.stop())
        .await
        .expect("shutdown waited on the open event stream");
    // The stream was ended by the service: reads reach its end, not a stall.
    loop {
        let n = tokio::time::timeout(deadline, stream.read(&mut chunk))
            .await
            .expect("the stream stayed open after shutdown")
            .unwrap_or(0);
        if n == 0 {
            break;
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
