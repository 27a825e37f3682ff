//! Flags that several commands share, flattened into each: the scenario of a network that runs
//! a single consensus run (`cotrack up`, `cotrack deploy compose`), how a run is locked down,
//! and which running network a live command talks to. No command imports another; they all
//! import this.

use anyhow::{bail, Context, Result};
use clap::Args;
use cotrack_core::world::World;
use cotrack_experiment::plan::{self, Plan};
use cotrack_experiment::scenario::{Algorithm, ResolvedRun};
use cotrack_runtime::client::RunAddress;
use cotrack_runtime::running::Running;
use cotrack_runtime::security::Security;
use std::path::PathBuf;

#[derive(Args)]
pub struct OneRunArgs {
    /// A scenario file, e.g. scenarios/case4.toml.
    pub scenario: PathBuf,
    /// The seed (default: the scenario's `seed` key).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override a scenario key; applied last.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// alg2 (detection, default) or alg1.
    #[arg(long, default_value = "alg2")]
    pub algorithm: String,
}

impl OneRunArgs {
    /// The plan, its run of the chosen algorithm, and the world drawn for it; `extra` keys
    /// apply after `--set`.
    pub fn resolve(&self, extra: &[String]) -> Result<(Plan, ResolvedRun, World)> {
        let mut set = self.set.clone();
        set.extend_from_slice(extra);
        let plan = plan::plan(&self.scenario, self.seed, None, None, &set)?;
        if plan.recorded.is_some() {
            bail!("{}: a network draws its world from the seed; replay recorded inputs with cotrack sim", self.scenario.display());
        }
        let algorithm = Algorithm::parse(&self.algorithm).filter(|a| *a != Algorithm::Ckf).with_context(|| format!("--algorithm {}: alg1 | alg2", self.algorithm))?;
        let run = plan.runs.iter().find(|r| r.algorithm == algorithm).cloned().with_context(|| format!("{}: the scenario has no {} run", self.scenario.display(), algorithm.name()))?;
        let world = World::draw(&run.config, plan.seeds[0]).with_context(|| format!("{}: seed {}", run.label, plan.seeds[0]))?;
        Ok((plan, run, world))
    }
}

/// The flags `cotrack run`, `up` and `bench net` share.
#[derive(Args, Clone, Debug, Default)]
pub struct SecurityArgs {
    /// Mutual TLS between every process and the router, with a private CA and a certificate
    /// per process made for this run (on top of the passwords and access control).
    #[arg(long, conflicts_with = "open")]
    pub tls: bool,
    /// No authentication, no access control, no TLS: anyone who reaches the router can read
    /// every message, forge any process's and stop the run. For debugging only.
    #[arg(long)]
    pub open: bool,
}

impl SecurityArgs {
    pub fn security(&self) -> Security {
        if self.open {
            Security::Open
        } else {
            Security::Locked { tls: self.tls }
        }
    }
}

/// Which network to talk to: `--run`/`--connect`, else the one `cotrack up` started.
#[derive(Args, Clone, Debug)]
pub struct Target {
    /// The run id (default: from the state file of `cotrack up` / `cotrack deploy up`).
    #[arg(long, env = "COTRACK_RUN")]
    pub run: Option<String>,
    /// The router to connect to (default: from the state file).
    #[arg(short = 'e', long = "connect", value_name = "ENDPOINT", env = "COTRACK_CONNECT")]
    pub connect: Option<String>,
    /// The CLI's credential file of the run (default: from the state file; it is the run's
    /// secrets/cli.json).
    #[arg(long, value_name = "FILE", env = "COTRACK_CREDENTIALS")]
    pub credentials: Option<PathBuf>,
}

impl Target {
    pub fn resolve(&self) -> Result<RunAddress> {
        match (&self.run, &self.connect) {
            (Some(run), Some(endpoint)) => Ok(RunAddress { run: run.clone(), endpoint: endpoint.clone(), credentials: self.credentials.clone() }),
            _ => {
                let state = Running::load()?;
                // The state's credential belongs to the state's run and router only.
                let same = self.run.as_ref().is_none_or(|r| r == state.run()) && self.connect.as_ref().is_none_or(|c| c == state.endpoint());
                let credentials = self.credentials.clone().or(if same { state.credentials().map(Into::into) } else { None });
                Ok(RunAddress {
                    run: self.run.clone().unwrap_or_else(|| state.run().to_string()),
                    endpoint: self.connect.clone().unwrap_or_else(|| state.endpoint().to_string()),
                    credentials,
                })
            }
        }
    }
}
