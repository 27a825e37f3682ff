use super::*;

pub(crate) fn report(agent: u32, tick: u32) -> AgentReport {
    AgentReport::Tick(TickReportMsg {
        agent: AgentId(agent),
        tick: Tick(tick),
        estimate: [0.0; 6],
        statistic: None,
        threshold: 0.0,
        flagged: false,
        gain: None,
        mismatch_used: 0.0,
        error_bound: 0.0,
        messages_missed: 0,
        dropped: 0,
        stages_short: 0,
        round_us: Vec::new(),
        max_rss_kib: 0,
        missed_total: 0,
        fault_lost: 0,
        fault_delayed: 0,
        suspects: Vec::new(),
        lying: false,
        lying_since: None,
        reacquired: false,
        covariance: None,
        unmeasured_total: 0,
    })
}

#[test]
fn the_target_sims_leaving_does_not_end_the_run_before_its_last_reports() {
    let (quiet, t0) = (std::time::Duration::from_secs(2), std::time::Instant::now());
    let mut c = Collected::default();
    for agent in [0, 1] {
        c.on_presence(Presence::Joined(Role::Agent, Some(agent)));
    }
    c.on_presence(Presence::Joined(Role::TargetSim, None));
    c.on_truth(TruthMsg { tick: Tick(1), state: [0.0; 6], measurements: Vec::new() });
    c.attacked.insert(1, Vec::new());
    c.on_report(report(0, 1));
    c.on_presence(Presence::Left(Role::TargetSim, None));
    assert!(!c.finished(2, std::time::Instant::now(), quiet), "agent 1's report of tick 1 is still on its way");
    c.on_report(report(1, 1));
    assert!(
        c.finished(2, std::time::Instant::now(), quiet),
        "the target-sim stopped after tick 1 and every report is in"
    );
    let mut stalled = Collected::default();
    stalled.on_presence(Presence::Joined(Role::Agent, Some(0)));
    stalled.on_presence(Presence::Joined(Role::TargetSim, None));
    stalled.on_report(report(0, 1));
    stalled.on_presence(Presence::Left(Role::TargetSim, None));
    let reported = stalled.last_report_at.expect("a report");
    assert!(!stalled.finished(5, reported, quiet));
    assert!(stalled.finished(5, reported + quiet, quiet), "nothing more came for {quiet:?}");
    assert!(t0 <= reported);
}

#[test]
fn ticks_an_agent_did_not_report_count_as_skipped() {
    let mut c = Collected::default();
    for tick in [3, 4, 7, 8] {
        c.on_report(report(0, tick));
    }
    for tick in 3..=8 {
        c.on_report(report(1, tick));
    }
    assert_eq!(c.skipped(), vec![(0, 2)], "agent 0 skipped ticks 5 and 6; agent 1 none");
    assert_eq!(c.status("r", "realtime", 2, 0).skipped, vec![(0, 2)]);
}

#[test]
fn the_recent_msee_is_the_honest_agents_last_ticks() {
    let mut c = Collected::default();
    let at = |agent: u32, tick: u32, error: f64, lying: bool| {
        let AgentReport::Tick(mut r) = report(agent, tick) else { unreachable!() };
        r.estimate[0] = error;
        r.lying = lying;
        AgentReport::Tick(r)
    };
    assert_eq!(c.status("r", "realtime", 2, 0).recent_msee_pos, None);
    for tick in 1..=RECENT_TICKS + 5 {
        c.on_truth(TruthMsg { tick: Tick(tick), state: [0.0; 6], measurements: Vec::new() });
        // Agent 0 is 10 m off in the first 5 ticks, then 1 m; agent 1 lies 100 m off.
        c.on_report(at(0, tick, if tick <= 5 { 10.0 } else { 1.0 }, false));
        c.on_report(at(1, tick, 100.0, true));
    }
    let status = c.status("r", "realtime", 2, 0);
    assert_eq!(status.recent_msee_pos, Some(1.0), "only agent 0, only its last {RECENT_TICKS} ticks");
    assert!(status.running_msee_pos.expect("running") > 1000.0, "the running mean keeps everything");
}

