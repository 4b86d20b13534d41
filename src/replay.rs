//! `caltag replay`: a recording sent into a live session, losslessly, as a client would send
//! it — over HTTP (each upload acknowledged, retried with its `Idempotency-Key`) or over Zenoh
//! (blocking congestion control, each detection awaited, republished on silence) — paced in
//! real time, N× or as fast as acknowledged. A client of the service, beside it.

use crate::formats::cdr;
use crate::session::recording::{Picked, RecordingError, files, message_error, stream, topics};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Where a replay sends the recording.
#[derive(Debug, Clone)]
pub enum Target {
    /// A session over HTTP: `base` as `http://host:port`, the session id, a bearer token.
    Http {
        base: String,
        session: String,
        token: Option<String>,
    },
    /// A session over Zenoh: the session to publish from, and the `P/<station>/<session>` key.
    Zenoh {
        session: zenoh::Session,
        key: String,
    },
}

/// How fast: the recording's own pace times `rate`, or as fast as acknowledged (`None`).
#[derive(Debug, Clone, Copy)]
pub struct Pace(pub Option<f64>);

/// What a replay did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ReplayReport {
    pub radar_topic: String,
    pub lidar_topic: String,
    /// Messages of the two topics sent and acknowledged (each once, retries included).
    pub sent: usize,
    pub acknowledged: usize,
    /// Sends beyond the first, after a failure or silence.
    pub retries: usize,
    /// Acknowledged answers by outcome (`found`, or the not-found or error code).
    pub outcomes: BTreeMap<String, usize>,
}

/// Most sends of one message before the replay gives up on it.
const MAX_ATTEMPTS: usize = 8;

