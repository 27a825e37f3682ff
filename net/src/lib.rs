//! cotrack-net: what every cotrack process shares on the wire. zenoh config from zenoh's
//! usual flags ([`args`]), the run's key expressions ([`keys`]), the runtime's messages and
//! their strict decoding ([`messages`]), each channel's key and type ([`channels`]), the
//! deployment every process reads ([`deployment`]), liveliness ([`presence`]), process hygiene
//! ([`process`]), and the locked-down run's credentials ([`credentials`]) and router access
//! control ([`access`]), and the JSON telemetry any zenoh client can read ([`telemetry`]).
//!
//! ```
//! let keys = cotrack_net::keys::Keys::new("demo").unwrap();
//! assert_eq!(keys.measurement(3), "cotrack/demo/measurement/3");
//! let tick = cotrack_core::ids::Tick(1);
//! let bytes = cotrack_net::messages::encode("demo", &cotrack_net::messages::TickStart { tick }).unwrap();
//! let back: cotrack_net::messages::TickStart = cotrack_net::messages::decode("demo", &bytes).unwrap();
//! assert_eq!(back.tick, tick);
//! ```

#![warn(missing_docs)]

pub mod access;
pub mod agent_ids;
pub mod args;
pub mod channels;
pub mod credentials;
pub mod deployment;
pub mod keys;
pub mod logging;
pub mod messages;
pub mod presence;
pub mod process;
pub mod ros2;
pub mod settings;
pub mod telemetry;
pub mod zenoh_errors;

pub use args::{ProcessArgs, ZenohArgs};
pub use zenoh_errors::{ZenohError, ZenohResultExt};

use anyhow::Context;

/// Opens a zenoh session from the common flags.
pub async fn open(args: &ZenohArgs) -> anyhow::Result<zenoh::Session> {
    let config = args.to_config()?;
    Ok(zenoh::open(config).await.doing(|| "opening the zenoh session".into())?)
}

/// The tokio runtime every cotrack process uses: zenoh needs the multi-thread flavour; one
/// worker is enough for a shell that only moves bytes.
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the tokio runtime")
}

/// zenoh's own pools, shrunk for a machine that runs dozens of cotrack processes (set before
/// the first session opens; an explicit ZENOH_RUNTIME wins).
pub fn small_zenoh_runtime() {
    const SMALL: &str = "(app:(worker_threads:1),rx:(worker_threads:1),tx:(worker_threads:1),acc:(worker_threads:1),net:(worker_threads:1))";
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        // Safe in practice: called first thing in main, before any thread exists.
        std::env::set_var("ZENOH_RUNTIME", SMALL);
    }
}

/// Subscribes `key` and calls `handle` with each decoded message and the key it came on; a
/// message that does not decode, or that `handle` rejects, is counted in `drops` and dropped.
pub async fn subscribe<T, F>(
    session: &zenoh::Session,
    key: String,
    run: String,
    drops: std::sync::Arc<messages::Drops>,
    handle: F,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>>
where
    T: serde::de::DeserializeOwned + Send + 'static,
    F: Fn(T, &str) -> Result<(), messages::DecodeError> + Send + Sync + 'static,
{
    let subscriber = session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let on = sample.key_expr().as_str();
            if let Err(e) = messages::decode::<T>(&run, &sample.payload().to_bytes()).and_then(|m| handle(m, on)) {
                drops.record(e.kind(), &format_args!("on {on}: {e}"));
            }
        })
        .await
        .doing(|| format!("subscribing {key}"))?;
    Ok(subscriber)
}

/// Calls `on_shutdown` when the run's `Control::Shutdown` arrives.
pub async fn on_shutdown(
    session: &zenoh::Session,
    keys: &keys::Keys,
    drops: std::sync::Arc<messages::Drops>,
    on_shutdown: impl Fn() + Send + Sync + 'static,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    subscribe(session, keys.control(), keys.run().to_string(), drops, move |c: messages::Control, _| {
        match c {
            messages::Control::Shutdown => on_shutdown(),
        }
        Ok(())
    })
    .await
}

/// Declares a publisher on `key`.
pub async fn publisher(session: &zenoh::Session, key: String) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    Ok(session.declare_publisher(key.clone()).await.doing(|| format!("declaring a publisher on {key}"))?)
}
