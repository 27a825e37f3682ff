//! cotrack-runtime: the distributed runtime, below the command line and above the wire. It
//! starts a run's processes ([`launch`], [`network`]) locked down ([`security`], [`secrets`]),
//! collects their reports over zenoh ([`collector`]), runs a plan in lockstep with the
//! simulator's results ([`lockstep`]), is the collector process of networks that run on their
//! own ([`collector_process`]), keeps and stops a network that stays up ([`live`],
//! [`running`]), and talks to a running network as the CLI ([`client`]).
//!
//! ```no_run
//! # async fn f() -> anyhow::Result<()> {
//! let state = cotrack_runtime::running::Running::load()?;
//! let target = cotrack_runtime::client::RunAddress {
//!     run: state.run().to_string(),
//!     endpoint: state.endpoint().to_string(),
//!     credentials: state.credentials().map(Into::into),
//! };
//! let status = cotrack_runtime::client::query_status(&target).await?;
//! println!("tick {}", status.tick);
//! # Ok(()) }
//! ```

pub mod client;
pub mod collector;
pub mod collector_process;
pub mod launch;
pub mod live;
pub mod lockstep;
pub mod network;
pub mod running;
pub mod secrets;
pub mod security;
