//! The `dkf` in the agent (after Kamal et al.'s information-weighted
//! consensus): each tick it predicts its state and covariance, turns the prior into an
//! information pair weighted 1/N and adds its own range's information, runs the L rounds as
//! consensus on the pairs (which tends to the network's average, 1/N of the centralised
//! information), and takes N times the result as its posterior. The start-up phase runs the
//! same consensus on the initial estimates, so the agents start from their average, as the
//! CKF does.

use super::*;
use crate::bias::BiasTracker;
use crate::config::ConsensusWeights;
use crate::cross_check;
use crate::information::{self, Information};
use nalgebra::{Matrix6, Vector3};

/// The filter's state between and within ticks.
#[derive(Clone, Debug)]
pub(super) struct Filter {
    pub(super) params: InformationParams,
    pub(super) position: Vector3<f64>,
    /// The neighbours' positions, in ascending id order (for their ranges' NIS).
    neighbour_positions: Vec<Vector3<f64>>,
    /// Each neighbour's weight in a plain round, by slot (`eps` or Metropolis).
    weights: Vec<f64>,
    /// `P_i` after the last fusion.
    pub(super) covariance: Matrix6<f64>,
    /// `(v_i, V_i)` after the rounds closed so far.
    pub(super) pair: Information,
    /// The tick's prediction, kept for a fusion that cannot be used.
    predicted: (State, Matrix6<f64>),
    /// The CUSUM of the own range's NIS.
    cusum: f64,
    /// The own range's bias while it is flagged.
    bias: BiasTracker,
}

impl Filter {
    /// `neighbours` in ascending id order; `eps` is the uniform weight.
    pub(super) fn new(
        params: InformationParams,
        position: Vector3<f64>,
        neighbours: &[Neighbour],
        eps: f64,
        initial: &State,
    ) -> Option<Filter> {
        let covariance = information::prior_covariance(params.x0_sigma);
        let pair = Information::of_estimate(initial, &covariance, 1.0 / f64::from(params.agents))?;
        let degree = neighbours.len() as u32;
        let weights = neighbours
            .iter()
            .map(|n| match params.weights {
                ConsensusWeights::Eps => eps,
                ConsensusWeights::Metropolis => 1.0 / f64::from(1 + degree.max(n.degree)),
            })
            .collect();
        let neighbour_positions = neighbours.iter().map(|n| n.position).collect();
        Some(Filter {
            params,
            position,
            neighbour_positions,
            weights,
            covariance,
            pair,
            predicted: (*initial, covariance),
            cusum: 0.0,
            bias: BiasTracker::default(),
        })
    }
}

/// Above this median NIS of the neighbours' ranges the prediction, not a range, is what is
/// wrong: the chi-square (1 degree) 95% quantile, which the median of a clean tick's NIS
/// (about 0.45) stays far below, and which a target that changes its velocity soon exceeds.
const PREDICTION_GUARD: f64 = 3.84;

impl Agent {
    fn filter(&mut self) -> &mut Filter {
        self.filter.as_mut().expect("the dkf's agent has a filter")
    }

