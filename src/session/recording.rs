//! Offline calibration from a ROS 2 recording (rosbag2): MCAP files, the default storage since
//! ROS 2 Iron, read through the `mcap` crate's streaming reader (zstd and lz4 chunks), or
//! sqlite3 `.db3` files through the store's SQLite driver, row by row. Memory holds a record or
//! a chunk at a time, whatever the recording's size.
//!
//! Messages: LiDAR scans as `sensor_msgs/msg/PointCloud2`, timed by their header stamp; radar
//! cubes as `std_msgs/msg/Int16MultiArray` or `Float32MultiArray` with `layout.dim` labelled
//! `antennas`, `chirps`, `samples` (a last `iq` of size 2 for complex sampling), timed by their
//! log time. Each goes through the same session machinery as an upload (detection, LiDAR
//! dwells, pairing by stillness, the solve), on a store of its own in a temporary folder.

use crate::formats::cdr::{self, ArrayKind};
use crate::session::ingest::{self, ScanFormat, ScanLimits};
use crate::session::manager::{CreateSession, Manager, SessionError, SolutionView, UploadMeta};
use crate::session::pairing::Correspondence;
use crate::session::solve::SolveOverrides;
use crate::store::model::FrameMeta;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub const POINTCLOUD2: &str = "sensor_msgs/msg/PointCloud2";

/// One message of a recording.
#[derive(Debug, Clone)]
pub struct BagMessage {
    pub topic: String,
    pub type_name: String,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{path}: {message}")]
    Open { path: String, message: String },
    #[error("{file}: {message}")]
    Read { file: String, message: String },
    #[error("{0}")]
    Topics(String),
    #[error("topic {topic}, message {index} (log time {log_time_s:.6} s): {message}")]
    Message {
        topic: String,
        index: usize,
        log_time_s: f64,
        message: String,
    },
    #[error("{0}")]
    Session(#[from] SessionError),
}

/// The storage files of a recording, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Files {
    Mcap(Vec<PathBuf>),
    Sqlite(Vec<PathBuf>),
}

/// A rosbag2 folder or one `.mcap` / `.db3` file. A folder's `metadata.yaml` names its storage
/// and its files in order (paths relative to the folder, or, as ROS 2 Foxy wrote them, under
/// the folder's name); without one, the `.mcap` or `.db3` files are taken in rosbag2's split
/// order (`name_0`, `name_1`, … `name_10`, by the number before the extension).
pub fn files(path: &Path) -> Result<Files, RecordingError> {
    let open = |message: String| RecordingError::Open {
        path: path.display().to_string(),
        message,
    };
    let meta = std::fs::metadata(path).map_err(|e| open(e.to_string()))?;
    let ext = |p: &Path| {
        p.extension()
            .and_then(|e| e.to_str())
            .map(str::to_lowercase)
    };
    if meta.is_file() {
        return match ext(path).as_deref() {
            Some("mcap") => Ok(Files::Mcap(vec![path.to_path_buf()])),
            Some("db3") => Ok(Files::Sqlite(vec![path.to_path_buf()])),
            _ => Err(open(
                "not a recording: a rosbag2 folder, an .mcap or a .db3 file expected".into(),
            )),
        };
    }
    let metadata = path.join("metadata.yaml");
    if metadata.is_file() {
        return from_metadata(path, &metadata);
    }
    let mut mcap = Vec::new();
    let mut db3 = Vec::new();
    for entry in std::fs::read_dir(path).map_err(|e| open(e.to_string()))? {
        let p = entry.map_err(|e| open(e.to_string()))?.path();
        match ext(&p).as_deref() {
            Some("mcap") => mcap.push(p),
            Some("db3") => db3.push(p),
            _ => {}
        }
    }
    mcap.sort_by_key(|p| split_order(p));
    db3.sort_by_key(|p| split_order(p));
    match (mcap.is_empty(), db3.is_empty()) {
        (false, true) => Ok(Files::Mcap(mcap)),
        (true, false) => Ok(Files::Sqlite(db3)),
        (true, true) => Err(open(
            "no .mcap or .db3 file: not a rosbag2 recording".into(),
        )),
        (false, false) => Err(open(
            "both .mcap and .db3 files: one storage per recording".into(),
        )),
    }
}

/// rosbag2's split files sort by their number (`_10` after `_9`), then by name.
fn split_order(p: &Path) -> (String, u64, String) {
    let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
    let digits = stem.len() - stem.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    let (head, number) = stem.split_at(stem.len() - digits);
    (
        head.to_string(),
        number.parse().unwrap_or(0),
        p.to_string_lossy().into_owned(),
    )
}

#[derive(serde::Deserialize)]
struct Metadata {
    rosbag2_bagfile_information: BagInfo,
}

#[derive(serde::Deserialize)]
struct BagInfo {
    storage_identifier: String,
    #[serde(default)]
    relative_file_paths: Vec<String>,
}

