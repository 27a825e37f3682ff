//! Starting and stopping the processes of a distributed run, by PID only.

use anyhow::{bail, Context, Result};
use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Where the cotrack binaries are: `COTRACK_BIN_DIR`, else next to this executable.
pub fn bin_dir() -> Result<PathBuf> {
    if let Some(dir) = std::env::var_os("COTRACK_BIN_DIR") {
        return Ok(PathBuf::from(dir));
    }
    let exe = std::env::current_exe().context("locating the cotrack executable")?;
    Ok(exe.parent().map(Path::to_path_buf).unwrap_or_default())
}

pub fn binary(name: &str) -> Result<PathBuf> {
    let path = bin_dir()?.join(name);
    if !path.is_file() {
        bail!(
            "{} not found (build the workspace first: cargo build --release --workspace, or set COTRACK_BIN_DIR)",
            path.display()
        );
    }
    Ok(path)
}

/// A free TCP port on loopback (the router binds it right after).
pub fn free_port() -> Result<u16> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").context("finding a free port on 127.0.0.1")?;
    Ok(listener.local_addr()?.port())
}

/// Waits until something accepts connections on 127.0.0.1:`port`.
pub fn wait_for_port(port: u16, timeout: Duration) -> Result<()> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    bail!("nothing listens on 127.0.0.1:{port} after {timeout:?}")
}

/// The prefix of the names the routers' processes are launched and recorded under
/// (`router-0`, `router-1`): the processes that do not leave on the shutdown message, so
/// stopping a run treats them apart.
pub const ROUTER: &str = "router";

/// Whether a process of this name is one of a network's routers.
pub fn is_router(name: &str) -> bool {
    name.strip_prefix(ROUTER).is_some_and(|rest| rest.is_empty() || rest.starts_with('-'))
}

pub struct Spawned {
    pub name: String,
    pub child: Child,
}

/// The processes of one run. Dropping it kills whatever is still running.
pub struct Launcher {
    log_dir: PathBuf,
    detached: bool,
    pub children: Vec<Spawned>,
}

impl Launcher {
    /// `detached`: children get their own process group and outlive this process (`cotrack up`).
    pub fn new(log_dir: &Path, detached: bool) -> Result<Launcher> {
        std::fs::create_dir_all(log_dir).with_context(|| format!("cannot create {}", log_dir.display()))?;
        Ok(Launcher { log_dir: log_dir.to_path_buf(), detached, children: Vec::new() })
    }

    pub fn spawn(&mut self, name: &str, program: &Path, args: &[String]) -> Result<u32> {
        let log_path = self.log_dir.join(format!("{name}.log"));
        let log = File::create(&log_path).with_context(|| format!("cannot create {}", log_path.display()))?;
        self.spawn_logging(name, program, args, log)
    }

    /// Starts `name` again after it died: its log goes on after a line that says so, so that
    /// what it wrote before it crashed stays.
    pub fn spawn_again(&mut self, name: &str, program: &Path, args: &[String]) -> Result<u32> {
        use std::io::Write;
        let log_path = self.log_dir.join(format!("{name}.log"));
        let mut log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .with_context(|| format!("cannot open {}", log_path.display()))?;
        let _ = writeln!(log, "--- cotrack supervise: {name} started again ---");
        self.spawn_logging(name, program, args, log)
    }

    fn spawn_logging(&mut self, name: &str, program: &Path, args: &[String], log: File) -> Result<u32> {
        let mut command = Command::new(program);
        command.args(args).stdin(Stdio::null()).stdout(log.try_clone()?).stderr(log);
        // Each child gets its own credential on its command line; none inherits ours.
        command.env_remove("COTRACK_CREDENTIALS");
        if self.detached {
            command.process_group(0);
        } else {
            command.arg("--die-with-parent");
        }
        let child = command.spawn().with_context(|| format!("starting {} ({})", name, program.display()))?;
        let pid = child.id();
        self.children.push(Spawned { name: name.to_string(), child });
        Ok(pid)
    }

    pub fn pids(&self) -> Vec<(String, u32)> {
        self.children.iter().map(|s| (s.name.clone(), s.child.id())).collect()
    }

    /// Names of children that have exited, with their status.
    pub fn exited(&mut self) -> Vec<(String, std::process::ExitStatus)> {
        self.children
            .iter_mut()
            .filter_map(|s| s.child.try_wait().ok().flatten().map(|st| (s.name.clone(), st)))
            .collect()
    }

    /// The children that have exited since the last call, with their status; they are no
    /// longer this launcher's.
    pub fn reap(&mut self) -> Vec<(String, std::process::ExitStatus)> {
        let mut gone = Vec::new();
        self.children.retain_mut(|s| match s.child.try_wait() {
            Ok(Some(status)) => {
                gone.push((s.name.clone(), status));
                false
            }
            _ => true,
        });
        gone
    }

    /// Waits up to `grace` for the children whose names `which` selects to exit.
    pub fn wait_for(&mut self, which: impl Fn(&str) -> bool, grace: Duration) {
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline
            && self.children.iter_mut().any(|s| which(&s.name) && matches!(s.child.try_wait(), Ok(None)))
        {
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits up to `grace` for every child to exit, then kills (SIGKILL, by PID) and reaps the rest.
    pub fn stop_all(&mut self, grace: Duration) {
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline && self.children.iter_mut().any(|s| matches!(s.child.try_wait(), Ok(None))) {
            std::thread::sleep(Duration::from_millis(20));
        }
        for s in &mut self.children {
            if matches!(s.child.try_wait(), Ok(None)) {
                let _ = s.child.kill();
            }
            let _ = s.child.wait();
        }
        self.children.clear();
    }

    /// Stops a run told to shut down: every child but the routers leaves on the shutdown
    /// message, so waits up to `grace` for those, then sends the routers SIGTERM (they serve
    /// until told otherwise) and gives them a bounded moment before `stop_all` kills what is left.
    /// Waiting the whole grace for a router that was never going to leave cost every lockstep
    /// network 3 s.
    pub fn stop_after_shutdown(&mut self, grace: Duration) {
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline
            && self.children.iter_mut().any(|s| !is_router(&s.name) && matches!(s.child.try_wait(), Ok(None)))
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        for s in &mut self.children {
            if is_router(&s.name) && matches!(s.child.try_wait(), Ok(None)) {
                terminate(s.child.id());
            }
        }
        self.stop_all(Duration::from_secs(2));
    }

    /// Lets the children run on after this launcher is gone.
    pub fn detach(mut self) -> Vec<(String, u32)> {
        let pids = self.pids();
        self.children.clear();
        pids
    }
}

impl Drop for Launcher {
    /// Also for `cotrack up` when it fails half-way: only `detach` leaves children running.
    fn drop(&mut self) {
        self.stop_all(Duration::ZERO);
    }
}

/// Whether a process with this PID still exists (and is not a zombie).
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat.rsplit(')').next().and_then(|rest| rest.split_whitespace().next()) != Some("Z"),
        Err(_) => false,
    }
}

/// Sends SIGKILL to a PID we started.
pub fn kill(pid: u32) {
    let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), nix::sys::signal::Signal::SIGKILL);
}

/// Sends SIGTERM to a PID we started.
pub fn terminate(pid: u32) {
    let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), nix::sys::signal::Signal::SIGTERM);
}
