//! A live network's recording (`cotrack up --record`, `cotrack deploy compose --record`) read
//! back: what `cotrack status` showed, tick by tick.
#![allow(dead_code, reason = "each test file uses a part")]

use std::path::Path;

/// The first tick of the run of ticks ending at or after `from` in which `holds` is true for
/// the agent's row, looked for backwards from `from` (the tick a status showed it at).
fn run_start(
    ticks: &[cotrack_experiment::recording::messages::AgentTicks],
    agent: u32,
    from: u32,
    holds: impl Fn(&cotrack_experiment::recording::messages::AgentRow) -> bool,
) -> Option<u32> {
    let row =
        |tick: u32| ticks.iter().find(|t| t.tick == tick)?.agents.iter().find(|r| r.agent == Some(agent)).cloned();
    let mut start = None;
    let mut tick = from;
    while let Some(r) = row(tick) {
        if !holds(&r) {
            break;
        }
        start = Some(tick);
        if tick == 0 {
            break;
        }
        tick -= 1;
    }
    start
}

/// A `cotrack up --record` file after `cotrack down`: every tick from its first to its last
/// once and in order, and for each of `victims` the first ticks of its attack and of its flag
/// as the status `shown` gave them (`attacked_since`, `flagged_since`), read from the recorded
/// rows; `left`, an agent told to leave at a tick, has no rows 10 ticks after it.
pub fn assert_live_recording(recording: &Path, shown: &serde_json::Value, victims: &[u32], left: Option<(u32, u32)>) {
    let read = cotrack_experiment::recording::read(recording).expect("the recording reads");
    assert_eq!(read.runs.len(), 1, "one run in a live recording");
    let run = &read.runs[0].1;
    let ticks: Vec<u32> = run.agents.iter().map(|t| t.tick).collect();
    let (first, last) = (ticks[0], *ticks.last().expect("ticks"));
    assert_eq!(ticks, (first..=last).collect::<Vec<u32>>(), "every tick from {first} to {last}, once, in order");
    assert!(last - first > 30, "ticks {first}..{last} recorded");
    for &agent in victims {
        let since = |key: &str| crate::status::since(shown, key, u64::from(agent)).expect("since") as u32;
        let (attacked, flagged) = (since("attacked_since"), since("flagged_since"));
        // The agent's own latest report when the status was taken: its flag's run ends there.
        let shown_tick = shown["reported"]
            .as_array()
            .and_then(|r| r.iter().find(|p| p[0] == agent))
            .and_then(|p| p[1].as_u64())
            .expect("the victim reported") as u32;
        assert_eq!(run_start(&run.agents, agent, shown_tick, |r| r.attacked), Some(attacked), "agent {agent}'s attack");
        assert_eq!(run_start(&run.agents, agent, shown_tick, |r| r.flagged), Some(flagged), "agent {agent}'s flag");
    }
    // The agent that left: its rows end within 10 ticks of when it was told to go, and the
    // ticks after go on being recorded without it.
    let Some((gone, told_at)) = left else { return };
    let has = |t: &&cotrack_experiment::recording::messages::AgentTicks| t.agents.iter().any(|r| r.agent == Some(gone));
    let its_last = run.agents.iter().filter(has).map(|t| t.tick).max().expect("agent rows");
    assert!(its_last <= told_at + 10, "agent {gone}, told to leave at tick {told_at}, reported until {its_last}");
    let without: Vec<usize> = run.agents.iter().filter(|t| t.tick > its_last).map(|t| t.agents.len()).collect();
    assert!(
        without.len() >= 3 && without.iter().filter(|n| **n >= 15).count() >= 3,
        "ticks after agent {gone} left, with their rows: {without:?}"
    );
}

/// The recorded rows of a lockstep deployment equal its results' ticks.csv for the run
/// `label`: the estimate, statistic, threshold and flag of every agent at every tick, to the bit.
pub fn assert_rows_equal_ticks_csv(recording: &Path, ticks_csv: &Path, label: &str) {
    let read = cotrack_experiment::recording::read(recording).expect("the recording reads");
    let (_, table) = cotrack_experiment::output::read_ticks_csv(ticks_csv).expect("ticks.csv");
    let expected: Vec<&cotrack_experiment::runs::TickRow> =
        table.get(label).expect("the run in ticks.csv").values().flatten().collect();
    let recorded: Vec<cotrack_experiment::runs::TickRow> =
        read.runs[0].1.agents.iter().flat_map(|t| t.agents.iter().map(|r| r.to_tick_row(t.tick))).collect();
    assert_eq!(recorded.len(), expected.len(), "a row for every agent at every tick");
    for (r, e) in recorded.iter().zip(expected) {
        let bits = |x: &[f64; 6]| x.map(f64::to_bits);
        let at = format!("tick {} agent {:?}", e.tick, e.agent);
        assert_eq!((r.tick, r.agent), (e.tick, e.agent), "{at}: rows in order");
        assert_eq!(bits(&r.estimate), bits(&e.estimate), "{at}: estimate");
        assert_eq!(r.statistic.map(f64::to_bits), e.statistic.map(f64::to_bits), "{at}: statistic");
        assert_eq!(r.threshold.map(f64::to_bits), e.threshold.map(f64::to_bits), "{at}: threshold");
        assert_eq!((r.flagged, r.attacked), (e.flagged, e.attacked), "{at}: flag and attack");
    }
}

