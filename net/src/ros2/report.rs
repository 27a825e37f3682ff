//! An agent's tick report as the ROS 2 messages it publishes: its estimate as a
//! `PoseWithCovarianceStamped` and its detector as one `DiagnosticStatus` on `/diagnostics`.
//! Only what the agent itself computed goes out (never the collector's ground truth).

use super::msgs::{
    Covariance36, DiagnosticArray, DiagnosticStatus, Header, KeyValue, Point, Pose, PoseWithCovariance,
    PoseWithCovarianceStamped, Quaternion, Time,
};
use super::{node_name, FRAME, NAMESPACE};
use crate::messages::TickReportMsg;

/// The variance of what an estimate does not estimate (its orientation): large, as ROS 2
/// consumers read "unknown"; a negative one would break their arithmetic.
pub const UNKNOWN_VARIANCE: f64 = 1e9;

/// The position block of a dkf covariance given as its 6 x 6 upper triangle, row by row.
fn position_block(upper: &[f64; 21]) -> [[f64; 3]; 3] {
    // Row r of the upper triangle starts at r * 6 - r * (r - 1) / 2 and holds columns r..6.
    let at = |r: usize, c: usize| {
        let (r, c) = if r <= c { (r, c) } else { (c, r) };
        upper[r * 6 - r * r.saturating_sub(1) / 2 + (c - r)]
    };
    std::array::from_fn(|r| std::array::from_fn(|c| at(r, c)))
}

/// The pose covariance of a report: the dkf's position covariance where it has one, else the
/// error bound squared on the diagonal (a bound, not a standard deviation: say so to users);
/// orientation unknown.
pub fn covariance(report: &TickReportMsg) -> [f64; 36] {
    let mut c = [0.0; 36];
    match &report.covariance {
        Some(upper) => {
            let p = position_block(upper);
            for r in 0..3 {
                for k in 0..3 {
                    c[r * 6 + k] = p[r][k];
                }
            }
        }
        None => {
            for r in 0..3 {
                c[r * 6 + r] = report.error_bound * report.error_bound;
            }
        }
    }
    for r in 3..6 {
        c[r * 6 + r] = UNKNOWN_VARIANCE;
    }
    c
}

/// The estimate of `report`, stamped `unix_ns`.
pub fn estimate(report: &TickReportMsg, unix_ns: i64) -> PoseWithCovarianceStamped {
    let [x, y, z, ..] = report.estimate;
    PoseWithCovarianceStamped {
        header: Header { stamp: Time::from_unix_ns(unix_ns), frame_id: FRAME.into() },
        pose: PoseWithCovariance {
            pose: Pose { position: Point { x, y, z }, orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 } },
            covariance: Covariance36(covariance(report)),
        },
    }
}

/// The detector's status name of agent `agent`.
pub fn status_name(agent: u32) -> String {
    format!("{NAMESPACE}/{}/detector", node_name(agent))
}

fn number(x: f64) -> String {
    // Rust's shortest round-trip form: parsing it back gives the same f64.
    format!("{x}")
}

/// The detector of `report`, stamped `unix_ns`: WARN when the agent flagged its own range.
pub fn diagnostics(report: &TickReportMsg, unix_ns: i64) -> DiagnosticArray {
    let agent = report.agent.0;
    let suspects: Vec<String> = report.suspects.iter().map(|a| a.0.to_string()).collect();
    let message = if report.flagged {
        "flagged: its own range judged attacked".to_string()
    } else if suspects.is_empty() {
        "ok".to_string()
    } else {
        format!("ok; neighbours suspected: {}", suspects.join(", "))
    };
    let kv = |key: &str, value: String| KeyValue { key: key.into(), value };
    DiagnosticArray {
        header: Header { stamp: Time::from_unix_ns(unix_ns), frame_id: String::new() },
        status: vec![DiagnosticStatus {
            level: if report.flagged { DiagnosticStatus::WARN } else { DiagnosticStatus::OK },
            name: status_name(agent),
            message,
            hardware_id: node_name(agent),
            values: vec![
                kv("tick", report.tick.0.to_string()),
                kv("flagged", report.flagged.to_string()),
                kv("statistic", report.statistic.map(number).unwrap_or_default()),
                kv("threshold", number(report.threshold)),
                kv("suspects", suspects.join(",")),
                kv("error_bound", number(report.error_bound)),
                kv("reacquired", report.reacquired.to_string()),
            ],
        }],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_position_block_is_read_from_the_upper_triangle() {
        // Entry (r, c) of a symmetric 6 x 6 is 10 r + c for r <= c.
        let mut upper = [0.0; 21];
        let mut n = 0;
        for r in 0..6 {
            for c in r..6 {
                upper[n] = (10 * r + c) as f64;
                n += 1;
            }
        }
        assert_eq!(position_block(&upper), [[0.0, 1.0, 2.0], [1.0, 11.0, 12.0], [2.0, 12.0, 22.0]]);
    }
}
