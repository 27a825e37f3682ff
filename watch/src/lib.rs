//! cotrack-watch: the dashboard of `cotrack watch`. One page on loopback, gated by a random
//! token ([`token`]), that shows a running network live from its JSON telemetry
//! ([`live`], pushed by server-sent events) with attack controls that send the CLI's own
//! commands, or replays a finished run's results directory ([`replay`]); the HTTP side is
//! [`server`].

pub mod live;
pub mod replay;
pub mod server;
pub mod token;

use anyhow::{Context, Result};
use std::net::SocketAddr;
use std::sync::Arc;

/// Serves `source` on `address` until ctrl-c or SIGTERM; `ready` gets the bound address and
/// the token once the page can be opened.
pub async fn serve(
    address: SocketAddr,
    source: server::Source,
    ready: impl FnOnce(SocketAddr, &token::Token),
) -> Result<()> {
    let token = token::Token::random()?;
    let listener =
        tokio::net::TcpListener::bind(address).await.with_context(|| format!("cannot listen on {address}"))?;
    let bound = listener.local_addr().context("the listener's address")?;
    let app = server::App { token: token.clone(), source: Arc::new(source) };
    ready(bound, &token);
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    // Not a graceful shutdown: an open page's event stream never ends, and would hold it.
    tokio::select! {
        served = async { axum::serve(listener, server::router(app)).await } => served.context("serving the page"),
        _ = tokio::signal::ctrl_c() => Ok(()),
        _ = term.recv() => Ok(()),
    }
}