/// Largest `metadata.yaml` read: a real one lists topics and files in a few KB.
const MAX_METADATA_BYTES: u64 = 4 << 20;

fn from_metadata(dir: &Path, metadata: &Path) -> Result<Files, RecordingError> {
    let bad = |message: String| RecordingError::Open {
        path: metadata.display().to_string(),
        message,
    };
    let size = std::fs::metadata(metadata)
        .map_err(|e| bad(e.to_string()))?
        .len();
    if size > MAX_METADATA_BYTES {
        return Err(bad(format!(
            "{size} bytes, over the {MAX_METADATA_BYTES}-byte limit for a metadata file"
        )));
    }
    let text = std::fs::read_to_string(metadata).map_err(|e| bad(e.to_string()))?;
    let info = yaml_serde::from_str::<Metadata>(&text)
        .map_err(|e| bad(format!("not rosbag2 metadata: {e}")))?
        .rosbag2_bagfile_information;
    let (wrap, ext): (fn(Vec<PathBuf>) -> Files, &str) = match info.storage_identifier.as_str() {
        "mcap" => (Files::Mcap, "mcap"),
        "sqlite3" => (Files::Sqlite, "db3"),
        other => {
            return Err(bad(format!(
                "storage `{other}`: only mcap and sqlite3 recordings are read"
            )));
        }
    };
    let mut paths = Vec::new();
    for rel in &info.relative_file_paths {
        let rel_path = Path::new(rel);
        if rel_path.is_absolute()
            || rel_path
                .components()
                .any(|c| matches!(c, std::path::Component::ParentDir))
        {
            return Err(bad(format!(
                "file `{rel}` is outside the recording's folder"
            )));
        }
        let here = dir.join(rel_path);
        let by_name = rel_path.file_name().map(|n| dir.join(n));
        let found = [Some(here), by_name]
            .into_iter()
            .flatten()
            .find(|p| p.is_file())
            .ok_or_else(|| bad(format!("lists `{rel}`, which is not in the folder")))?;
        if found.extension().and_then(|e| e.to_str()) != Some(ext) {
            return Err(bad(format!(
                "lists `{rel}` for {} storage, which is not a .{ext} file",
                info.storage_identifier
            )));
        }
        paths.push(found);
    }
    if paths.is_empty() {
        return Err(bad("lists no storage files (relative_file_paths)".into()));
    }
    Ok(wrap(paths))
}

/// The recording's messages in storage order, through a channel two deep: the reader runs on
/// a blocking thread (MCAP) or a task (SQLite) and waits while the consumer works.
pub fn stream(files: Files) -> tokio::sync::mpsc::Receiver<Result<BagMessage, RecordingError>> {
    let (tx, rx) = tokio::sync::mpsc::channel(2);
    match files {
        Files::Mcap(paths) => {
            tokio::task::spawn_blocking(move || {
                for p in paths {
                    if let Err(e) = read_mcap(&p, &tx) {
                        let _ = tx.blocking_send(Err(e));
                        return;
                    }
                }
            });
        }
        Files::Sqlite(paths) => {
            tokio::spawn(async move {
                for p in paths {
                    if let Err(e) = read_sqlite(&p, &tx).await {
                        let _ = tx.send(Err(e)).await;
                        return;
                    }
                }
            });
        }
    }
    rx
}

type Sender = tokio::sync::mpsc::Sender<Result<BagMessage, RecordingError>>;

fn read_mcap(path: &Path, tx: &Sender) -> Result<(), RecordingError> {
    let read = |message: String| RecordingError::Read {
        file: path.display().to_string(),
        message,
    };
    let file = std::fs::File::open(path).map_err(|e| read(e.to_string()))?;
    for m in mcap::io::MessageReader::new(std::io::BufReader::new(file)) {
        let m = m.map_err(|e| read(format!("{e} (truncated or not MCAP?)")))?;
        let type_name = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        let msg = BagMessage {
            topic: m.channel.topic.clone(),
            type_name,
            log_time_ns: m.log_time,
            data: m.data.into_owned(),
        };
        if tx.blocking_send(Ok(msg)).is_err() {
            return Ok(());
        }
    }
    Ok(())
}

async fn read_sqlite(path: &Path, tx: &Sender) -> Result<(), RecordingError> {
    use sqlx::Row;
    let read = |message: String| RecordingError::Read {
        file: path.display().to_string(),
        message,
    };
    let mut conn = sqlite_open(path).await.map_err(|e| read(e.to_string()))?;
    let mut rows = sqlx::query(
        "SELECT topics.name, topics.type, messages.timestamp, messages.data
         FROM messages JOIN topics ON topics.id = messages.topic_id
         ORDER BY messages.timestamp, messages.id",
    )
    .fetch(&mut conn);
    while let Some(row) = std::future::poll_fn(|cx| rows.as_mut().poll_next(cx)).await {
        let row =
            row.map_err(|e| read(format!("{e} (truncated or not a rosbag2 sqlite3 file?)")))?;
        let t: i64 = row.get(2);
        let msg = BagMessage {
            topic: row.get(0),
            type_name: row.get(1),
            log_time_ns: t.max(0) as u64,
            data: row.get(3),
        };
        if tx.send(Ok(msg)).await.is_err() {
            break;
        }
    }
    Ok(())
}

