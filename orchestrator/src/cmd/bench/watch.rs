//! `cotrack bench watch`: what the dashboard costs a running network. One `cotrack up`
//! network, three windows of the same length: without a page, with `cotrack watch` and a
//! headless browser showing it, and without again; the CPU of the run's own processes in each
//! (from /proc), the watch process's and the browser's beside it, and the ticks per second.

use anyhow::{bail, Context, Result};
use clap::Args;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct WatchBench {
    /// Seconds of each window.
    #[arg(long, default_value_t = 20)]
    pub seconds: u64,
    /// The browser that shows the page, headless (Debian's chromium).
    #[arg(long, default_value = "chromium")]
    pub browser: PathBuf,
    /// The network's scenario.
    #[arg(long, default_value = "scenarios/default.toml")]
    pub scenario: PathBuf,
}

/// CPU seconds so far of a process (user + system), 0 once it is gone.
fn cpu_s(pid: u32) -> f64 {
    // /proc counts in USER_HZ, which Linux keeps at 100 on x86 and ARM whatever the kernel's HZ.
    let ticks_per_s = 100.0;
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { return 0.0 };
    // Fields after the command name (which may hold spaces): state is the 3rd, utime the 14th.
    let fields: Vec<&str> = stat.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    let field = |n: usize| fields.get(n - 3).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (field(14) + field(15)) / ticks_per_s
}

/// `root` and every process below it.
fn tree(root: u32) -> Vec<u32> {
    let mut parents = Vec::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Some(pid) = entry.file_name().to_str().and_then(|n| n.parse::<u32>().ok()) else { continue };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else { continue };
        let ppid =
            stat.rsplit(')').next().and_then(|r| r.split_whitespace().nth(1)).and_then(|p| p.parse::<u32>().ok());
        if let Some(ppid) = ppid {
            parents.push((pid, ppid));
        }
    }
    let mut all = vec![root];
    let mut k = 0;
    while k < all.len() {
        let parent = all[k];
        all.extend(parents.iter().filter(|(_, pp)| *pp == parent).map(|(p, _)| *p));
        k += 1;
    }
    all
}

fn total_cpu(pids: &[u32]) -> f64 {
    pids.iter().map(|p| cpu_s(*p)).sum()
}

/// What this bench started, stopped when it ends (also on an error).
struct Started {
    cotrack: PathBuf,
    state: PathBuf,
    up: bool,
    children: Vec<Child>,
}

impl Drop for Started {
    fn drop(&mut self) {
        for child in &mut self.children {
            let _ = child.kill();
            let _ = child.wait();
        }
        if self.up {
            let _ = Command::new(&self.cotrack)
                .arg("down")
                .env("COTRACK_STATE", &self.state)
                .stdout(Stdio::null())
                .status();
        }
    }
}

fn network_tick(cotrack: &Path, state: &Path) -> Result<u64> {
    let out = Command::new(cotrack)
        .args(["status", "--json"])
        .env("COTRACK_STATE", state)
        .output()
        .context("cotrack status")?;
    let status: serde_json::Value = serde_json::from_slice(&out.stdout).context("cotrack status --json")?;
    status["tick"].as_u64().context("the status has no tick")
}

