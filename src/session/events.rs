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
    use super::*;
    use tokio::sync::broadcast::error::TryRecvError;

    fn detection(session: &str, id: i64) -> SessionEvent {
        SessionEvent {
            session_id: session.into(),
            kind: EventKind::Detection,
            detection_id: Some(id),
            sensor: Some(Sensor::Lidar),
        }
    }

    #[test]
    fn a_notice_names_what_changed_and_never_its_session() {
        assert_eq!(
            serde_json::to_value(detection("s1", 7)).unwrap(),
            serde_json::json!({"kind": "detection", "detection_id": 7, "sensor": "lidar"})
        );
        let solved = SessionEvent {
            kind: EventKind::Solution,
            detection_id: None,
            sensor: None,
            ..detection("s1", 7)
        };
        assert_eq!(
            serde_json::to_value(solved).unwrap(),
            serde_json::json!({"kind": "solution"})
        );
    }

    #[test]
    fn viewers_get_the_notices_sent_after_they_subscribed() {
        let events = Events::default();
        assert_eq!(events.watchers(), 0);
        // Nobody watching: dropped, not an error.
        events.publish(detection("s1", 1));
        let (mut one, two) = (events.subscribe(), events.subscribe());
        assert_eq!(events.watchers(), 2);
        events.publish(detection("s2", 2));
        assert_eq!(one.try_recv().unwrap(), detection("s2", 2));
        assert_eq!(one.try_recv(), Err(TryRecvError::Empty));
        drop(two);
        assert_eq!(events.watchers(), 1);
    }

    #[test]
    fn a_viewer_behind_by_more_than_the_backlog_is_told_to_reload() {
        let events = Events::default();
        let mut slow = events.subscribe();
        for id in 0..=BACKLOG as i64 {
            events.publish(detection("s1", id));
        }
        assert_eq!(slow.try_recv(), Err(TryRecvError::Lagged(1)));
        assert_eq!(slow.try_recv().unwrap(), detection("s1", 1));
    }

    #[test]
    fn streams_learn_the_service_is_stopping_even_if_they_ask_late() {
        let events = Events::default();
        let early = events.closing();
        assert!(!*early.borrow());
        events.close();
        assert!(early.has_changed().unwrap() && *early.borrow());
        assert!(*events.closing().borrow());
    }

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
