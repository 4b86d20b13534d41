//! Change notices per session for live views (the dashboard's event stream): what changed,
//! never the data itself, which a view fetches through the ordinary routes. A notice is sent
//! after the change is durable; one replica's notices are its own changes only.

use crate::store::model::Sensor;
use serde::Serialize;
use tokio::sync::{broadcast, watch};

/// Notices a slow subscriber may fall behind by before it is told to reload everything.
const BACKLOG: usize = 256;

#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SessionEvent {
    #[serde(skip)]
    pub session_id: String,
    pub kind: EventKind,
    /// The stored detection (`detection` notices).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detection_id: Option<i64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sensor: Option<Sensor>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// A radar frame or LiDAR scan was detected and stored (found or not).
    Detection,
    /// A correspondence was excluded, re-included or dropped.
    Correspondence,
    /// A solution was stored.
    Solution,
    /// Sent once, first: the stream is subscribed, so nothing after it is missed.
    Ready,
    /// Notices were missed (the viewer fell behind): reload everything.
    Resync,
}

impl EventKind {
    /// The event's name on the stream, as it serialises.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Detection => "detection",
            EventKind::Correspondence => "correspondence",
            EventKind::Solution => "solution",
            EventKind::Ready => "ready",
            EventKind::Resync => "resync",
        }
    }
}

/// One channel for every session of the replica; subscribers keep their session's notices.
pub struct Events {
    tx: broadcast::Sender<SessionEvent>,
    /// True once the service is stopping: open streams end, so a graceful shutdown need not
    /// wait for viewers to leave.
    closed: watch::Sender<bool>,
}

impl Default for Events {
    fn default() -> Self {
        Events {
            tx: broadcast::channel(BACKLOG).0,
            closed: watch::channel(false).0,
        }
    }
}

impl Events {
    pub fn publish(&self, event: SessionEvent) {
        // No subscriber is not an error: nobody is watching.
        let _ = self.tx.send(event);
    }

    pub fn subscribe(&self) -> broadcast::Receiver<SessionEvent> {
        self.tx.subscribe()
    }

    /// Resolves once [`close`](Self::close) was called (at once if it was).
    pub fn closing(&self) -> watch::Receiver<bool> {
        self.closed.subscribe()
    }

    pub fn close(&self) {
        self.closed.send_replace(true);
    }

    /// Subscribers now, for the metrics and the stream limit.
    pub fn watchers(&self) -> usize {
        self.tx.receiver_count()
    }
}

#[cfg(test)]
mod tests {
    use super::EventKind;

    #[test]
    fn each_event_is_named_as_its_kind_serialises() {
        for k in [
            EventKind::Detection,
            EventKind::Correspondence,
            EventKind::Solution,
            EventKind::Ready,
            EventKind::Resync,
        ] {
            assert_eq!(serde_json::to_value(k).unwrap(), k.as_str());
        }
    }
}