pub fn run(b: WatchBench) -> Result<()> {
    let cotrack = std::env::current_exe().context("the cotrack binary")?;
    let dir = std::env::temp_dir().join(format!("cotrack-bench-watch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let state = dir.join("up.json");
    let mut started = Started { cotrack: cotrack.clone(), state: state.clone(), up: false, children: Vec::new() };
    let up = Command::new(&cotrack)
        .arg("up")
        .arg(&b.scenario)
        .arg("--out")
        .arg(dir.join("up"))
        .env("COTRACK_STATE", &state)
        .stdout(Stdio::null())
        .status()
        .context("cotrack up")?;
    if !up.success() {
        bail!("cotrack up {} failed", b.scenario.display());
    }
    started.up = true;
    let state_json: serde_json::Value = serde_json::from_slice(&std::fs::read(&state).context("the state file")?)?;
    let run_pids: Vec<u32> = state_json["pids"]
        .as_array()
        .map(|a| a.iter().filter_map(|p| p[1].as_u64().map(|x| x as u32)).collect())
        .unwrap_or_default();
    let window = Duration::from_secs(b.seconds);
    let measure = |extra: &[u32]| -> Result<(f64, f64, f64)> {
        let (t0, run0, extra0, at) =
            (network_tick(&cotrack, &state)?, total_cpu(&run_pids), total_cpu(extra), Instant::now());
        std::thread::sleep(window);
        let (t1, run1, extra1) = (network_tick(&cotrack, &state)?, total_cpu(&run_pids), total_cpu(extra));
        let s = at.elapsed().as_secs_f64();
        Ok(((run1 - run0) / s, (extra1 - extra0) / s, (t1 - t0) as f64 / s))
    };
    eprintln!("{} processes of the run; windows of {} s", run_pids.len(), b.seconds);
    let before = measure(&[])?;
    let mut watch = Command::new(&cotrack)
        .args(["watch", "--port", "0"])
        .env("COTRACK_STATE", &state)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .context("cotrack watch")?;
    let stdout = watch.stdout.take().context("watch's stdout")?;
    let watch_pid = watch.id();
    started.children.push(watch);
    let mut reader = BufReader::new(stdout);
    let mut line = String::new();
    reader.read_line(&mut line).context("reading watch's address")?;
    // Whatever else it prints, read and dropped, so that it never writes into a closed pipe.
    std::thread::spawn(move || std::io::copy(&mut reader, &mut std::io::sink()));
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .with_context(|| format!("no address in {line:?}"))?
        .to_string();
    let browser = Command::new(&b.browser)
        .args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--window-size=1400,1100",
        ])
        .arg(format!("--user-data-dir={}", dir.join("browser").display()))
        .arg(&url)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .with_context(|| format!("starting {} (install Debian's chromium, or pass --browser)", b.browser.display()))?;
    let browser_pid = browser.id();
    started.children.push(browser);
    // The page loads and connects before the window starts.
    std::thread::sleep(Duration::from_secs(3));
    let browser_tree = tree(browser_pid);
    let (with_run, with_watch, with_ticks) = measure(&[watch_pid])?;
    for child in &mut started.children {
        if let Ok(Some(status)) = child.try_wait() {
            bail!("process {} (cotrack watch or the browser) exited during the window: {status}", child.id());
        }
    }
    let browser_cpu = {
        let (c0, at) = (total_cpu(&browser_tree), Instant::now());
        std::thread::sleep(Duration::from_secs(2));
        (total_cpu(&browser_tree) - c0) / at.elapsed().as_secs_f64()
    };
    for child in &mut started.children {
        let _ = child.kill();
        let _ = child.wait();
    }
    started.children.clear();
    std::thread::sleep(Duration::from_secs(2));
    let after = measure(&[])?;
    let baseline = (before.0 + after.0) / 2.0;
    println!("{:<32} {:>16} {:>12}", "window", "run CPU (cores)", "ticks/s");
    println!("{:<32} {:>16.3} {:>12.2}", "without the page", before.0, before.2);
    println!("{:<32} {:>16.3} {:>12.2}", "with cotrack watch and a page", with_run, with_ticks);
    println!("{:<32} {:>16.3} {:>12.2}", "without the page, again", after.0, after.2);
    println!(
        "the page adds {:+.1}% to the run's CPU (against the mean of the two windows without; they differ by {:.1}%)",
        100.0 * (with_run / baseline - 1.0),
        100.0 * (after.0 / before.0 - 1.0).abs()
    );
    println!("besides the run: cotrack watch {:.3} cores, the headless browser {:.3} cores", with_watch, browser_cpu);
    Ok(())
}
