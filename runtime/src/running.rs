//! The network that is up, as `cotrack up` or `cotrack deploy up` left it: one state file
//! (`COTRACK_STATE`, default `$TMPDIR/cotrack-up.json`) that `status`, `attack` and `down` read.
//! It holds paths and PIDs, never a secret.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A running network, of one of the two kinds this project starts.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Running {
    /// Processes of ours on this host (`cotrack up`), stopped by PID when all else fails.
    Processes {
        run: String,
        /// The routers' endpoints, in the order clients try them.
        endpoints: Vec<String>,
        dir: PathBuf,
        agents: u32,
        /// The processes running now (the supervisor keeps them current).
        pids: Vec<(String, u32)>,
        /// The CLI's credential file; `None` for `--open`.
        credentials: Option<PathBuf>,
        /// The supervisor that restarts what crashes (`cotrack supervise`).
        #[serde(default)]
        supervisor: Option<u32>,
    },
    /// A compose project (`cotrack deploy up`), which owns no PID of ours.
    Compose {
        run: String,
        endpoints: Vec<String>,
        dir: PathBuf,
        agents: u32,
        /// The deployment's compose.yaml.
        file: PathBuf,
        credentials: Option<PathBuf>,
    },
}

impl Running {
    pub fn run(&self) -> &str {
        match self {
            Running::Processes { run, .. } | Running::Compose { run, .. } => run,
        }
    }

    /// The routers' endpoints, in the order clients try them.
    pub fn endpoints(&self) -> &[String] {
        match self {
            Running::Processes { endpoints, .. } | Running::Compose { endpoints, .. } => endpoints,
        }
    }

    pub fn credentials(&self) -> Option<&Path> {
        match self {
            Running::Processes { credentials, .. } | Running::Compose { credentials, .. } => credentials.as_deref(),
        }
    }

    /// Whether processes of this state still run (a compose project's are the engine's).
    pub fn has_live_processes(&self) -> bool {
        match self {
            Running::Processes { pids, supervisor, .. } => {
                pids.iter().map(|(_, pid)| pid).chain(supervisor).any(|pid| crate::launch::alive(*pid))
            }
            Running::Compose { .. } => false,
        }
    }

    /// `COTRACK_STATE`, or `cotrack-up.json` in the temporary directory.
    pub fn path() -> PathBuf {
        std::env::var_os("COTRACK_STATE").map_or_else(|| std::env::temp_dir().join("cotrack-up.json"), PathBuf::from)
    }

    pub fn load() -> Result<Running> {
        Running::load_from(&Running::path())
    }

    pub fn load_from(path: &Path) -> Result<Running> {
        let text = std::fs::read_to_string(path).with_context(|| {
            format!(
                "no running network: {} is missing (start one with cotrack up, or pass --run and --connect)",
                path.display()
            )
        })?;
        serde_json::from_str(&text).with_context(|| format!("{} is not a cotrack up state file", path.display()))
    }

    pub fn save(&self) -> Result<()> {
        self.save_to(&Running::path())
    }

    /// Written whole and renamed (the supervisor rewrites it while the CLI reads it).
    pub fn save_to(&self, path: &Path) -> Result<()> {
        let mut partial = path.as_os_str().to_owned();
        partial.push(".partial");
        let partial = PathBuf::from(partial);
        std::fs::write(&partial, serde_json::to_string_pretty(self)? + "\n")
            .with_context(|| format!("cannot write the state file {}", partial.display()))?;
        std::fs::rename(&partial, path).with_context(|| format!("cannot write the state file {}", path.display()))
    }

    /// Removes the state file (the network is down).
    pub fn forget() {
        let _ = std::fs::remove_file(Running::path());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_state_file_says_which_kind_of_network_and_keeps_its_fields_at_the_top() {
        let up = Running::Processes {
            run: "r".into(),
            endpoints: vec!["tcp/127.0.0.1:1".into(), "tcp/127.0.0.1:2".into()],
            dir: "d".into(),
            agents: 2,
            pids: vec![("router-0".into(), 7)],
            credentials: Some("d/secrets/cli.json".into()),
            supervisor: Some(6),
        };
        let v = serde_json::to_value(&up).expect("json");
        assert_eq!(v["kind"], "processes");
        assert_eq!(v["pids"][0][1], 7);
        assert_eq!(v["credentials"], "d/secrets/cli.json");
        assert_eq!(serde_json::from_value::<Running>(v).expect("back"), up);
    }
}
