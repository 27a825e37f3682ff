//! cotrack-runtime: the distributed runtime, below the command line and above the wire. It
//! starts a run's processes ([`launch`], [`network`]) locked down ([`security`], [`secrets`]),
//! collects their reports over zenoh ([`collector`]), records their wire ([`wire_recorder`]),
//! runs a plan in lockstep with the simulator's results ([`lockstep`]), is the collector
//! process of networks that run on their own ([`collector_process`], which publishes each tick
//! as JSON: [`telemetry`]), keeps and stops a network that stays up ([`live`], [`running`]),
//! and talks to a running network as the CLI ([`client`]).
//!
//! ```no_run
//! # async fn f() -> anyhow::Result<()> {
//! let state = cotrack_runtime::running::Running::load()?;
//! let target = cotrack_runtime::client::RunAddress {
//!     run: state.run().to_string(),
//!     endpoints: state.endpoints().to_vec(),
//!     credentials: state.credentials().map(Into::into),
//! };
//! let status = cotrack_runtime::client::query_status(&target).await?;
//! println!("tick {}", status.tick);
//! # Ok(()) }
//! ```

/// A run that went wrong while it ran (a process died, the network stalled, the compose tool
/// failed), as opposed to a wrong flag or scenario: the CLI exits 1 on it, 2 on the others.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Failure(pub String);

/// An [`anyhow::Error`] of a [`Failure`].
pub fn failure(message: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(Failure(message.into()))
}

pub mod client;
pub mod collector;
pub mod collector_process;
pub mod launch;
pub mod live;
pub mod lockstep;
pub mod network;
pub mod recording;
pub mod restart;
pub mod running;
pub mod secrets;
pub mod security;
pub mod supervisor;
pub mod telemetry;
pub mod wire_recorder;
