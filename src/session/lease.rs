//! Station leases: which replica owns a station's Zenoh key space.
//!
//! Every replica subscribed to the fleet's keys sees every sample; only the replica holding a
//! station's lease (a row in the shared store, with an expiry by the store's clock) processes
//! that station's samples and answers its queries. The holder renews every `ttl / 3`; when it
//! dies, the lease expires and the next replica that sees the station's traffic takes it, so a
//! takeover happens within one `ttl` of the holder's last renewal. Writes made under a lease are
//! fenced on it in the store, so a holder that lost its lease (paused, cut off) commits nothing.

use crate::store::model::Fence;
use crate::store::{Store, StoreError};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Default)]
struct Entry {
    /// By this process's monotonic clock, with a margin under the store's expiry.
    valid_until: Option<Instant>,
    last_attempt: Option<Instant>,
    last_used: Option<Instant>,
    /// When an attempt last found another replica holding it.
    refused: Option<Instant>,
}

/// The monotonic clock leases are judged by: the process's own, or in tests one wound by hand,
/// so that a lease's edges are checked at their instant without waiting for them.
pub type Clock = Arc<dyn Fn() -> Instant + Send + Sync>;

pub struct Leases {
    store: Arc<dyn Store>,
    owner: String,
    ttl: Duration,
    clock: Clock,
    stations: Mutex<HashMap<String, Entry>>,
}

impl Leases {
    pub fn new(store: Arc<dyn Store>, ttl: Duration) -> Leases {
        Leases::with_clock(store, ttl, Arc::new(Instant::now))
    }

    pub fn with_clock(store: Arc<dyn Store>, ttl: Duration, clock: Clock) -> Leases {
        let host = std::env::var("HOSTNAME").unwrap_or_else(|_| "caltag".into());
        let owner = format!(
            "{host}/{}/{}",
            std::process::id(),
            &crate::store::new_id()[..8]
        );
        Leases {
            store,
            owner,
            ttl,
            clock,
            stations: Mutex::new(HashMap::new()),
        }
    }

    /// This replica's identity in the lease table.
    pub fn owner(&self) -> &str {
        &self.owner
    }

    pub fn ttl(&self) -> Duration {
        self.ttl
    }

    /// How often a holder renews.
    pub fn renew_every(&self) -> Duration {
        self.ttl / 3
    }

    pub fn fence(&self, station: &str) -> Fence {
        Fence {
            station: station.to_string(),
            owner: self.owner.clone(),
        }
    }

    fn now(&self) -> Instant {
        (self.clock)()
    }

    fn entries(&self) -> std::sync::MutexGuard<'_, HashMap<String, Entry>> {
        self.stations.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Whether this replica holds `station` now; counts as use, which keeps the lease renewed.
    pub fn held(&self, station: &str) -> bool {
        let now = self.now();
        let mut entries = self.entries();
        let e = entries.entry(station.to_string()).or_default();
        e.last_used = Some(now);
        e.valid_until.is_some_and(|t| now < t)
    }

    /// The spacing of attempts on a station another replica holds: what a dead holder's
    /// takeover may be delayed by, traded for one store round trip per spacing instead of one
    /// per sample or query.
    pub fn retry_spacing(&self) -> Duration {
        self.ttl / 4
    }

    /// Claims an attempt to take `station`: false while another attempt is recent (at most one
    /// per `retry_spacing`, so a busy station does not hammer the store while another replica
    /// owns it).
    pub fn should_try(&self, station: &str) -> bool {
        let now = self.now();
        let mut entries = self.entries();
        let e = entries.entry(station.to_string()).or_default();
        if e.last_attempt
            .is_some_and(|t| now < t + self.retry_spacing())
        {
            return false;
        }
        e.last_attempt = Some(now);
        true
    }

    /// Takes or renews `station`'s lease; true when this replica holds it.
    pub async fn acquire(&self, station: &str) -> Result<bool, StoreError> {
        // Taken before the round trip: the store's expiry is at least this plus ttl.
        let start = self.now();
        let got = self
            .store
            .acquire_lease(station, &self.owner, self.ttl.as_secs_f64())
            .await;
        let mut entries = self.entries();
        let e = entries.entry(station.to_string()).or_default();
        e.valid_until = match got {
            // A tenth of the ttl covers clock-rate differences and the time to commit a write.
            Ok(true) => Some(start + self.ttl - self.ttl / 10),
            _ => None,
        };
        if matches!(got, Ok(false)) {
            e.refused = Some(self.now());
        }
        got
    }