/// What to calibrate with, besides the recording.
#[derive(Debug, Clone)]
pub struct Calibrate {
    pub radar: crate::radar::RadarConfig,
    pub lidar: crate::lidar::LidarConfig,
    pub radar_topic: Option<String>,
    pub lidar_topic: Option<String>,
    pub solve: SolveOverrides,
    /// Largest scan, in bytes (as the service's body limit bounds an upload's).
    pub max_message_bytes: usize,
}

/// The topics used, and how many messages each had.
#[derive(Debug, Clone, Serialize)]
pub struct TopicUse {
    pub topic: String,
    pub type_name: String,
    pub messages: usize,
}

/// What `caltag calibrate` prints.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrateReport {
    pub radar_topic: TopicUse,
    pub lidar_topic: TopicUse,
    /// Every topic of the recording, with its type and message count.
    pub topics: Vec<TopicUse>,
    /// The positions found by stillness, with the frames and scans each used.
    pub positions: Vec<Correspondence>,
    pub solution: SolutionView,
}

/// Topic → (type, messages). From what the storage keeps: MCAP's summary section (its
/// channels and statistics, read from the file's end), sqlite3's topics table counted in SQL;
/// only a recording without them (an MCAP written without a summary, or cut short) is read
/// through once, which also finds a damaged file before any work is done.
pub async fn topics(files: &Files) -> Result<BTreeMap<String, (String, usize)>, RecordingError> {
    let summarised = match files {
        Files::Mcap(paths) => {
            let paths = paths.clone();
            tokio::task::spawn_blocking(move || {
                let mut out = BTreeMap::new();
                for p in &paths {
                    mcap_summary_topics(p, &mut out)?;
                }
                Some(out)
            })
            .await
            .ok()
            .flatten()
        }
        Files::Sqlite(paths) => {
            let mut out = BTreeMap::new();
            for p in paths {
                sqlite_topics(p, &mut out).await?;
            }
            Some(out)
        }
    };
    if let Some(out) = summarised {
        return Ok(out);
    }
    let mut rx = stream(files.clone());
    let mut out: BTreeMap<String, (String, usize)> = BTreeMap::new();
    while let Some(m) = rx.recv().await {
        let m = m?;
        out.entry(m.topic).or_insert_with(|| (m.type_name, 0)).1 += 1;
    }
    Ok(out)
}

/// Largest summary-section record read; a real summary's records are a few KB.
const MAX_SUMMARY_RECORD_BYTES: usize = 16 << 20;

/// Adds one MCAP file's topics from its summary section; `None` when it has none, or no
/// message statistics, or cannot be read.
fn mcap_summary_topics(path: &Path, out: &mut BTreeMap<String, (String, usize)>) -> Option<()> {
    use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    use std::io::{Read, Seek};
    let mut file = std::fs::File::open(path).ok()?;
    let size = file.metadata().ok()?.len();
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(size)
            .with_record_length_limit(MAX_SUMMARY_RECORD_BYTES),
    );
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).ok()?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                reader.notify_seeked(file.seek(to).ok()?);
            }
        }
    }
    let summary = reader.finish()?;
    let stats = summary.stats?;
    for (id, channel) in &summary.channels {
        let type_name = channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        let n = stats.channel_message_counts.get(id).copied().unwrap_or(0) as usize;
        let e = out
            .entry(channel.topic.clone())
            .or_insert_with(|| (type_name, 0));
        e.1 += n;
    }
    Some(())
}

/// Adds one rosbag2 sqlite3 file's topics and message counts.
async fn sqlite_topics(
    path: &Path,
    out: &mut BTreeMap<String, (String, usize)>,
) -> Result<(), RecordingError> {
    use sqlx::Row;
    let read = |message: String| RecordingError::Read {
        file: path.display().to_string(),
        message,
    };
    let mut conn = sqlite_open(path).await.map_err(|e| read(e.to_string()))?;
    let rows = sqlx::query(
        "SELECT topics.name, topics.type, COUNT(messages.id)
         FROM topics LEFT JOIN messages ON messages.topic_id = topics.id
         GROUP BY topics.id ORDER BY topics.name",
    )
    .fetch_all(&mut conn)
    .await
    .map_err(|e| read(format!("{e} (truncated or not a rosbag2 sqlite3 file?)")))?;
    for row in rows {
        let (topic, type_name, n): (String, String, i64) = (row.get(0), row.get(1), row.get(2));
        out.entry(topic).or_insert_with(|| (type_name, 0)).1 += n.max(0) as usize;
    }
    Ok(())
}

