//! `cotrack watch` end to end: the token gate, the replay of a finished run against its
//! ticks.csv, and the live page in a headless Chromium against `cotrack up`: 20 agents on the
//! map, an attack started from the page flagged within 5 ticks, stopped, cleared. Screenshots
//! go to target/test-artifacts/. Every process is stopped by PID, also on failure.

mod common;

use common::browser::{Browser, Watch};
use common::{assert_all_gone, cotrack, run_bounded, serial, stderr, UpNetwork};
use std::collections::BTreeMap;
use std::time::Duration;

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime")
}

/// Flagged agents per tick of one run in a ticks.csv.
fn flagged_by_tick(csv: &str, run: &str) -> BTreeMap<u64, Vec<u64>> {
    let mut out: BTreeMap<u64, Vec<u64>> = BTreeMap::new();
    for line in csv.lines().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        if c[0] != run || c[3].is_empty() {
            continue;
        }
        let tick: u64 = c[2].parse().expect("tick");
        let entry = out.entry(tick).or_default();
        if c[14] == "1" {
            entry.push(c[3].parse().expect("agent"));
        }
    }
    out
}

#[test]
fn the_replay_shows_the_flags_of_ticks_csv_and_wants_the_token() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("case5");
    let mut sim = cotrack();
    sim.args([
        "sim",
        "scenarios/case5.toml",
        "--algorithm",
        "alg2",
        "--set",
        "ticks=60",
        "--out",
        dir.to_str().expect("utf-8"),
        "--quiet",
        "--no-plots",
    ]);
    let out = run_bounded(sim, Duration::from_secs(60));
    assert!(out.status.success(), "{}", stderr(&out));
    let csv = std::fs::read_to_string(dir.join("ticks.csv")).expect("ticks.csv");
    let label = csv.lines().nth(1).and_then(|l| l.split(',').next()).expect("a row").to_string();
    let expected = flagged_by_tick(&csv, &label);
    assert!(expected.values().any(|f| !f.is_empty()), "case 5 flags someone");

    let watch = Watch::start(&[dir.to_str().expect("utf-8")], None);
    for path in ["/", "/api/replay", "/events", "/?token=wrong", &format!("/?token={}x", watch.token)] {
        let (code, body) = watch.get(path);
        assert_eq!(code, 401, "{path} without the token: {body}");
        assert!(!body.contains("<html"), "{path}: the page itself leaked");
    }
    let (code, page) = watch.get(&format!("/?token={}", watch.token));
    assert!(code == 200 && page.contains("cotrack watch"), "{code}");
    for outside in [
        "src=\"http",
        "href=\"http",
        "src=\"//",
        "href=\"//",
        "url(http",
        "@import",
        "fetch(\"http",
        "EventSource(\"http",
    ] {
        assert!(!page.contains(outside), "the page fetches nothing from outside: {outside}");
    }
    let (code, body) = watch.get(&format!("/api/replay?token={}", watch.token));
    assert_eq!(code, 200, "{body}");
    let frames: Vec<serde_json::Value> = serde_json::from_str(&body).expect("frames");
    assert_eq!(frames.len(), expected.len(), "one frame per tick");
    for frame in &frames {
        let tick = frame["tick"].as_u64().expect("tick");
        assert_eq!(common::ids(&frame["flagged"]), expected[&tick], "tick {tick}: the replay's flags are ticks.csv's");
        assert_eq!(frame["agents"].as_array().expect("agents").len(), 20);
        assert!(frame["truth"].is_array(), "the true target, redrawn from the seed");
    }

    // The page itself, in a browser: the slider at several ticks shows ticks.csv's flags.
    runtime().block_on(async {
        let browser = Browser::start().await;
        browser.client.goto(&watch.url).await.expect("opens the page");
        browser.wait_until("the replay loaded", "return document.body.dataset.ticks == '60'", Duration::from_secs(20)).await;
        let flagged_ticks: Vec<u64> = expected.iter().filter(|(_, f)| !f.is_empty()).map(|(t, _)| *t).collect();
        let checked: Vec<u64> = [1, flagged_ticks[0], *flagged_ticks.last().expect("one"), flagged_ticks[flagged_ticks.len() / 2]].into();
        for tick in checked {
            let index = frames.iter().position(|f| f["tick"] == tick).expect("a frame of the tick");
            browser.eval(&format!("const s = document.getElementById('slider'); s.value = {index}; s.dispatchEvent(new Event('input')); return true")).await;
            let shown = browser.eval("return [...document.querySelectorAll('#map circle.agent[data-flagged=\"1\"]')].map(c => Number(c.dataset.agent))").await;
            let shown: Vec<u64> = common::ids(&shown);
            assert_eq!(shown, expected[&tick], "tick {tick}: the page's flagged agents");
            assert_eq!(browser.eval("return document.body.dataset.tick").await, serde_json::json!(tick.to_string()));
        }
        browser.screenshot("watch-replay.png").await;
        browser.close().await;
    });
}

