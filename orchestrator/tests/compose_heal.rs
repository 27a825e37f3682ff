//! A compose deployment's two meshed routers crashed and frozen, and the network healing: the
//! same measures as `resilience.rs` for `cotrack up` (shared in `heal`). Needs a Docker engine
//! and the base image, hence `#[ignore]`: the README's test command (`.ci/run`) runs it with
//! `--include-ignored`. It removes every image, container and network it made, also on failure.

mod deployed;
mod heal;

use deployed::{docker, ids, text, tick, Deployed, ONE_AT_A_TIME};
use std::time::{Duration, Instant};

/// The host PID of the router process in `container`.
fn router_pid(container: &str) -> u32 {
    let out = docker(&["top", container, "-eo", "pid,args"]);
    let listing = String::from_utf8_lossy(&out.stdout);
    let line = listing
        .lines()
        .find(|l| l.contains("cotrack router"))
        .unwrap_or_else(|| panic!("no router process in {container}: {}", text(&out)));
    line.split_whitespace().next().and_then(|p| p.parse().ok()).expect("a PID")
}

/// How often the engine has restarted `container`, counted once it runs again.
fn restarts_done(container: &str) -> u64 {
    let out = docker(&["inspect", "--format", "{{.RestartCount}} {{.State.Running}}", container]);
    let t = String::from_utf8_lossy(&out.stdout);
    let mut words = t.split_whitespace();
    let (count, running) = (words.next().and_then(|c| c.parse().ok()).unwrap_or(0), words.next() == Some("true"));
    if running {
        count
    } else {
        0
    }
}

/// Paused containers, unpaused on drop (also when the test fails while they are paused).
struct Paused<'a>(&'a [String]);

impl Drop for Paused<'_> {
    fn drop(&mut self) {
        let mut args = vec!["unpause"];
        args.extend(self.0.iter().map(String::as_str));
        let out = docker(&args);
        if !std::thread::panicking() {
            assert!(out.status.success(), "docker unpause: {}", text(&out));
        }
    }
}

/// A realtime deployment's two meshed routers, healed as a crash and a freeze are: the process
/// of the busy router's container killed from the host (`kill -9`, a crash that the restart
/// policy answers; `docker kill` would be a manual stop, which it ignores), then the other's
/// once it is back: the agents fail over, skip at most 5 s of ticks beyond windows without a
/// fault (the 2 s of `cotrack up` is not kept every time here), and nobody is flagged. Then both routers paused for 30 s: within 20 ticks of their
/// return the honest recent MSEE is under 2x its value before, and nobody is flagged.
#[test]
#[ignore = "needs a Docker engine and the base image (deploy/base-image.sh): cargo test -- --include-ignored"]
fn compose_routers_crashed_or_paused_heal() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    // The default scenario's 20 agents (in four agent hosts, to spare this machine's two cores),
    // as in the simulator's outage claims and the test of `cotrack up`. A sparse network heals
    // slower: 8 agents (2 to 3 neighbours each) are not back under 2x within 20 ticks of a
    // 30 s outage, in the simulator either (docs/src/failures.md).
    let deployed = Deployed::written_of(
        "routers",
        "scenarios/default.toml",
        20,
        &["--mode", "realtime", "--agents-per-process", "5"],
    );
    deployed.start(&[]);
    deployed.wait_status("all 20 agents past the warm-up", Duration::from_secs(90), |s| {
        ids(&s["alive"]).len() == 20 && tick(s) > 30
    });
    let status = || deployed.status();
    let sessions = |service: &str| {
        let out = deployed.compose(&["exec", "-T", service, "cat", "/proc/net/tcp"]);
        heal::sessions_on(&String::from_utf8_lossy(&out.stdout), 7447)
    };
    // The containers keep their ids across the restarts.
    let routers: Vec<String> = ["router-0", "router-1"].iter().map(|r| deployed.container(r)).collect();
    for _ in 0..2 {
        let counts: Vec<usize> = ["router-0", "router-1"].iter().map(|r| sessions(r)).collect();
        let busy = if counts[0] >= counts[1] { 0 } else { 1 };
        let name = format!("router-{busy}");
        // A session per agent (each proves its own identity), the target-sim's, the attacker's
        // and the collector's.
        assert!(counts[0] + counts[1] >= 23, "every process has a router: sessions {counts:?}");
        let (restarts, pid) = (restarts_done(&routers[busy]), router_pid(&routers[busy]));
        // What the network skips without a fault: windows right before and after the one with
        // it, as this network's own skips drift with the machine's load (0 to 9 ticks in 6 s
        // per agent, measured).
        let (before, _) = heal::window(&status, 20, || {});
        let (skips, flagged) = heal::window(&status, 20, || heal::signal(pid, "KILL"));
        let deadline = Instant::now() + Duration::from_secs(30);
        while restarts_done(&routers[busy]) <= restarts {
            assert!(Instant::now() < deadline, "{name}'s restart policy did not bring it back");
            std::thread::sleep(Duration::from_millis(200));
        }
        let (after, _) = heal::window(&status, 20, || {});
        heal::assert_went_on(
            &format!("{name}'s process killed ({} sessions)", counts[busy]),
            &skips,
            &heal::mean_of(&[&before, &after]),
            heal::SKIPS_ALLOWED,
            &flagged,
        );
        let other = format!("router-{}", 1 - busy);
        assert!(sessions(&other) >= 23, "{other} carries every process now");
    }
    heal::assert_heals_from_outage(&status, 20, "both routers paused for 30 s", || {
        let out = docker(&["pause", &routers[0], &routers[1]]);
        assert!(out.status.success(), "docker pause: {}", text(&out));
        let paused = Paused(&routers);
        std::thread::sleep(Duration::from_secs(30));
        drop(paused);
    });
}