    /// Stage 0 of a tick: predict, weight the prior by 1/N, add the own range's information.
    pub(super) fn dkf_measurement_update(&mut self, inbox: &Inbox) {
        let inputs = std::mem::take(&mut self.inputs);
        let dt = self.params.dt;
        if self.adopt_neighbours_mean(inbox) == Some(Return::Rejoined) {
            // Back from an absence, with the prior's uncertainty (a skip keeps its own: see
            // `Agent::skip_to`).
            let filter = self.filter();
            filter.covariance = information::prior_covariance(filter.params.x0_sigma);
            filter.cusum = 0.0;
            filter.bias.reset();
        }
        let predicted = self.predicted();
        let age = self.information_age();
        let params = self.filter().params;
        // What it was sure of before the gap: its prediction one tick ahead, as on any tick.
        self.begin_reacquiring(|agent| {
            gap::largest_position_variance(&information::predict_covariance_over(
                &agent.filter().covariance,
                dt,
                params.sigma_w,
                1,
            ))
        });
        // After a gap the covariance grows over every tick that passed.
        let mut covariance = information::predict_covariance_over(&self.filter().covariance, dt, params.sigma_w, age);
        // Where the ranges are linearised and tested: the prediction, or after a gap the
        // position the neighbours' ranges fix.
        let reacquired_at = self.dkf_reacquisition(inbox, &predicted, &covariance, params.sigma_r);
        self.mind_stale_neighbours(inbox, false);
        let reacquired = reacquired_at.is_some();
        let at = match reacquired_at {
            Some(fixed) => {
                self.outcome.reacquired = true;
                self.stats.reacquisitions += 1;
                fixed
            }
            None => predicted,
        };
        let filter = self.filter();
        let weight = 1.0 / f64::from(params.agents);
        let prior = match Information::of_estimate(&predicted, &covariance, weight) {
            Some(prior) => prior,
            None => {
                // Rounding cannot make A P A^T + Q indefinite unless P already was: start over.
                covariance = information::prior_covariance(params.x0_sigma);
                Information::of_estimate(&predicted, &covariance, weight).expect("the prior is positive definite")
            }
        };
        let range = inputs.own_range.map(|r| r + inputs.injection.as_ref().map_or(0.0, |v| v[0]));
        let own_sigma = inputs.own_sigma.unwrap_or(params.sigma_r);
        let nis = range.and_then(|r| information::range_nis(&at, &covariance, &filter.position, r, own_sigma));
        // The neighbours' ranges (each clean to this agent, or attacked only in its owner's
        // channel) tell a wrong range from a wrong prediction: when the target manoeuvres,
        // every range disagrees with the prediction, and none may be flagged for it.
        let other_ranges: Vec<(Vector3<f64>, f64)> =
            inbox.ranges().iter().zip(&filter.neighbour_positions).filter_map(|(r, p)| Some((*p, (*r)?))).collect();
        let mut others: Vec<f64> = other_ranges
            .iter()
            .filter_map(|(p, r)| information::range_nis(&at, &covariance, p, *r, params.sigma_r))
            .collect();
        let typical = crate::metrics::median(&mut others);
        // A stale prediction that a fix replaced is not trusted either.
        let prediction_trusted = !reacquired && typical.is_none_or(|m| m <= PREDICTION_GUARD);
        // The own range against the position the neighbours' ranges alone fix (no prediction
        // in it): after a manoeuvre the prediction is wrong for a while along the directions
        // some ranges see and others do not, which their median does not catch.
        let start = Vector3::new(at[0], at[1], at[2]);
        let fit = cross_check::fit_position_robust(&start, &other_ranges, params.sigma_r, params.nis_threshold);
        let check =
            fit.as_ref().zip(range).and_then(|(f, r)| cross_check::check_range(f, &filter.position, r, own_sigma));
        let cross = check.map(|c| c.nis());
        let mut flagged = false;
        // What was held against the threshold, reported as the tick's statistic.
        let mut tested = nis;
        match (nis, cross) {
            (Some(nis), Some(cross)) => {
                // A range is flagged when it is off the neighbours' ranges and off the
                // prediction too (the smaller of the two statistics), or off the neighbours'
                // alone when the prediction is what is wrong: a manoeuvre moves the one, an
                // outlier among the neighbours' ranges the other, a wrong own range both. The
                // CUSUM sums the same statistic's excess over its mean (1). Capped at the
                // threshold: its flag clears at the first tick the excess is below the drift
                // again (an attack's end), not after the sum has drained.
                let statistic = if prediction_trusted { nis.min(cross) } else { cross };
                tested = Some(statistic);
                filter.cusum = (filter.cusum + statistic - 1.0 - params.cusum_drift).clamp(0.0, params.cusum_threshold);
                // A range that fails the test or the CUSUM is left out of the update, as
                // Algorithm 2 does.
                flagged = statistic > params.nis_threshold || filter.cusum >= params.cusum_threshold;
            }
            (Some(nis), None) if prediction_trusted => {
                // Too few neighbours' ranges to fix a position: the NIS, and the CUSUM of its
                // excess over their median (a shared cause adds nothing).
                let excess = nis - typical.unwrap_or(0.0);
                filter.cusum = (filter.cusum + excess - params.cusum_drift).clamp(0.0, params.cusum_threshold);
                flagged = nis > params.nis_threshold || filter.cusum >= params.cusum_threshold;
            }
            (Some(_), None) => filter.cusum = 0.0,
            (None, _) => {}
        }
        let variance = own_sigma * own_sigma;
        let usable = match range {
            Some(r) if !flagged => Some((r, variance)),
            Some(r) if params.compensate => {
                // A flagged range less its learnt bias, if that agrees with the prediction
                // too (a range flagged against neighbours' ranges that are wrong would learn
                // their error; the prediction, the network's, tells).
                let correction = filter.bias.flagged(check.as_ref(), params.nis_threshold);
                correction.map(|c| (r - c.bias, variance + c.variance)).filter(|(r, v)| {
                    prediction_trusted
                        && information::range_nis(&at, &covariance, &filter.position, *r, v.sqrt())
                            .is_some_and(|n| n <= params.nis_threshold)
                })
            }
            _ => None,
        };
        if !flagged {
            filter.bias.clean();
        }
        let compensated = flagged && usable.is_some();
        let measured =
            usable.and_then(|(r, v)| information::range_information_with_variance(&at, &filter.position, r, v));
        filter.pair = match &measured {
            Some(info) => prior.add(info),
            None => prior,
        };
        filter.predicted = (predicted, covariance);
        if nis.is_none() {
            self.stats.measurements_missing += 1;
        }
        if compensated {
            self.stats.ranges_compensated += 1;
        }
        self.estimate = predicted;
        self.outcome.threshold = params.nis_threshold;
        self.outcome.mismatch_used = 0.0;
        self.outcome.flagged = flagged;
        self.outcome.gain = None;
        self.outcome.statistic = tested;
    }