#[test]
fn the_live_page_attacks_an_agent_and_sees_it_flagged_then_cleared() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let (net, out) = UpNetwork::start(tmp.path(), "scenarios/default.toml", &[]);
    assert!(out.status.success(), "cotrack up failed: {}", stderr(&out));
    let watch = Watch::start(&[], Some(&net.state));
    assert_eq!(watch.get("/events").0, 401, "the push channel wants the token too");
    assert_eq!(watch.get("/?token=0").0, 401, "a wrong token");
    let stop_all = r#"{"action":"stop"}"#;
    for path in ["/api/attack".to_string(), format!("/api/attack?token={}0", watch.token)] {
        let (code, body) = common::browser::http(&watch.base, "POST", &path, stop_all);
        assert_eq!(code, 401, "{path}: the attack endpoint wants the token: {body}");
    }
    let victim = 11;
    runtime().block_on(async {
        let browser = Browser::start().await;
        browser.client.goto(&watch.url).await.expect("opens the page");
        browser.wait_until("20 agents on the map", "return document.querySelectorAll('#map circle.agent').length == 20", Duration::from_secs(20)).await;
        browser.wait_until("ten updates", "return Number(document.body.dataset.updates || 0) >= 10", Duration::from_secs(10)).await;
        let flagged_before = browser.eval(&format!("return document.querySelector('#map circle.agent[data-agent=\"{victim}\"]').dataset.flagged")).await;
        assert_eq!(flagged_before, serde_json::json!("0"), "agent {victim} is not flagged before the attack");
        browser.screenshot("watch-live-before.png").await;
        browser.type_into("victims", &victim.to_string()).await;
        let shown_before: u64 = browser.eval("return Number(document.body.dataset.tick)").await.as_u64().expect("tick");
        browser.click("attack-start").await;
        browser.wait_until("the attack was sent", "return document.getElementById('attack-result').textContent.startsWith('sent')", Duration::from_secs(10)).await;
        let flagged = format!("return document.querySelector('#map circle.agent[data-agent=\"{victim}\"]').dataset.flagged == '1'");
        browser.wait_until("the victim flagged", &flagged, Duration::from_secs(10)).await;
        // The delay from the frames the page holds (the attacker's ground truth and the victim's
        // own flag in each): the moments the page is asked are a busy machine's. It is counted
        // in the victim's own reports under attack before the flagged one: an agent slower than
        // dt skips ticks, which it never sees, and in a hand-in CI on a loaded machine the
        // victim was attacked from tick 119 and flagged at 127, the run's ticks between skipped.
        let first = format!(
            "const a = history.find(f => f.agents[{victim}].attacked); const fl = a && history.find(f => f.tick >= a.tick && f.agents[{victim}].flagged); \
             const before = a && fl ? history.filter(f => f.tick >= a.tick && f.tick < fl.tick && f.agents[{victim}].reported).length : null; \
             return [a ? a.tick : null, fl ? fl.tick : null, before]"
        );
        let ticks = browser.eval(&first).await;
        let (attacked, flagged_at) = (ticks[0].as_u64().expect("an attacked frame"), ticks[1].as_u64().expect("a flagged frame"));
        let reports_before = ticks[2].as_u64().expect("the victim's reports before the flag");
        eprintln!("attack sent from the page when it showed tick {shown_before}: agent {victim} attacked from tick {attacked}, flagged from tick {flagged_at}, after {reports_before} of its reports under attack");
        assert!(attacked > shown_before, "the attack began after it was sent: tick {attacked}, the page showed {shown_before}");
        assert!(reports_before <= 5, "flagged at tick {flagged_at}, attacked from {attacked}: {reports_before} of the victim's reports under attack before");
        browser.screenshot("watch-live-attacked.png").await;
        // Any zenoh client with the CLI's credential reads the same telemetry: the Python example.
        let python = common::browser::python_with_zenoh();
        let mut example = std::process::Command::new(python);
        example.current_dir(common::workspace()).args(["examples/watch.py", "--ticks", "100", "--validate", "--timeout", "20"]).env("COTRACK_STATE", &net.state);
        let printed = run_bounded(example, Duration::from_secs(90));
        let text = String::from_utf8_lossy(&printed.stdout).into_owned();
        eprintln!("examples/watch.py printed {} lines, the last: {:?} {}", text.lines().count(), text.lines().last(), stderr(&printed));
        assert!(printed.status.success(), "examples/watch.py failed: {}", stderr(&printed));
        let ticks: Vec<&str> = text.lines().filter(|l| l.starts_with("tick")).collect();
        assert_eq!(ticks.len(), 100, "a hundred ticks printed");
        assert!(text.contains("100 ticks, one message each, all valid against the schema"), "every message valid, none missing or repeated");
        assert!(ticks.iter().all(|l| l.contains(&format!("attacked [{victim}]"))), "the attacked agent in every tick");
        assert!(ticks.iter().any(|l| l.split("flagged [").nth(1).is_some_and(|f| f.split(']').next().is_some_and(|ids| ids.split(", ").any(|i| i == victim.to_string())))), "the victim flagged in the example's output");
        browser.click("attack-stop").await;
        let cleared = format!("return document.querySelector('#map circle.agent[data-agent=\"{victim}\"]').dataset.flagged == '0' && document.querySelectorAll('#map circle.ring').length == 0");
        browser.wait_until("the flag cleared", &cleared, Duration::from_secs(10)).await;
        browser.screenshot("watch-live-cleared.png").await;
        // Every tick of the 10-a-second run reached the page, and it is not behind the network.
        // The page is read after `cotrack status` has answered: that command starts a process
        // and opens a session, and a page read before it was compared with a network that had
        // gone on meanwhile (5 ticks in a hand-in CI on a busy machine).
        let network = net.status()["tick"].as_u64().expect("tick");
        let shown: u64 = browser.eval("return Number(document.body.dataset.tick)").await.as_u64().expect("tick");
        let (updates, gaps) = (browser.eval("return Number(document.body.dataset.updates)").await, browser.eval("return Number(document.body.dataset.gaps)").await);
        eprintln!("the page: {updates} updates, {gaps} ticks missing, showing tick {shown} with the network at {network}");
        assert_eq!(gaps, serde_json::json!(0), "ticks missing on the page");
        assert!(updates.as_u64().is_some_and(|u| u >= 100), "{updates} updates");
        assert!(shown + 3 >= network, "the page shows tick {shown}, the network is at {network}");
        browser.close().await;
    });
    drop(watch);
    let out = net.cotrack(&["down"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_all_gone(&net.pids);
}
