//! Prometheus metrics shared by the HTTP and Zenoh doors.
//!
//! One process-wide recorder (the `metrics` facade is global); [`handle`] installs it on first
//! use. Should an embedding program have installed its own recorder first, ours stays detached
//! and `/metrics` shows nothing: the host's recorder gets the counts instead.

use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusHandle};
use std::sync::OnceLock;

/// Request latency buckets (s): a detection takes milliseconds, a 64 MiB upload much longer.
const LATENCY_BUCKETS: &[f64] = &[
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0,
];

pub fn handle() -> &'static PrometheusHandle {
    static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();
    HANDLE.get_or_init(|| {
        let builder = PrometheusBuilder::new()
            .set_buckets(LATENCY_BUCKETS)
            .expect("bucket list is not empty");
        let recorder = builder.build_recorder();
        let handle = recorder.handle();
        let _ = metrics::set_global_recorder(recorder);
        describe();
        handle
    })
}

/// The exposition text, after folding pending histogram samples in.
pub fn render() -> String {
    let h = handle();
    h.run_upkeep();
    h.render()
}

fn describe() {
    metrics::describe_counter!(
        "caltag_http_requests_total",
        "HTTP requests by method, route template and status"
    );
    metrics::describe_histogram!(
        "caltag_http_request_duration_seconds",
        metrics::Unit::Seconds,
        "HTTP request latency by route template"
    );
    metrics::describe_counter!(
        "caltag_detections_total",
        "Detections recorded, by sensor and outcome (found or the not-found reason)"
    );
    metrics::describe_gauge!(
        "caltag_dsp_queue_depth",
        "Detections and solves waiting for a DSP thread"
    );
    metrics::describe_gauge!(
        "caltag_dsp_in_flight",
        "Detections and solves running on the DSP threads"
    );
    metrics::describe_counter!(
        "caltag_zenoh_samples_total",
        "Frames and scans received over Zenoh, by sensor"
    );
    metrics::describe_counter!(
        "caltag_zenoh_dropped_total",
        "Zenoh frames dropped because their session's queue was full (oldest first)"
    );
    metrics::describe_counter!(
        "caltag_zenoh_errors_total",
        "Zenoh samples and queries refused, by error code"
    );
    metrics::describe_gauge!(
        "caltag_zenoh_stations_held",
        "Stations whose Zenoh key space this replica holds the lease of"
    );
    metrics::describe_counter!(
        "caltag_zenoh_leases_taken_total",
        "Station leases this replica took: a station's first traffic, or a lease another replica let expire or released"
    );
    metrics::describe_counter!(
        "caltag_zenoh_leases_lost_total",
        "Samples this replica processed for a station whose lease another replica had taken meanwhile (the write fenced off, the station given up)"
    );
    metrics::describe_counter!(
        "caltag_store_errors_total",
        "Store operations that failed (backend unreachable or a corrupt record)"
    );
}

pub fn request(method: &str, route: &str, status: u16, seconds: f64) {
    metrics::counter!("caltag_http_requests_total", "method" => method.to_string(), "route" => route.to_string(), "status" => status.to_string()).increment(1);
    metrics::histogram!("caltag_http_request_duration_seconds", "route" => route.to_string())
        .record(seconds);
}

pub fn detection(sensor: &'static str, outcome: &str) {
    metrics::counter!("caltag_detections_total", "sensor" => sensor, "outcome" => outcome.to_string()).increment(1);
}

pub fn store_error() {
    metrics::counter!("caltag_store_errors_total").increment(1);
}

/// Holds a gauge one higher for as long as it lives: a task in the DSP queue
/// ([`Gauge::queued`]) or on a DSP thread ([`Gauge::running`]).
pub struct Gauge(&'static str);

impl Gauge {
    fn enter(name: &'static str) -> Gauge {
        metrics::gauge!(name).increment(1.0);
        Gauge(name)
    }

    pub fn queued() -> Gauge {
        Gauge::enter("caltag_dsp_queue_depth")
    }

    pub fn running() -> Gauge {
        Gauge::enter("caltag_dsp_in_flight")
    }

    /// Uploads waiting for room in the in-flight body budget.
    pub fn body_waiting() -> Gauge {
        Gauge::enter("caltag_body_budget_waiting")
    }
}

impl Drop for Gauge {
    fn drop(&mut self) {
        metrics::gauge!(self.0).decrement(1.0);
    }
}

pub fn zenoh_sample(sensor: &'static str) {
    metrics::counter!("caltag_zenoh_samples_total", "sensor" => sensor).increment(1);
}

pub fn zenoh_dropped() {
    metrics::counter!("caltag_zenoh_dropped_total").increment(1);
}

pub fn zenoh_error(code: &str) {
    metrics::counter!("caltag_zenoh_errors_total", "code" => code.to_string()).increment(1);
}

/// Sessions with a live Zenoh queue and worker (each ends after its idle timeout).
pub fn zenoh_queues(n: usize) {
    metrics::gauge!("caltag_zenoh_queues").set(n as f64);
}

pub fn zenoh_stations_held(n: usize) {
    metrics::gauge!("caltag_zenoh_stations_held").set(n as f64);
}

pub fn zenoh_lease_lost() {
    metrics::counter!("caltag_zenoh_leases_lost_total").increment(1);
}

pub fn zenoh_lease_taken() {
    metrics::counter!("caltag_zenoh_leases_taken_total").increment(1);
}

/// At most 200 bytes of a client-controlled string for a log field (cut on a character
/// boundary, the full length noted), so a 100 KB path or key cannot make a 100 KB log line.
pub fn clip(s: &str) -> std::borrow::Cow<'_, str> {
    const MAX: usize = 200;
    if s.len() <= MAX {
        return std::borrow::Cow::Borrowed(s);
    }
    let mut end = MAX;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    std::borrow::Cow::Owned(format!("{}…({} bytes)", &s[..end], s.len()))
}

#[cfg(test)]
mod tests {
    #[test]
    fn long_strings_are_clipped_on_a_character_boundary() {
        assert_eq!(super::clip("short"), "short");
        let long = "é".repeat(100_000);
        let c = super::clip(&long);
        assert!(
            c.len() < 260 && c.ends_with("…(200000 bytes)"),
            "{}",
            c.len()
        );
    }
}
