//! The scenario, seed, keys and algorithm of a network that runs a single consensus run
//! (`cotrack up`, `cotrack deploy compose`), resolved as `cotrack sim` resolves them.

use crate::cmd::sim::{self, Plan};
use crate::scenario::{Algorithm, ResolvedRun};
use anyhow::{bail, Context, Result};
use clap::Args;
use cotrack_core::world::World;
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
        let plan = sim::plan(&self.scenario, self.seed, None, None, &set)?;
        if plan.recorded.is_some() {
            bail!("{}: a network draws its world from the seed; replay recorded inputs with cotrack sim", self.scenario.display());
        }
        let algorithm = Algorithm::parse(&self.algorithm).filter(|a| *a != Algorithm::Ckf).with_context(|| format!("--algorithm {}: alg1 | alg2", self.algorithm))?;
        let run = plan.runs.iter().find(|r| r.algorithm == algorithm).cloned().with_context(|| format!("{}: the scenario has no {} run", self.scenario.display(), algorithm.name()))?;
        let world = World::draw(&run.config, plan.seeds[0]).with_context(|| format!("{}: seed {}", run.label, plan.seeds[0]))?;
        Ok((plan, run, world))
    }
}