async fn sqlite_open(path: &Path) -> Result<sqlx::SqliteConnection, sqlx::Error> {
    let options = sqlx::sqlite::SqliteConnectOptions::new()
        .filename(path)
        .read_only(true);
    sqlx::ConnectOptions::connect(&options).await
}

/// The topic of `what` among `topics`: the one given (it must exist and have a type `ok`
/// accepts), else the only one of such a type.
pub(crate) fn choose(
    topics: &BTreeMap<String, (String, usize)>,
    given: Option<&str>,
    what: &str,
    ok: impl Fn(&str) -> bool,
    types: &str,
) -> Result<TopicUse, RecordingError> {
    let listing = || {
        topics
            .iter()
            .map(|(t, (ty, n))| format!("{t} ({ty}, {n})"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some(t) = given {
        return match topics.get(t) {
            Some((ty, n)) if ok(ty) => Ok(TopicUse {
                topic: t.into(),
                type_name: ty.clone(),
                messages: *n,
            }),
            Some((ty, _)) => Err(RecordingError::Topics(format!(
                "{what} topic {t} is {ty}, not {types}"
            ))),
            None => Err(RecordingError::Topics(format!(
                "no {what} topic {t} in the recording; its topics: {}",
                listing()
            ))),
        };
    }
    let found: Vec<(&String, &(String, usize))> =
        topics.iter().filter(|(_, (ty, _))| ok(ty)).collect();
    match found.as_slice() {
        [(t, (ty, n))] => Ok(TopicUse {
            topic: (*t).clone(),
            type_name: ty.clone(),
            messages: *n,
        }),
        [] => Err(RecordingError::Topics(format!(
            "no {what} topic ({types}) in the recording; its topics: {}",
            listing()
        ))),
        _ => Err(RecordingError::Topics(format!(
            "several {what} topics ({types}): {}; name one with --{what}-topic",
            found
                .iter()
                .map(|(t, _)| t.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ))),
    }
}

/// The radar and LiDAR topics of a recording, and each message's index on its topic.
pub(crate) struct Picked {
    pub radar: TopicUse,
    pub lidar: TopicUse,
    pub kind: ArrayKind,
    seen: BTreeMap<String, usize>,
}

impl Picked {
    pub(crate) fn new(
        all: &BTreeMap<String, (String, usize)>,
        radar_topic: Option<&str>,
        lidar_topic: Option<&str>,
    ) -> Result<Picked, RecordingError> {
        let radar = choose(
            all,
            radar_topic,
            "radar",
            |t| ArrayKind::of_type(t).is_some(),
            "std_msgs/msg/Int16MultiArray or Float32MultiArray",
        )?;
        let lidar = choose(
            all,
            lidar_topic,
            "lidar",
            |t| t == POINTCLOUD2 || t == "sensor_msgs/PointCloud2",
            POINTCLOUD2,
        )?;
        let kind = ArrayKind::of_type(&radar.type_name).expect("checked by choose");
        Ok(Picked {
            radar,
            lidar,
            kind,
            seen: BTreeMap::new(),
        })
    }

    /// `Some((is_radar, index on its topic))` for a message of the two topics.
    pub(crate) fn classify(&mut self, m: &BagMessage) -> Option<(bool, usize)> {
        let is_radar = m.topic == self.radar.topic;
        if !is_radar && m.topic != self.lidar.topic {
            return None;
        }
        let e = self.seen.entry(m.topic.clone()).or_default();
        *e += 1;
        Some((is_radar, *e - 1))
    }

    pub(crate) fn total(&self) -> usize {
        self.radar.messages + self.lidar.messages
    }
}

/// An error about message `index` of `topic`, logged at `log_time_ns`.
pub(crate) fn message_error(
    topic: &str,
    log_time_ns: u64,
    index: usize,
    message: String,
) -> RecordingError {
    RecordingError::Message {
        topic: topic.to_string(),
        index,
        log_time_s: log_time_ns as f64 * 1e-9,
        message,
    }
}

/// Calibrates from the recording at `path`: topics found (or checked), every radar and LiDAR
/// message detected into a session of a store in `scratch`, positions paired by stillness,
/// solved. `progress` is called with the messages handled so far and the total.
pub async fn calibrate(
    path: &Path,
    c: &Calibrate,
    scratch: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<CalibrateReport, RecordingError> {
    let files = files(path)?;
    let all = topics(&files).await?;
    let mut picked = Picked::new(&all, c.radar_topic.as_deref(), c.lidar_topic.as_deref())?;
    let store = crate::store::sqlite::SqliteStore::open(scratch)
        .await
        .map_err(SessionError::from)?;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let manager = Manager::new(Arc::new(store), threads);
    let session = manager
        .create(CreateSession {
            lidar: c.lidar.clone(),
            ..CreateSession::new("recording", c.radar.clone())
        })
        .await?;
    let total = picked.total();
    let limits = ScanLimits::for_body_limit(c.max_message_bytes);
    let mut rx = stream(files);
    let mut done = 0usize;
    while let Some(m) = rx.recv().await {
        let m = m?;
        let Some((is_radar, i)) = picked.classify(&m) else {
            continue;
        };
        let log_time_s = m.log_time_ns as f64 * 1e-9;
        let fail = |message: String| message_error(&m.topic, m.log_time_ns, i, message);
        let bytes = m.data.len() as u64;
        if is_radar {
            let array = cdr::decode_multiarray(&m.data, picked.kind)
                .and_then(|a| a.to_cube_array())
                .map_err(|e| fail(e.to_string()))?;
            let want = c.radar.cube_shape();
            if array.shape != want {
                return Err(fail(format!(
                    "a cube of {:?} (antennas, chirps, samples), but the radar config has {want:?}",
                    array.shape
                )));
            }
            let frame = FrameMeta {
                bytes,
                media_type: picked.radar.type_name.clone(),
                dtype: Some(array.data.dtype_name().to_string()),
                shape: array.shape.clone(),
            };
            let meta = UploadMeta {
                timestamp_s: Some(log_time_s),
                ..Default::default()
            };
            manager
                .record_radar(&session, array, frame, &meta)
                .await
                .map_err(|e| fail(e.to_string()))?;
        } else {
            let stamp = cdr::decode_pointcloud2(&m.data)
                .map(|p| p.stamp_sec as f64 + p.stamp_nanosec as f64 * 1e-9)
                .map_err(|e| fail(e.to_string()))?;
            let data = m.data;
            let (cloud, frame) = manager
                .run_dsp(move || ingest::decode_scan(&data, ScanFormat::PointCloud2Cdr, limits))
                .await?
                .map_err(|e| fail(e.to_string()))?;
            let meta = UploadMeta {
                timestamp_s: Some(stamp),
                ..Default::default()
            };
            manager
                .record_lidar(&session, cloud, frame, &meta)
                .await
                .map_err(|e| fail(e.to_string()))?;
        }
        done += 1;
        progress(done, total);
    }
    let positions = manager.correspondences(&session).await?;
    let solution = manager.solve(&session, &c.solve).await?;
    let topics = all
        .into_iter()
        .map(|(topic, (type_name, messages))| TopicUse {
            topic,
            type_name,
            messages,
        })
        .collect();
    manager.close();
    Ok(CalibrateReport {
        radar_topic: picked.radar,
        lidar_topic: picked.lidar,
        topics,
        positions,
        solution,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An MCAP of `n` messages on each (topic, type, n), with or without message statistics.
    fn small_mcap(path: &Path, channels: &[(&str, &str, usize)], statistics: bool) {
        let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
        let mut w = mcap::WriteOptions::new()
            .emit_statistics(statistics)
            .create(file)
            .unwrap();
        let mut seq = 0;
        for &(topic, ty, n) in channels {
            let schema = w.add_schema(ty, "ros2msg", b"").unwrap();
            let c = w
                .add_channel(schema, topic, "cdr", &Default::default())
                .unwrap();
            for _ in 0..n {
                let header = mcap::records::MessageHeader {
                    channel_id: c,
                    sequence: seq,
                    log_time: seq as u64,
                    publish_time: seq as u64,
                };
                w.write_to_known_channel(&header, &[0, 1, 0, 0]).unwrap();
                seq += 1;
            }
        }
        w.finish().unwrap();
    }

    #[test]
    fn topics_come_from_the_mcap_summary_or_else_from_a_pass() {
        let dir = std::env::temp_dir().join(format!("caltag-summary-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let (with, without) = (dir.join("a.mcap"), dir.join("b.mcap"));
        let int16 = "std_msgs/msg/Int16MultiArray";
        let channels = [("/t0", int16, 3), ("/t1", int16, 5)];
        small_mcap(&with, &channels, true);
        small_mcap(&without, &channels, false);
        let want: BTreeMap<String, (String, usize)> = [("/t0", 3), ("/t1", 5)]
            .into_iter()
            .map(|(t, n)| (t.to_string(), ("std_msgs/msg/Int16MultiArray".into(), n)))
            .collect();
        let mut got = BTreeMap::new();
        assert_eq!(mcap_summary_topics(&with, &mut got), Some(()));
        assert_eq!(got, want);
        assert_eq!(mcap_summary_topics(&without, &mut BTreeMap::new()), None);
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        for p in [&with, &without] {
            let t = rt.block_on(topics(&Files::Mcap(vec![p.clone()]))).unwrap();
            assert_eq!(t, want, "{}", p.display());
        }
        // Cut short: no summary, and the pass names the damage.
        let bytes = std::fs::read(&with).unwrap();
        std::fs::write(&with, &bytes[..bytes.len() / 2]).unwrap();
        assert_eq!(mcap_summary_topics(&with, &mut BTreeMap::new()), None);
        let e = rt.block_on(topics(&Files::Mcap(vec![with.clone()])));
        assert!(e.unwrap_err().to_string().contains("truncated"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn recordings_are_folders_of_one_storage_or_single_files() {
        let dir = std::env::temp_dir().join(format!("caltag-rec-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        assert!(
            files(&dir)
                .unwrap_err()
                .to_string()
                .contains("no .mcap or .db3")
        );
        for k in [10, 2, 0, 1] {
            std::fs::write(dir.join(format!("b_{k}.mcap")), b"").unwrap();
        }
        let split = |ks: &[u32]| -> Vec<PathBuf> {
            ks.iter().map(|k| dir.join(format!("b_{k}.mcap"))).collect()
        };
        assert_eq!(files(&dir).unwrap(), Files::Mcap(split(&[0, 1, 2, 10])));
        std::fs::write(dir.join("b_0.db3"), b"").unwrap();
        assert!(files(&dir).unwrap_err().to_string().contains("one storage"));
        for (name, want) in [
            ("b_0.db3", Files::Sqlite(vec![dir.join("b_0.db3")])),
            ("b_10.mcap", Files::Mcap(split(&[10]))),
        ] {
            assert_eq!(files(&dir.join(name)).unwrap(), want);
        }
        std::fs::write(dir.join("notes.txt"), b"").unwrap();
        assert!(
            files(&dir.join("notes.txt"))
                .unwrap_err()
                .to_string()
                .contains("not a recording")
        );
        assert!(files(&dir.join("missing")).is_err());

        // metadata.yaml decides: its storage and its order, Foxy's folder-prefixed paths too.
        let meta = |storage: &str, paths: &[&str]| {
            let list: String = paths.iter().map(|p| format!("\n    - {p}")).collect();
            std::fs::write(
                dir.join("metadata.yaml"),
                format!(
                    "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: {storage}\n  relative_file_paths:{list}\n  duration:\n    nanoseconds: 1\n"
                ),
            )
            .unwrap();
            files(&dir)
        };
        let folder = dir.file_name().unwrap().to_str().unwrap().to_string();
        assert_eq!(
            meta("mcap", &["b_2.mcap", &format!("{folder}/b_0.mcap")]).unwrap(),
            Files::Mcap(split(&[2, 0]))
        );
        assert_eq!(
            meta("sqlite3", &["b_0.db3"]).unwrap(),
            Files::Sqlite(vec![dir.join("b_0.db3")])
        );
        let err = |r: Result<Files, RecordingError>| r.unwrap_err().to_string();
        assert!(err(meta("mcap", &["b_7.mcap"])).contains("`b_7.mcap`, which is not in"));
        assert!(err(meta("mcap", &["../b_0.mcap"])).contains("outside"));
        assert!(err(meta("mcap", &["b_0.db3"])).contains("not a .mcap file"));
        assert!(err(meta("cdr_zstd", &["b_0.mcap"])).contains("storage `cdr_zstd`"));
        assert!(err(meta("mcap", &[])).contains("lists no storage files"));
        std::fs::write(dir.join("metadata.yaml"), b"[1, 2").unwrap();
        assert!(err(files(&dir)).contains("metadata.yaml: not rosbag2 metadata"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn listing(topics: &[(&str, &str, usize)]) -> BTreeMap<String, (String, usize)> {
        topics
            .iter()
            .map(|&(t, ty, n)| (t.to_string(), (ty.to_string(), n)))
            .collect()
    }

    #[test]
    fn the_topics_are_those_named_or_else_the_only_ones_of_their_types() {
        let mut all = listing(&[
            ("/radar/cube", "std_msgs/msg/Int16MultiArray", 41),
            // As ROS 2 Foxy named the type.
            ("/lidar/points", "sensor_msgs/PointCloud2", 20),
            ("/tf", "tf2_msgs/msg/TFMessage", 300),
        ]);
        let p = Picked::new(&all, None, None).unwrap();
        assert_eq!(
            (p.radar.topic.as_str(), p.radar.messages),
            ("/radar/cube", 41)
        );
        assert_eq!(
            (p.lidar.topic.as_str(), p.lidar.messages),
            ("/lidar/points", 20)
        );
        assert_eq!((p.kind, p.total()), (ArrayKind::Int16, 61));
        let e = |r: Result<Picked, RecordingError>| r.err().unwrap().to_string();
        let m = e(Picked::new(&all, None, Some("/tf")));
        assert!(
            m.contains("/tf is tf2_msgs/msg/TFMessage, not sensor_msgs/msg/PointCloud2"),
            "{m}"
        );
        let m = e(Picked::new(&all, Some("/radar/raw"), None));
        assert!(
            m.contains("no radar topic /radar/raw")
                && m.contains("/tf (tf2_msgs/msg/TFMessage, 300)"),
            "{m}"
        );
        // A second LiDAR: which one calibrates must be said.
        all.insert("/lidar/rear".into(), (POINTCLOUD2.into(), 20));
        let m = e(Picked::new(&all, None, None));
        assert!(
            m.contains("several lidar topics")
                && m.contains("/lidar/points, /lidar/rear")
                && m.contains("--lidar-topic"),
            "{m}"
        );
        let p = Picked::new(&all, None, Some("/lidar/rear")).unwrap();
        assert_eq!(
            (p.lidar.topic.as_str(), p.lidar.type_name.as_str()),
            ("/lidar/rear", POINTCLOUD2)
        );
        all.remove("/radar/cube");
        all.insert(
            "/radar/f32".into(),
            ("std_msgs/msg/Float32MultiArray".into(), 41),
        );
        assert_eq!(
            Picked::new(&all, None, Some("/lidar/rear")).unwrap().kind,
            ArrayKind::Float32
        );
        all.remove("/radar/f32");
        let m = e(Picked::new(&all, None, Some("/lidar/rear")));
        assert!(
            m.contains("no radar topic (std_msgs/msg/Int16MultiArray or Float32MultiArray)"),
            "{m}"
        );
    }

    #[test]
    fn each_message_is_numbered_on_its_own_topic() {
        let all = listing(&[
            ("/radar", "std_msgs/msg/Float32MultiArray", 2),
            ("/points", POINTCLOUD2, 3),
            ("/tf", "tf2_msgs/msg/TFMessage", 9),
        ]);
        let mut p = Picked::new(&all, None, None).unwrap();
        let got: Vec<Option<(bool, usize)>> =
            ["/points", "/tf", "/radar", "/points", "/radar", "/points"]
                .into_iter()
                .map(|topic| {
                    p.classify(&BagMessage {
                        topic: topic.into(),
                        type_name: all[topic].0.clone(),
                        log_time_ns: 0,
                        data: Vec::new(),
                    })
                })
                .collect();
        assert_eq!(
            got,
            [
                Some((false, 0)),
                None,
                Some((true, 0)),
                Some((false, 1)),
                Some((true, 1)),
                Some((false, 2))
            ]
        );
        let m =
            message_error("/points", 1_700_000_000_250_000_000, 2, "no points".into()).to_string();
        assert_eq!(
            m,
            "topic /points, message 2 (log time 1700000000.250000 s): no points"
        );
    }

    #[test]
    fn a_long_recording_s_splits_keep_their_order_and_its_metadata_is_bounded() {
        let dir = std::env::temp_dir().join(format!("caltag-splits-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // rosbag2's default names, split past a hundred files (a day at 1 GB a split).
        let name = |k: u32| dir.join(format!("rosbag2_2026_12_25-04_20_00_{k}.mcap"));
        for k in [100, 9, 20, 0] {
            std::fs::write(name(k), b"").unwrap();
        }
        let want = Files::Mcap([0, 9, 20, 100].into_iter().map(name).collect());
        assert_eq!(files(&dir).unwrap(), want);
        // A metadata.yaml of exactly the limit is read; one byte more is refused unread.
        let yaml = "rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths:\n    - rosbag2_2026_12_25-04_20_00_0.mcap\n#";
        let mut text = yaml.to_string() + &"x".repeat(MAX_METADATA_BYTES as usize - yaml.len());
        std::fs::write(dir.join("metadata.yaml"), &text).unwrap();
        assert_eq!(files(&dir).unwrap(), Files::Mcap(vec![name(0)]));
        text.push('x');
        std::fs::write(dir.join("metadata.yaml"), &text).unwrap();
        let e = files(&dir).unwrap_err().to_string();
        assert!(
            e.contains("4194305 bytes, over the 4194304-byte limit"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A rosbag2 sqlite3 file in rosbag2's layout (its `topics` and `messages` tables), with
    /// `messages` of (topic index, timestamp ns, data) in insertion order.
    async fn small_db3(path: &Path, topics: &[(&str, &str)], messages: &[(usize, i64, &[u8])]) {
        use sqlx::ConnectOptions;
        let mut c = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .connect()
            .await
            .unwrap();
        for ddl in [
            "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, \
             serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL)",
            "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, \
             timestamp INTEGER NOT NULL, data BLOB NOT NULL)",
        ] {
            sqlx::query(ddl).execute(&mut c).await.unwrap();
        }
        for (i, (name, ty)) in topics.iter().enumerate() {
            sqlx::query("INSERT INTO topics VALUES (?, ?, ?, 'cdr', '')")
                .bind(i as i64 + 1)
                .bind(*name)
                .bind(*ty)
                .execute(&mut c)
                .await
                .unwrap();
        }
        for (t, ts, data) in messages {
            sqlx::query("INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)")
                .bind(*t as i64 + 1)
                .bind(*ts)
                .bind(*data)
                .execute(&mut c)
                .await
                .unwrap();
        }
    }

    /// A recording split over two sqlite3 files: topics counted over both (one without
    /// messages kept at 0), messages streamed file by file, each in time order (a time before
    /// the epoch read as 0), and a damaged file named.
    #[tokio::test]
    async fn a_split_sqlite3_recording_counts_and_streams_every_file_s_messages() {
        let dir = std::env::temp_dir().join(format!("caltag-db3-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let (a, b) = (dir.join("bag_0.db3"), dir.join("bag_1.db3"));
        let (radar, idle) = ("std_msgs/msg/Int16MultiArray", "std_msgs/msg/String");
        small_db3(
            &a,
            &[("/radar", radar), ("/points", POINTCLOUD2), ("/idle", idle)],
            &[(0, 30, b"r1"), (1, 10, b"p1"), (0, -5, b"r0")],
        )
        .await;
        small_db3(
            &b,
            &[("/points", POINTCLOUD2), ("/radar", radar)],
            &[
                (0, 50, b"p2"),
                (1, 40, b"r2"),
                (0, 60, b"p3"),
                (0, 55, b"p4"),
            ],
        )
        .await;
        let files = Files::Sqlite(vec![a.clone(), b.clone()]);
        let want: BTreeMap<String, (String, usize)> = [
            ("/idle", idle, 0),
            ("/points", POINTCLOUD2, 4),
            ("/radar", radar, 3),
        ]
        .into_iter()
        .map(|(t, ty, n)| (t.to_string(), (ty.to_string(), n)))
        .collect();
        assert_eq!(topics(&files).await.unwrap(), want);
        let mut rx = stream(files.clone());
        let mut got = Vec::new();
        while let Some(m) = rx.recv().await {
            let m = m.unwrap();
            got.push((m.topic, m.type_name, m.log_time_ns, m.data));
        }
        let want: Vec<(String, String, u64, Vec<u8>)> = [
            ("/radar", radar, 0, "r0"),
            ("/points", POINTCLOUD2, 10, "p1"),
            ("/radar", radar, 30, "r1"),
            ("/radar", radar, 40, "r2"),
            ("/points", POINTCLOUD2, 50, "p2"),
            ("/points", POINTCLOUD2, 55, "p4"),
            ("/points", POINTCLOUD2, 60, "p3"),
        ]
        .into_iter()
        .map(|(t, ty, ns, d)| (t.into(), ty.into(), ns, d.as_bytes().to_vec()))
        .collect();
        assert_eq!(got, want);
        // The second file cut to its header: the first file's messages, then its error.
        let bytes = std::fs::read(&b).unwrap();
        std::fs::write(&b, &bytes[..100]).unwrap();
        for e in [topics(&files).await.unwrap_err(), {
            let mut rx = stream(files.clone());
            let mut n = 0;
            loop {
                match rx.recv().await.unwrap() {
                    Ok(_) => n += 1,
                    Err(e) => break (assert_eq!(n, 3), e).1,
                }
            }
        }] {
            match e {
                RecordingError::Read { file, .. } => assert_eq!(file, b.display().to_string()),
                other => panic!("{other}"),
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// `caltag calibrate --lidar-config` reaches the session: settings it refuses stop the run
    /// before any message is read, naming the field.
    #[tokio::test]
    async fn calibrate_runs_on_the_lidar_settings_given() {
        let dir = std::env::temp_dir().join(format!("caltag-cal-lidar-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.mcap");
        small_mcap(
            &path,
            &[
                ("/radar", "std_msgs/msg/Int16MultiArray", 1),
                ("/points", POINTCLOUD2, 1),
            ],
            true,
        );
        let c = Calibrate {
            radar: crate::radar::RadarConfig::paper(),
            lidar: crate::lidar::LidarConfig {
                fiducial_size_m: 2.5,
                ..Default::default()
            },
            radar_topic: None,
            lidar_topic: None,
            solve: SolveOverrides::default(),
            max_message_bytes: 1 << 20,
        };
        let e = calibrate(&path, &c, &dir.join("scratch"), &|_, _| {})
            .await
            .unwrap_err();
        match &e {
            RecordingError::Session(s) => {
                assert_eq!(
                    s.code(),
                    crate::session::error::ErrorCode::InvalidConfig,
                    "{e}"
                )
            }
            other => panic!("{other}"),
        }
        assert!(e.to_string().contains("`fiducial_size_m` 2.5 m"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