    /// The store fenced a write off: another replica holds `station` now, whatever this one's
    /// clock says (it was paused or cut off past its ttl). Given up at once, so this replica
    /// neither answers the station's queries nor processes its samples from here on.
    pub fn lost(&self, station: &str) {
        let mut entries = self.entries();
        let e = entries.entry(station.to_string()).or_default();
        e.valid_until = None;
        e.refused = Some(self.now());
        drop(entries);
        crate::telemetry::zenoh_stations_held(self.held_stations().len());
    }

    /// Whether an attempt within the last `d` found `station` held by another replica: the
    /// samples seen since may have been processed there.
    pub fn refused_within(&self, station: &str, d: Duration) -> bool {
        let now = self.now();
        self.entries()
            .get(station)
            .and_then(|e| e.refused)
            .is_some_and(|t| now.saturating_duration_since(t) <= d)
    }

    /// The stations whose entry passes `pick`, sorted.
    fn stations_where(&self, pick: impl Fn(&Entry) -> bool) -> Vec<String> {
        let mut v: Vec<String> = self
            .entries()
            .iter()
            .filter(|(_, e)| pick(e))
            .map(|(s, _)| s.clone())
            .collect();
        v.sort();
        v
    }

    /// Renews the leases in use within the last `idle`, gives up the others.
    pub async fn renew(&self, idle: Duration) {
        let now = self.now();
        let used = |e: &Entry| e.last_used.is_some_and(|t| now < t + idle);
        let keep = self.stations_where(|e| e.valid_until.is_some() && used(e));
        let drop = self.stations_where(|e| e.valid_until.is_some() && !used(e));
        for station in keep {
            match self.acquire(&station).await {
                Ok(true) => {}
                Ok(false) => tracing::warn!(station, "station lease lost to another replica"),
                Err(e) => tracing::warn!(station, error = %e, "renewing station lease"),
            }
        }
        for station in drop {
            self.release(&station).await;
        }
        crate::telemetry::zenoh_stations_held(self.held_stations().len());
    }

    async fn release(&self, station: &str) {
        if let Some(e) = self.entries().get_mut(station) {
            e.valid_until = None;
        }
        if let Err(e) = self.store.release_lease(station, &self.owner).await {
            tracing::warn!(station, error = %e, "releasing station lease");
        }
    }

    /// Gives every held lease up, for a clean shutdown: the others take over at once.
    pub async fn release_all(&self) {
        for station in self.stations_where(|e| e.valid_until.is_some()) {
            self.release(&station).await;
        }
    }