/// A live recording's wire (`cotrack up --record --record-wire`) against its own ticks: every
/// payload decodes; every recorded agent row is the report the wire carried for it, to the bit;
/// every recorded tick has its `tick`, `truth` and each reporting agent's measurement on the
/// wire; each victim's injections are on exactly the ticks the attacker's log names it; and
/// the agent that left sends nothing past the tick after its last report.
pub fn assert_live_wire(recording: &Path, victims: &[u32], left: Option<u32>) {
    use cotrack_net::channels::Channel;
    use std::collections::{BTreeMap, BTreeSet};
    let read = cotrack_experiment::recording::read(recording).expect("the recording reads");
    let run = &read.runs[0].1;
    assert!(!run.wire.is_empty(), "no wire recorded");
    let run_id = run.wire[0].run_id.clone();
    let keys = cotrack_net::keys::Keys::new(&run_id).expect("run id");
    // (channel name, tick) -> decoded messages
    let mut on: BTreeMap<(String, u64), Vec<serde_json::Value>> = BTreeMap::new();
    for w in &run.wire {
        let key = format!("cotrack/{run_id}/{}", w.name);
        let channel = Channel::of_key(&keys, &key).unwrap_or_else(|| panic!("{key} is no key of the run"));
        let body = channel.decode(&run_id, &w.bytes).unwrap_or_else(|e| panic!("{key} at {} ns: {e}", w.nanos));
        let tick = body["tick"].as_u64().or_else(|| body["Tick"]["tick"].as_u64());
        on.entry((w.name.clone(), tick.unwrap_or(u64::MAX))).or_default().push(body);
    }
    let ticks: Vec<u64> = run.agents.iter().map(|t| u64::from(t.tick)).collect();
    for t in &run.agents {
        let k = u64::from(t.tick);
        for key in ["tick", "truth"] {
            assert_eq!(on.get(&(key.to_string(), k)).map(Vec::len), Some(1), "tick {k}: one {key} on the wire");
        }
        for row in t.agents.iter().filter(|r| r.gap.is_none()) {
            let i = row.agent.expect("an agent's row");
            assert!(on.contains_key(&(format!("measurement/{i}"), k)), "tick {k}: agent {i}'s measurement");
            let reports = on.get(&(format!("report/{i}"), k)).unwrap_or_else(|| panic!("tick {k}: agent {i}'s report"));
            let sent: Vec<f64> = serde_json::from_value(reports[0]["Tick"]["estimate"].clone()).expect("estimate");
            let recorded = row.estimate.expect("a reported estimate");
            assert_eq!(
                sent.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                recorded.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                "tick {k}: agent {i}'s row is not the report on the wire"
            );
            assert_eq!(reports[0]["Tick"]["flagged"], row.flagged, "tick {k}: agent {i}'s flag");
        }
    }
    // Ticks the attacker logged inside the recording (its first and last may be cut off).
    let logged: BTreeMap<u64, BTreeSet<u64>> = on
        .iter()
        .filter(|((key, k), _)| key == "attack/log" && ticks.first() < Some(k) && ticks.last() > Some(k))
        .map(|((_, k), logs)| {
            (*k, logs[0]["attacked"].as_array().expect("attacked").iter().filter_map(|a| a.as_u64()).collect())
        })
        .collect();
    for &v in victims {
        let injected: BTreeSet<u64> =
            logged.keys().copied().filter(|k| on.contains_key(&(format!("injection/{v}"), *k))).collect();
        let attacked: BTreeSet<u64> =
            logged.iter().filter(|(_, a)| a.contains(&u64::from(v))).map(|(k, _)| *k).collect();
        assert!(!attacked.is_empty(), "agent {v} was never attacked on the wire");
        assert_eq!(injected, attacked, "agent {v}: ticks injected against ticks the attacker logged");
    }
    let Some(gone) = left else { return };
    let last_report =
        on.keys().filter(|(key, k)| *key == format!("report/{gone}") && *k != u64::MAX).map(|(_, k)| *k).max();
    let last_report = last_report.expect("agent reports");
    // It may have been stopped inside the tick after its last report, not later.
    let after: Vec<&(String, u64)> =
        on.keys().filter(|(key, k)| *key == format!("agent/{gone}") && *k > last_report + 1).collect();
    assert!(after.is_empty(), "agent {gone} sent after the tick after its last report (tick {last_report}): {after:?}");
}
