//! `--record-wire`: a zenoh session of its own, as the run's `recorder` identity, subscribed to
//! every channel of the run by its literal key, keeping each message's raw bytes as received.
//! Its access-control row lets it read those keys and send nothing; a run without
//! `--record-wire` has no such identity. It starts before the run's clients connect, so that
//! the router hands its subscriptions to each of them as they join and nothing from the first
//! start-up round on is missed.

use anyhow::Result;
use cotrack_experiment::recording::wire::{WireChannel, WireLog, WireMessage};
use cotrack_net::channels::Channel;
use cotrack_net::deployment::Deployment;
use cotrack_net::keys::Keys;
use cotrack_net::ZenohResultExt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A running wire recorder.
pub struct WireRecorder {
    session: zenoh::Session,
    log: Arc<Mutex<WireLog>>,
    received: Arc<AtomicU64>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl WireRecorder {
    /// Subscribes `session` (the recorder's) to every channel of `deployment`'s run.
    pub async fn start(session: zenoh::Session, deployment: &Deployment) -> Result<WireRecorder> {
        let keys = Keys::new(&deployment.run)?;
        let graph = deployment.graph()?;
        let neighbours: Vec<Vec<u32>> = (0..graph.len()).map(|i| graph.neighbours(i).to_vec()).collect();
        let channels: Vec<WireChannel> = Channel::every(&neighbours)
            .into_iter()
            .map(|c| {
                let message = c.message();
                WireChannel {
                    key: c.key(&keys),
                    name: c.to_string(),
                    type_name: message.name,
                    encoding: message.encoding,
                    layout: message.layout,
                }
            })
            .collect();
        let started = Instant::now();
        let started_unix_nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
        let keys_of: Vec<String> = channels.iter().map(|c| c.key.clone()).collect();
        let log = Arc::new(Mutex::new(WireLog {
            run_id: deployment.run.clone(),
            started_unix_nanos,
            channels,
            messages: Vec::new(),
        }));
        let received = Arc::new(AtomicU64::new(0));
        let mut subscribers = Vec::with_capacity(keys_of.len());
        for (index, key) in keys_of.into_iter().enumerate() {
            let log = log.clone();
            let received = received.clone();
            let subscriber = session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    let nanos = u64::try_from(started.elapsed().as_nanos()).unwrap_or(u64::MAX);
                    let bytes = sample.payload().to_bytes().into_owned();
                    let mut log = log.lock().unwrap_or_else(|p| p.into_inner());
                    log.messages.push(WireMessage { channel: index, nanos, bytes });
                    received.fetch_add(1, Ordering::Relaxed);
                })
                .await
                .doing(|| format!("recording the wire: subscribing to {key}"))?;
            subscribers.push(subscriber);
        }
        tracing::info!(channels = subscribers.len(), "recording the wire");
        Ok(WireRecorder { session, log, received, subscribers })
    }

    /// The recorder's channels, run id and start, without messages.
    pub fn header(&self) -> WireLog {
        let log = self.log.lock().unwrap_or_else(|p| p.into_inner());
        WireLog {
            run_id: log.run_id.clone(),
            started_unix_nanos: log.started_unix_nanos,
            channels: log.channels.clone(),
            messages: Vec::new(),
        }
    }

    /// The messages received since the last call (a live recording writes them as it goes).
    pub fn drain(&self) -> Vec<WireMessage> {
        std::mem::take(&mut self.log.lock().unwrap_or_else(|p| p.into_inner()).messages)
    }

    /// Waits until nothing has arrived for `quiet`, or `bound` has passed. The recorder is a
    /// session of its own, so a message another subscriber already holds (the collector's last
    /// report, say) can still be on its way here.
    pub async fn settle(&self, quiet: Duration, bound: Duration) {
        let deadline = Instant::now() + bound;
        let mut seen = self.received.load(Ordering::Relaxed);
        let mut still_since = Instant::now();
        while Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(20)).await;
            let now = self.received.load(Ordering::Relaxed);
            if now != seen {
                seen = now;
                still_since = Instant::now();
            } else if still_since.elapsed() >= quiet {
                return;
            }
        }
    }

    /// Stops recording and gives back what was received.
    pub async fn finish(self) -> WireLog {
        let WireRecorder { session, log, subscribers, .. } = self;
        drop(subscribers);
        let _ = session.close().await;
        let taken = std::mem::take(&mut *log.lock().unwrap_or_else(|p| p.into_inner()));
        taken
    }
}