#[test]
fn a_last_report_overtaken_by_the_token_still_counts() {
    let mut c = Collected::default();
    c.on_presence(Presence::Joined(Role::Agent, Some(4)));
    c.on_report(report(4, 199));
    c.on_presence(Presence::Left(Role::Agent, Some(4)));
    assert_eq!(c.left.get(&4), Some(&199));
    c.on_report(report(4, 200));
    assert_eq!(c.left.get(&4), Some(&200), "it left after reporting tick 200");
    assert!(crate::lockstep::dead_agents(&c, 200).is_empty());
    assert_eq!(crate::lockstep::dead_agents(&c, 300), vec![(4, 200)], "gone before the end of a longer run");
}

#[test]
fn status_says_since_when_an_agent_is_flagged_and_attacked() {
    let mut c = Collected::default();
    let at = |agent: u32, tick: u32, flagged: bool| {
        let AgentReport::Tick(mut r) = report(agent, tick) else { unreachable!() };
        r.flagged = flagged;
        AgentReport::Tick(r)
    };
    let log = |tick: u32, attacked: Vec<u32>| AttackLogMsg {
        tick: Tick(tick),
        attacked: attacked.into_iter().map(AgentId).collect(),
    };
    for tick in 1..=10 {
        c.on_attack_log(log(tick, if (4..=6).contains(&tick) || tick >= 8 { vec![5] } else { Vec::new() }));
        // Agent 5 is flagged at 2 (a false alarm), then from 5 with a gap at 7; it skips 9.
        if tick != 9 {
            c.on_report(at(5, tick, tick == 2 || (5..=6).contains(&tick) || tick >= 8));
        }
    }
    // The attacker's log of an older tick, late: it does not restart the attack.
    c.on_attack_log(log(7, Vec::new()));
    let status = c.status("r", "realtime", 1, 0);
    assert_eq!(status.attacked_since, vec![(5, 8)], "attacked again from tick 8");
    assert_eq!(status.flagged_since, vec![(5, 8)], "flagged again from its report of tick 8");
    // Agent 3 lies from tick 10 (its first report of lies is of 11); agent 0 suspects it from 12, agent 1 from 13 to 14 and
    // from 16, agent 2 at 12 only.
    for tick in 11..=17 {
        let AgentReport::Tick(mut liar) = report(3, tick) else { unreachable!() };
        liar.lying = true;
        liar.lying_since = Some(Tick(10));
        liar.suspects = vec![AgentId(0)];
        c.on_report(AgentReport::Tick(liar));
        for (by, suspects) in [(0, tick >= 12), (1, (13..=14).contains(&tick) || tick >= 16), (2, tick == 12)] {
            let AgentReport::Tick(mut r) = report(by, tick) else { unreachable!() };
            r.suspects = if suspects { vec![AgentId(3)] } else { Vec::new() };
            c.on_report(AgentReport::Tick(r));
        }
    }
    let status = c.status("r", "realtime", 4, 0);
    assert_eq!(
        (status.suspected, status.suspected_since),
        (vec![3], vec![(3, 12)]),
        "agent 0 since 12; the liar's own 'suspicion' does not count"
    );
    assert_eq!(status.byzantine_since, vec![(3, 10)], "its lies began at tick 10, which it did not report");
    c.on_report(at(5, 18, false));
    c.on_attack_log(log(18, Vec::new()));
    let status = c.status("r", "realtime", 1, 0);
    assert!(status.flagged_since.is_empty() && status.attacked_since.is_empty(), "{status:?}");
}

#[test]
fn status_keeps_an_agent_that_skipped_the_latest_ticks_but_not_one_long_silent() {
    let mut c = Collected::default();
    let flagged = |agent: u32, tick: u32| {
        let AgentReport::Tick(mut r) = report(agent, tick) else { unreachable!() };
        r.flagged = true;
        AgentReport::Tick(r)
    };
    c.on_report(flagged(1, 10));
    c.on_report(flagged(2, 9));
    c.on_report(report(0, 20));
    let status = c.status("r", "realtime", 3, 0);
    assert_eq!(status.flagged, vec![1], "agent 1's report is 10 ticks old (it skipped them), agent 2's 11 (silent)");
}
