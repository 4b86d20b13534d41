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

pub struct Leases {
    store: Arc<dyn Store>,
    owner: String,
    ttl: Duration,
    stations: Mutex<HashMap<String, Entry>>,
}

impl Leases {
    pub fn new(store: Arc<dyn Store>, ttl: Duration) -> Leases {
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

    fn entries(&self) -> std::sync::MutexGuard<'_, HashMap<String, Entry>> {
        self.stations.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Whether this replica holds `station` now; counts as use, which keeps the lease renewed.
    pub fn held(&self, station: &str) -> bool {
        let now = Instant::now();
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
        let now = Instant::now();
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
        let start = Instant::now();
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
            e.refused = Some(Instant::now());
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
        e.refused = Some(Instant::now());
        drop(entries);
        crate::telemetry::zenoh_stations_held(self.held_stations().len());
    }

    /// Whether an attempt within the last `d` found `station` held by another replica: the
    /// samples seen since may have been processed there.
    pub fn refused_within(&self, station: &str, d: Duration) -> bool {
        self.entries()
            .get(station)
            .and_then(|e| e.refused)
            .is_some_and(|t| t.elapsed() <= d)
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
        let now = Instant::now();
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
        let now = Instant::now();
        self.stations_where(|e| e.valid_until.is_some_and(|t| now < t))
    }
}
