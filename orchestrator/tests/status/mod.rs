//! Reading `cotrack status --json` in the live tests of processes (`runtime.rs`) and of
//! containers (`compose.rs`): when an agent's flag, attack, lie or suspicion began, in the
//! run's own ticks, which a busy machine's wall clock cannot tell.
#![allow(dead_code)]

use serde_json::Value;

/// The first tick of agent `agent`'s current run under `key` (`flagged_since`,
/// `attacked_since`, `suspected_since`, `byzantine_since`), if it is in one.
pub fn since(s: &Value, key: &str, agent: u64) -> Option<u64> {
    s[key].as_array()?.iter().find(|p| p[0] == agent)?[1].as_u64()
}

/// Whether `liar` is the one compromised agent and both its lie's and its suspicion's first
/// ticks are known.
pub fn liar_suspected(s: &Value, liar: u64) -> bool {
    let compromised: Vec<u64> =
        s["byzantine"].as_array().map(|a| a.iter().filter_map(Value::as_u64).collect()).unwrap_or_default();
    since(s, "suspected_since", liar).is_some() && since(s, "byzantine_since", liar).is_some() && compromised == [liar]
}

/// The liar's first lying tick and first suspected tick in `s`, asserted: it lies only after
/// the tick it had reported in `before` (when it was told to), and is suspected within 5 ticks.
pub fn assert_suspected_within_5_ticks(before: &Value, s: &Value, liar: u64) -> (u64, u64) {
    let (lying_from, suspected_from) =
        (since(s, "byzantine_since", liar).expect("lying"), since(s, "suspected_since", liar).expect("suspected"));
    eprintln!("agent {liar} lies from tick {lying_from}, suspected from tick {suspected_from}");
    let reported = before["reported"]
        .as_array()
        .expect("reported")
        .iter()
        .find(|p| p[0] == liar)
        .and_then(|p| p[1].as_u64())
        .expect("the liar reported");
    assert!(lying_from > reported, "it lies after it was told to: {s}");
    assert!(
        (lying_from..=lying_from + 5).contains(&suspected_from),
        "agent {liar} lies from tick {lying_from}, suspected from tick {suspected_from}: {s}"
    );
    (lying_from, suspected_from)
}

/// Whether each of `agents` is attacked and flagged in `s`, both runs' first ticks known.
pub fn attacked_and_flagged(s: &Value, agents: &[u64]) -> bool {
    agents.iter().all(|a| since(s, "flagged_since", *a).is_some() && since(s, "attacked_since", *a).is_some())
}

/// Asserts in `s` that each of `agents` was attacked only after tick `sent_at` (when the
/// attack was sent) and flagged within 5 ticks of its attack's first tick.
pub fn assert_flagged_within_5_ticks(s: &Value, agents: &[u64], sent_at: u64) {
    for &agent in agents {
        let (attacked, flagged) =
            (since(s, "attacked_since", agent).expect("attacked"), since(s, "flagged_since", agent).expect("flagged"));
        eprintln!("agent {agent}: attacked from tick {attacked}, flagged from tick {flagged}");
        assert!(attacked > sent_at, "the attack began after it was sent: {s}");
        assert!(
            (attacked..=attacked + 5).contains(&flagged),
            "agent {agent} attacked from tick {attacked}, flagged from tick {flagged}: {s}"
        );
    }
}
