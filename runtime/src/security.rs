//! How a run is locked down: by default every process authenticates to the router with a
//! credential of its own and the router enforces per-process access control; `--tls` adds
//! mutual TLS with the run's own CA; `--open` turns all of it off for debugging, and says so.
//! [`prepare`] writes what the router and the processes need into the run's directory.

use crate::secrets::{self, RunSecrets};
use anyhow::{Context, Result};
use cotrack_net::access::{self, Identity};
use cotrack_net::deployment::Deployment;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Security {
    Open,
    Locked { tls: bool },
}

impl Security {
    pub fn tls(self) -> bool {
        matches!(self, Security::Locked { tls: true })
    }

    /// The endpoint scheme of the router's listener.
    pub fn scheme(self) -> &'static str {
        if self.tls() {
            "tls"
        } else {
            "tcp"
        }
    }

    /// Says at start that an open run is open (to stderr, so that output stays clean).
    pub fn warn_if_open(self, endpoint: &str) {
        if self == Security::Open {
            eprintln!(
                "warning: --open: no authentication, no access control, no TLS. Anyone who reaches {endpoint} can read every \
                 message of this run, forge any process's messages and stop it."
            );
        }
    }
}

/// What a locked-down run's directory holds for the router and the processes.
#[derive(Clone, Debug)]
pub struct Locked {
    pub secrets: RunSecrets,
    /// The router's zenoh config: access control, and the listener's limits.
    pub router_config: PathBuf,
}

impl Locked {
    pub fn credential(&self, identity: Identity) -> PathBuf {
        self.secrets.credential(identity)
    }
}

/// The router's zenoh settings for a locked-down run of `deployment`: access control for
/// `identities`, and tighter limits on links that are not yet sessions, so that a flood of
/// half-open connections holds no slot for long and cannot fill them all.
pub fn router_settings(deployment: &Deployment, identities: &[Identity], tls: bool) -> Result<Value> {
    Ok(json!({
        "access_control": access::access_control(deployment, identities, tls)?,
        "transport": { "unicast": { "accept_timeout": ACCEPT_TIMEOUT_MS, "accept_pending": ACCEPT_PENDING } },
    }))
}

/// zenoh's defaults are 10 s and 100: 100 idle sockets would keep every new process out for 10 s.
pub const ACCEPT_TIMEOUT_MS: u64 = 5000;
pub const ACCEPT_PENDING: usize = 1024;

/// Writes the run's secrets and the routers' config into `dir` (nothing for an open run):
/// `routers` routers, each with a credential of its own and the same access control.
/// `extra` are identities besides the run's processes and the CLI (a latency probe); `lease_ms`
/// goes into the routers' settings as into every process's (`cotrack_net::settings`).
pub fn prepare(
    dir: &Path,
    deployment: &Deployment,
    security: Security,
    extra: &[Identity],
    routers: u32,
    lease_ms: Option<u64>,
) -> Result<Option<Locked>> {
    let Security::Locked { tls } = security else { return Ok(None) };
    let mut identities = Identity::of_run(deployment, extra);
    if routers > 1 {
        identities.extend((0..routers).map(Identity::Router));
    }
    let names: Vec<String> = Vec::new();
    let secrets = secrets::generate(dir, &deployment.run, &identities, routers, tls.then_some(names.as_slice()))?;
    let router_config = dir.join("router.json5");
    let settings = router_settings(deployment, &identities, tls)?;
    let text = match lease_ms {
        Some(lease) => cotrack_net::settings::router_config(lease, settings)?,
        None => serde_json::to_string_pretty(&settings).context("serialising the router's settings")? + "\n",
    };
    std::fs::write(&router_config, text).with_context(|| format!("cannot write {}", router_config.display()))?;
    Ok(Some(Locked { secrets, router_config }))
}
