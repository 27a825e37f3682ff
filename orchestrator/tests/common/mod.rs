//! What the process-level tests share: the cotrack binary, bounded runs, PID bookkeeping.
#![allow(dead_code, reason = "each test file uses a part")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// One network at a time: three networks of 23 processes on two cores would let a round
/// deadline fire and make the comparison with the simulator meaningless.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

pub fn cotrack() -> Command {
    for name in ["cotrack-agent", "cotrack-target-sim", "cotrack-attacker"] {
        let path = Path::new(env!("CARGO_BIN_EXE_cotrack")).with_file_name(name);
        assert!(
            path.is_file(),
            "{} is missing: these tests start the binaries; run `cargo build --release --workspace` first",
            path.display()
        );
    }
    let mut c = Command::new(env!("CARGO_BIN_EXE_cotrack"));
    c.current_dir(workspace())
        .env_remove("COTRACK_CREDENTIALS")
        .env_remove("COTRACK_RUN")
        .env_remove("COTRACK_CONNECT");
    c
}

pub fn binary(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_cotrack")).with_file_name(name)
}

/// Runs to completion within `limit`, or is killed.
pub fn run_bounded(mut command: Command, limit: Duration) -> Output {
    let mut child = command.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawns");
    let guard = KillOnDrop(vec![child.id()]);
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    if matches!(child.try_wait(), Ok(None)) {
        let _ = child.kill();
    }
    drop(guard);
    child.wait_with_output().expect("output")
}

/// Kills these PIDs (processes the test started) when dropped.
pub struct KillOnDrop(pub Vec<u32>);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        for pid in &self.0 {
            if alive(*pid) {
                let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            }
        }
    }
}

pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| s.rsplit(')').next().and_then(|r| r.split_whitespace().next()) != Some("Z"))
        .unwrap_or(false)
}

pub fn pids_in(processes_json: &Path) -> Vec<(String, u32)> {
    let text = std::fs::read_to_string(processes_json).unwrap_or_default();
    let list: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap_or_default();
    list.iter().filter_map(|p| Some((p["name"].as_str()?.to_string(), p["pid"].as_u64()? as u32))).collect()
}

pub fn all_pids(out: &Path) -> Vec<u32> {
    let mut pids = Vec::new();
    if let Ok(dirs) = std::fs::read_dir(out.join("processes")) {
        for dir in dirs.flatten() {
            pids.extend(pids_in(&dir.path().join("processes.json")).into_iter().map(|(_, p)| p));
        }
    }
    pids
}

pub fn assert_all_gone(pids: &[u32]) {
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline && pids.iter().any(|p| alive(*p)) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let left: Vec<_> = pids.iter().filter(|p| alive(**p)).collect();
    assert!(left.is_empty(), "processes of the run left behind: {left:?}");
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn ids(v: &serde_json::Value) -> Vec<u64> {
    v.as_array().map(|a| a.iter().filter_map(|x| x.as_u64()).collect()).unwrap_or_default()
}

/// A network started by `cotrack up` with its own state file; dropping it kills what is left.
pub struct UpNetwork {
    pub state: PathBuf,
    pub dir: PathBuf,
    pub pids: Vec<u32>,
}

impl UpNetwork {
    /// `cotrack up` of `scenario` with `extra` flags, into `tmp`.
    pub fn start(tmp: &Path, scenario: &str, extra: &[&str]) -> (UpNetwork, Output) {
        let state = tmp.join("up.json");
        let dir = tmp.join("up");
        let mut up = cotrack();
        up.args(["up", scenario, "--out", dir.to_str().expect("utf-8")]).args(extra).env("COTRACK_STATE", &state);
        let out = run_bounded(up, Duration::from_secs(90));
        let mut net = UpNetwork { state, dir, pids: Vec::new() };
        net.pids = net.current_pids();
        (net, out)
    }

    /// The supervisor's PID (first: stopped first, so that it restarts nothing), then every
    /// process of the network now, as the supervisor last recorded them.
    pub fn current_pids(&self) -> Vec<u32> {
        let state_json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&self.state).unwrap_or_default()).unwrap_or_default();
        let mut pids: Vec<u32> = state_json["supervisor"].as_u64().map(|p| p as u32).into_iter().collect();
        pids.extend(
            state_json["pids"]
                .as_array()
                .map(|a| a.iter().filter_map(|p| p[1].as_u64().map(|x| x as u32)).collect::<Vec<_>>())
                .unwrap_or_default(),
        );
        for (_, pid) in pids_in(&self.dir.join("processes.json")) {
            if !pids.contains(&pid) {
                pids.push(pid);
            }
        }
        pids
    }

    /// The PID of the process named `name` now.
    pub fn pid_of(&self, name: &str) -> u32 {
        pids_in(&self.dir.join("processes.json"))
            .into_iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| p)
            .unwrap_or_else(|| panic!("no process {name} in {}", self.dir.display()))
    }

    pub fn cotrack(&self, args: &[&str]) -> Output {
        let mut c = cotrack();
        c.args(args).env("COTRACK_STATE", &self.state);
        run_bounded(c, Duration::from_secs(30))
    }

    pub fn status(&self) -> serde_json::Value {
        let out = self.cotrack(&["status", "--json"]);
        assert!(out.status.success(), "status: {}", stderr(&out));
        serde_json::from_slice(&out.stdout).expect("status JSON")
    }

    /// Polls `cotrack status` until `done` holds (within `limit`, else panics naming `what`).
    pub fn wait_status(
        &self,
        what: &str,
        limit: Duration,
        done: impl Fn(&serde_json::Value) -> bool,
    ) -> serde_json::Value {
        let deadline = std::time::Instant::now() + limit;
        loop {
            let s = self.status();
            if done(&s) {
                return s;
            }
            assert!(std::time::Instant::now() < deadline, "{what}: not within {limit:?}: {s}");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn state(&self) -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(&self.state).expect("state file")).expect("state JSON")
    }
}

impl Drop for UpNetwork {
    fn drop(&mut self) {
        let mut pids = self.current_pids();
        pids.extend(self.pids.iter().copied());
        let _ = KillOnDrop(pids);
    }
}

/// Waits for a child started with piped output, up to `limit` (then kills it), and returns its output.
pub fn wait_output(mut child: std::process::Child, limit: Duration) -> Output {
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline && matches!(child.try_wait(), Ok(None)) {
        std::thread::sleep(Duration::from_millis(100));
    }
    if matches!(child.try_wait(), Ok(None)) {
        let _ = child.kill();
    }
    child.wait_with_output().expect("output")
}

pub mod browser;