    /// One round: the pair moves towards the neighbours' (ascending id; a missing one is left out).
    pub(super) fn dkf_consensus_step(&mut self, inbox: &Inbox) {
        let eps = self.params.eps;
        let f = self.params.resilient_f as usize;
        if f == 0 {
            let filter = self.filter();
            filter.pair = if filter.params.weights == ConsensusWeights::Eps {
                information::consensus_step(&filter.pair, inbox.information_by_slot().map(|(_, pair)| pair), eps)
            } else {
                let weights = &filter.weights;
                information::weighted_consensus_step(
                    &filter.pair,
                    inbox.information_by_slot().map(|(slot, pair)| (pair, weights[slot])),
                )
            };
        } else {
            let neighbours: Vec<Information> =
                inbox.information_by_slot().filter(|(slot, _)| self.trusted(*slot)).map(|(_, p)| p).collect();
            let trim = self.trim_after_exclusion();
            let filter = self.filter();
            filter.pair = crate::resilient::information_step(&filter.pair, &neighbours, eps, trim);
        }
    }

    /// After the last round: `x = V^{-1} v`, `P = (N V)^{-1}`; the prediction if `V` is not
    /// positive definite (counted).
    pub(super) fn dkf_fuse(&mut self) {
        let filter = self.filter();
        let fused = filter.pair.estimate(f64::from(filter.params.agents));
        let (x, p) = match fused {
            Some(fused) => fused,
            None => filter.predicted,
        };
        filter.covariance = p;
        if fused.is_none() {
            self.stats.fusions_unusable += 1;
        }
        self.estimate = x;
    }
}