    /// Stations this replica holds now.
    pub fn held_stations(&self) -> Vec<String> {
        let now = self.now();
        self.stations_where(|e| e.valid_until.is_some_and(|t| now < t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::sqlite::SqliteStore;

    /// Long beside the test's own run time, so the store (on the wall clock) never expires a
    /// lease while the hand clock below is wound through several ttls.
    const TTL: Duration = Duration::from_secs(12);
    const MS: Duration = Duration::from_millis(1);

    /// A monotonic clock that moves only when wound.
    #[derive(Clone)]
    struct Hand(Arc<Mutex<Instant>>);

    impl Hand {
        fn new() -> Hand {
            Hand(Arc::new(Mutex::new(Instant::now())))
        }
        fn clock(&self) -> Clock {
            let h = self.0.clone();
            Arc::new(move || *h.lock().unwrap())
        }
        fn wind(&self, d: Duration) {
            *self.0.lock().unwrap() += d;
        }
    }

    /// Two replicas sharing one store (the fleet's database), both on the hand clock.
    async fn fleet(name: &str) -> (Hand, Arc<dyn Store>, Leases, Leases) {
        let dir = std::env::temp_dir().join(format!("caltag-lease-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let store: Arc<dyn Store> = Arc::new(SqliteStore::open_with(&dir, true).await.unwrap());
        let hand = Hand::new();
        let a = Leases::with_clock(store.clone(), TTL, hand.clock());
        let b = Leases::with_clock(store.clone(), TTL, hand.clock());
        (hand, store, a, b)
    }

    #[tokio::test]
    async fn each_replica_fences_its_writes_under_its_own_name() {
        let (_, _, a, b) = fleet("names").await;
        assert_ne!(a.owner(), b.owner());
        assert!(a.owner().contains(&format!("/{}/", std::process::id())));
        assert_eq!(a.ttl(), TTL);
        assert_eq!(
            a.fence("bay-1"),
            Fence {
                station: "bay-1".into(),
                owner: a.owner().into()
            }
        );
    }

    #[tokio::test]
    async fn a_lease_lapses_here_a_tenth_of_its_ttl_before_the_store_ends_it() {
        let (hand, _, a, b) = fleet("lapse").await;
        assert!(!a.held("bay-1"));
        assert!(a.acquire("bay-1").await.unwrap());
        assert!(a.held("bay-1"));
        assert_eq!(a.held_stations(), ["bay-1"]);
        // The margin covers a clock running 10 % fast and the commit of a write made just
        // before the lapse.
        hand.wind(TTL * 9 / 10 - MS);
        assert!(a.held("bay-1"));
        hand.wind(MS);
        assert!(!a.held("bay-1"));
        assert!(a.held_stations().is_empty());
        // By the store's clock the lease still runs: nobody else may take it yet.
        assert!(!b.acquire("bay-1").await.unwrap());
    }

    #[tokio::test]
    async fn a_station_held_elsewhere_is_tried_once_a_quarter_ttl() {
        let (hand, _, a, b) = fleet("spacing").await;
        assert!(b.acquire("bay-2").await.unwrap());
        assert!(a.should_try("bay-2"));
        assert!(!a.acquire("bay-2").await.unwrap());
        assert!(!a.held("bay-2") && b.held("bay-2"));
        assert!(a.refused_within("bay-2", Duration::ZERO));
        assert!(!b.refused_within("bay-2", TTL) && !a.refused_within("bay-9", TTL));
        assert!(!a.should_try("bay-2"));
        hand.wind(TTL / 4 - MS);
        assert!(!a.should_try("bay-2"));
        hand.wind(MS);
        // Samples seen within the refusal may have been processed by the holder.
        assert!(a.refused_within("bay-2", TTL / 4));
        assert!(!a.refused_within("bay-2", TTL / 4 - MS));
        assert!(a.should_try("bay-2"));
        assert!(!a.should_try("bay-2"));
    }

    #[tokio::test]
    async fn a_holder_that_misses_one_renewal_keeps_its_lease() {
        let (hand, _, a, b) = fleet("renew").await;
        assert!(a.acquire("bay-3").await.unwrap());
        // Each tick the station's samples are processed here: its lease is in use.
        assert!(a.held("bay-3"));
        // Two renewal periods fit in the lease's local validity (0.9 ttl).
        assert!(a.renew_every() > Duration::ZERO && a.renew_every() * 2 < TTL * 9 / 10);
        for tick in 1..=6 {
            hand.wind(a.renew_every());
            // The third renewal's round trip is lost (the store was briefly out of reach).
            if tick != 3 {
                a.renew(TTL * 10).await;
            }
            assert!(a.held("bay-3"), "tick {tick}");
        }
        assert!(!b.acquire("bay-3").await.unwrap());
    }

    #[tokio::test]
    async fn an_idle_station_is_handed_over_at_the_next_renewal() {
        let (hand, _, a, b) = fleet("idle").await;
        let idle = Duration::from_secs(5);
        assert!(a.acquire("bay-1").await.unwrap());
        assert!(a.acquire("bay-2").await.unwrap());
        hand.wind(Duration::from_secs(1));
        assert!(a.held("bay-1"));
        hand.wind(Duration::from_secs(2));
        assert!(a.held("bay-2"));
        // bay-1 was last used exactly `idle` ago, bay-2 3 s later.
        hand.wind(Duration::from_secs(3));
        a.renew(idle).await;
        assert_eq!(a.held_stations(), ["bay-2"]);
        assert!(b.acquire("bay-1").await.unwrap());
        assert!(!b.acquire("bay-2").await.unwrap());
        // Renewed at 6 s: held past the first acquisition's lapse at 10.8 s.
        hand.wind(Duration::from_secs(10));
        assert!(a.held("bay-2"));
    }

    #[tokio::test]
    async fn a_fenced_off_station_is_given_up_at_once() {
        let (_, store, a, b) = fleet("lost").await;
        assert!(a.acquire("bay-4").await.unwrap());
        // `a` was paused past its lease: the store let `b` take it, `a`'s clock says held.
        store.release_lease("bay-4", a.owner()).await.unwrap();
        assert!(b.acquire("bay-4").await.unwrap());
        assert!(a.held("bay-4"));
        a.lost("bay-4");
        assert!(!a.held("bay-4") && a.held_stations().is_empty());
        assert!(a.refused_within("bay-4", Duration::ZERO));
    }

    #[tokio::test]
    async fn a_clean_shutdown_hands_every_station_over_at_once() {
        let (_, _, a, b) = fleet("shutdown").await;
        for s in ["bay-2", "bay-1"] {
            assert!(a.acquire(s).await.unwrap());
        }
        assert_eq!(a.held_stations(), ["bay-1", "bay-2"]);
        a.release_all().await;
        assert!(!a.held("bay-1") && a.held_stations().is_empty());
        for s in ["bay-1", "bay-2"] {
            assert!(b.acquire(s).await.unwrap(), "{s}");
        }
    }
}
