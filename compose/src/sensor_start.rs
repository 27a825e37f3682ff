//! When a deployment whose agents take their ranges from sensors begins tick 1. Without a
//! target-sim nobody sends ticks: every agent, the attacker and every sensor count them from
//! one start time on the shared clock, written into `deployment.json`. A deployment started
//! by `cotrack deploy up` gets it then, a fixed lead after the containers start; one spread
//! over several hosts, or applied by kubectl, needs one fixed time given when it is written.

use anyhow::{bail, Context, Result};
use cotrack_net::deployment::Deployment;
use std::path::Path;
use std::str::FromStr;
use std::time::{SystemTime, UNIX_EPOCH};

/// The default lead: the routers become healthy, then the other containers start and finish
/// the start-up phase (about 10 s for 8 agents here). An agent that starts after tick 1 joins
/// the run at the tick in hand.
pub const AFTER_UP_S: f64 = 20.0;

/// The earliest Unix time taken as a start (September 2001): a smaller number is a lead
/// written without its `up+`.
const EARLIEST_UNIX_S: f64 = 1.0e9;

/// `--sensor-start`: `up+S`, or a Unix time in seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SensorStart {
    /// `S` seconds after `cotrack deploy up` starts the deployment, set again at each start.
    AfterUp(f64),
    /// At this Unix time, the same for every host that runs a part of the deployment.
    At(f64),
}

impl Default for SensorStart {
    fn default() -> SensorStart {
        SensorStart::AfterUp(AFTER_UP_S)
    }
}

impl FromStr for SensorStart {
    type Err = String;

    fn from_str(text: &str) -> Result<SensorStart, String> {
        let seconds = |s: &str| s.parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0);
        match text.strip_prefix("up+") {
            Some(after) => seconds(after)
                .map(SensorStart::AfterUp)
                .ok_or_else(|| format!("{text}: up+S takes seconds after deploy up, e.g. up+20")),
            // `+20` or `20` meant as a lead would otherwise be a start in 1970.
            None => seconds(text).filter(|t| *t >= EARLIEST_UNIX_S).map(SensorStart::At).ok_or_else(|| {
                format!("{text}: give up+S (seconds after deploy up, e.g. up+20) or a Unix time in seconds, e.g. $(( $(date +%s) + 120 ))")
            }),
        }
    }
}

pub fn now_unix_s() -> Result<f64> {
    Ok(SystemTime::now().duration_since(UNIX_EPOCH).context("the clock is before 1970")?.as_secs_f64())
}

/// The start written when the deployment is: a fixed time, or for `up+S` one `S` seconds from
/// now, which `deploy up` replaces.
pub fn written_start(start: SensorStart) -> Result<f64> {
    Ok(match start {
        SensorStart::At(t) => t,
        SensorStart::AfterUp(s) => now_unix_s()? + s,
    })
}

/// Sets the start of the deployment in `dir` to `after_s` seconds from now, as `deploy up`
/// does for `up+S`. `keep_future`: a start still ahead is left as it is (a second `deploy up
/// --services ...` of the same run joins the same clock).
pub fn start_at_up(dir: &Path, after_s: f64, keep_future: bool) -> Result<()> {
    let path = dir.join("deployment.json");
    let mut deployment = Deployment::load(&path)?;
    let now = now_unix_s()?;
    match deployment.sensor_start_unix_s {
        Some(t) if keep_future && t > now => return Ok(()),
        Some(_) => {}
        None => bail!("{}: the run takes its ranges from the target-sim, it has no sensor start", path.display()),
    }
    deployment.sensor_start_unix_s = Some(now + after_s);
    deployment.save(&path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_lead_after_up_or_a_unix_time_and_refuses_the_rest() {
        assert_eq!("up+20".parse(), Ok(SensorStart::AfterUp(20.0)));
        assert_eq!("up+0.5".parse(), Ok(SensorStart::AfterUp(0.5)));
        assert_eq!("1766670000".parse(), Ok(SensorStart::At(1_766_670_000.0)));
        for bad in ["", "up+", "up+-3", "up+NaN", "soon", "-5", "0", "inf", "+20", "20", "999999999"] {
            assert!(bad.parse::<SensorStart>().is_err(), "{bad:?} was taken");
        }
    }
}