/// Sends every radar and LiDAR message of the recording into a live session, losslessly: over
/// HTTP each upload is acknowledged (retried with its `Idempotency-Key` on a failure or a 503);
/// over Zenoh each is published with blocking congestion control and its detection awaited
/// (republished, same key, on silence). Paced by the messages' times.
pub async fn replay(
    path: &Path,
    target: &Target,
    radar_topic: Option<&str>,
    lidar_topic: Option<&str>,
    pace: Pace,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<ReplayReport, RecordingError> {
    let files = files(path)?;
    let all = topics(&files).await?;
    let mut picked = Picked::new(&all, radar_topic, lidar_topic)?;
    let total = picked.total();
    let mut report = ReplayReport {
        radar_topic: picked.radar.topic.clone(),
        lidar_topic: picked.lidar.topic.clone(),
        ..Default::default()
    };
    let detections = match target {
        Target::Zenoh { session, key } => Some(
            session
                .declare_subscriber(format!("{key}/detection/*"))
                .await
                .map_err(|e| RecordingError::Topics(format!("zenoh: {e}")))?,
        ),
        Target::Http { .. } => None,
    };
    let start = tokio::time::Instant::now();
    let mut first_ns = None;
    let mut rx = stream(files);
    while let Some(m) = rx.recv().await {
        let m = m?;
        let Some((is_radar, i)) = picked.classify(&m) else {
            continue;
        };
        let log_time_s = m.log_time_ns as f64 * 1e-9;
        let fail = |message: String| message_error(&m.topic, m.log_time_ns, i, message);
        if let Pace(Some(rate)) = pace {
            let t0 = *first_ns.get_or_insert(m.log_time_ns);
            let due = (m.log_time_ns.saturating_sub(t0)) as f64 * 1e-9 / rate;
            tokio::time::sleep_until(start + std::time::Duration::from_secs_f64(due)).await;
        }
        // The time the service pairs by: a scan's header stamp, a cube's log time.
        let (body, media, timestamp_s) = if is_radar {
            let array = cdr::decode_multiarray(&m.data, picked.kind)
                .and_then(|a| a.to_cube_array())
                .map_err(|e| fail(e.to_string()))?;
            (
                crate::formats::npy::write(&array),
                "application/x-npy",
                log_time_s,
            )
        } else {
            let p = cdr::decode_pointcloud2(&m.data).map_err(|e| fail(e.to_string()))?;
            let stamp = p.stamp_sec as f64 + p.stamp_nanosec as f64 * 1e-9;
            (m.data, "application/x-ros2-pointcloud2-cdr", stamp)
        };
        let sensor = if is_radar { "radar" } else { "lidar" };
        let key = format!(
            "replay-{}-{i}",
            m.topic.trim_start_matches('/').replace('/', "_")
        );
        report.sent += 1;
        let mut attempt = 0;
        let outcome = loop {
            attempt += 1;
            if attempt > MAX_ATTEMPTS {
                return Err(fail(format!("not acknowledged after {MAX_ATTEMPTS} sends")));
            }
            if attempt > 1 {
                report.retries += 1;
                tokio::time::sleep(std::time::Duration::from_millis(100 << attempt.min(6))).await;
            }
            let answer = match target {
                Target::Http {
                    base,
                    session,
                    token,
                } => {
                    let path = format!("/v1/sessions/{session}/{sensor}?timestamp={timestamp_s}");
                    http_post(base, &path, media, &key, token.as_deref(), &body).await
                }
                Target::Zenoh {
                    session,
                    key: prefix,
                } => {
                    zenoh_put(
                        session,
                        prefix,
                        sensor,
                        &key,
                        timestamp_s,
                        &body,
                        detections.as_ref().expect("declared for zenoh"),
                    )
                    .await
                }
            };
            match answer {
                Answer::Done(outcome) => break outcome,
                Answer::Retry => continue,
                Answer::Refused(message) => return Err(fail(message)),
            }
        };
        report.acknowledged += 1;
        *report.outcomes.entry(outcome).or_default() += 1;
        progress(report.sent, total);
    }
    Ok(report)
}

enum Answer {
    /// Acknowledged: `found`, a not-found reason, or an error code the service stored it with.
    Done(String),
    /// No answer, or the service unavailable: send again with the same key.
    Retry,
    /// Refused for what it is (a 4xx other than a detection's not-found): sending again
    /// cannot help.
    Refused(String),
}

/// One HTTP/1.1 POST on a connection of its own; 30 s to answer.
async fn http_post(
    base: &str,
    path: &str,
    media: &str,
    key: &str,
    token: Option<&str>,
    body: &[u8],
) -> Answer {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let Some(authority) = base.strip_prefix("http://") else {
        return Answer::Refused(format!("{base}: only http:// URLs"));
    };
    let authority = authority.trim_end_matches('/');
    let work = async {
        let mut conn = tokio::net::TcpStream::connect(authority).await?;
        let auth = token.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
        let head = format!(
            "POST {path} HTTP/1.1\r\nHost: {authority}\r\nContent-Type: {media}\r\n\
             Content-Length: {}\r\nIdempotency-Key: {key}\r\n{auth}Connection: close\r\n\r\n",
            body.len()
        );
        conn.write_all(head.as_bytes()).await?;
        conn.write_all(body).await?;
        let mut answer = Vec::new();
        conn.read_to_end(&mut answer).await?;
        Ok::<_, std::io::Error>(answer)
    };
    let answer = match tokio::time::timeout(std::time::Duration::from_secs(30), work).await {
        Ok(Ok(a)) => a,
        Ok(Err(_)) | Err(_) => return Answer::Retry,
    };
    let text = String::from_utf8_lossy(&answer);
    let status: u16 = text
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let body = text.split_once("\r\n\r\n").map_or("", |b| b.1);
    let json: serde_json::Value = serde_json::from_str(body.trim()).unwrap_or_default();
    match status {
        200 | 201 => Answer::Done(
            json["detail"]["status"]
                .as_str()
                .filter(|s| *s != "found")
                .and(json["detail"]["reason"].as_str())
                .unwrap_or("found")
                .to_string(),
        ),
        0 | 500..=599 => Answer::Retry,
        _ => match json["error"]["code"].as_str() {
            // A frame without the tag is stored and answered as such.
            Some(code @ ("fiducial_not_found" | "tag_not_found")) => Answer::Done(code.into()),
            Some(code) => Answer::Refused(format!(
                "{status} {code}: {}",
                json["error"]["message"].as_str().unwrap_or_default()
            )),
            None => Answer::Refused(format!("{status}: {}", body.trim())),
        },
    }
}

/// Publishes one upload (blocking congestion control, so the router never drops it) and waits
/// up to 5 s for its detection.
async fn zenoh_put(
    z: &zenoh::Session,
    prefix: &str,
    sensor: &str,
    key: &str,
    timestamp_s: f64,
    body: &[u8],
    detections: &zenoh::pubsub::Subscriber<
        zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>,
    >,
) -> Answer {
    let attachment = serde_json::json!({"timestamp": timestamp_s, "idempotency_key": key});
    let put = z
        .put(format!("{prefix}/{sensor}"), body.to_vec())
        .attachment(serde_json::to_vec(&attachment).unwrap_or_default())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .await;
    if put.is_err() {
        return Answer::Retry;
    }
    let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs(5);
    while let Ok(Ok(s)) = tokio::time::timeout_at(deadline, detections.recv_async()).await {
        let d: serde_json::Value =
            serde_json::from_slice(&s.payload().to_bytes()).unwrap_or_default();
        if d["timestamp_s"].as_f64() == Some(timestamp_s) && s.key_expr().as_str().ends_with(sensor)
        {
            let outcome = d["detail"]["reason"].as_str().unwrap_or("found");
            return Answer::Done(outcome.to_string());
        }
    }
    Answer::Retry
}
