//! Coming back after a gap (an outage, a run that went on while the agent was behind): what
//! the agent holds is older than one tick, so its prediction spans the time that really
//! passed, its uncertainty grows with that age, and a track the bound no longer vouches for is
//! started again from the neighbours' ranges instead of defended.
//!
//! Why an attacker cannot use re-acquisition to switch detection off:
//! - It happens only at the first tick after a gap of the agent's own (no measurement for at
//!   least two ticks), never because of what a measurement says: injected data cannot start
//!   it. Only a jammer that silences the agent can, and then once per silence.
//! - The fixed position rests on the neighbours' ranges alone, which the agent receives from
//!   them; the data injected into its own rows takes no part in it. A lying neighbour's range
//!   is trimmed with W-MSR's F.
//! - A track is re-acquired only where the grown bound says the prediction may be further off
//!   than the fix: after a gap of a tick or two (a loaded machine) the prediction is kept and
//!   tested as on any tick.
//! - The bound afterwards is the one the agent had before the gap, not `rho0` nor a worst
//!   case: the tick's own rows, and every later tick's, are tested against the usual tight
//!   threshold, so an attack that starts right after re-acquisition is flagged as it would
//!   have been without the gap.

use super::*;
use crate::fix;
use nalgebra::Vector3;

/// A track started again from a fix: the state (the fix's position, the predicted velocity),
/// the bound that goes with it, and the threshold its own rows are tested against.
pub(super) struct Reacquired {
    pub(super) state: State,
    pub(super) bound: f64,
    pub(super) threshold: f64,
}

impl Agent {
    /// Ticks since the information the agent holds was last corrected: 1 in a run without gaps.
    pub(super) fn information_age(&self) -> u32 {
        self.tick.0 - self.informed.0
    }

    /// The estimate carried by the motion model to the tick in hand: one `dt` in a run
    /// without gaps, the whole time since the tick it is of after one.
    pub(super) fn predicted(&self) -> State {
        let span = self.tick.0 - self.estimate_of.0;
        if span == 1 {
            ncv::predict(&self.estimate, self.params.dt)
        } else {
            ncv::predict(&self.estimate, self.params.dt * f64::from(span))
        }
    }

    /// `rho_{k-1}` for the tick in hand: the bound itself in a run without gaps; after a gap of
    /// `g` ticks, the bound carried through the `g - 1` ticks without a correction, each adding
    /// `b_w`. `A^m` is the transition over `m dt`, so `||A^m||_2` is its closed form, and
    /// `rho_j` becomes `||A^(g-1)|| rho_j + b_w sum_{m<g-1} ||A^m||`: this grows with the time
    /// that passed, whatever the number of skips it took.
    pub(super) fn bound_before(&self) -> f64 {
        let age = self.information_age();
        if age <= 1 {
            return self.error_bound;
        }
        let (dt, b_w) = (self.params.dt, self.params.b_w);
        let missed = age - 1;
        let noise: f64 = (0..missed).map(|m| ncv::transition_norm(dt * f64::from(m))).sum::<f64>() * b_w;
        ncv::transition_norm(dt * f64::from(missed)) * self.error_bound + noise
    }

    /// The velocity part of the grown bound: a fix sees no velocity, which an outage leaves as
    /// stale as the position, growing by at most `b_w` a tick.
    fn velocity_bound(&self) -> f64 {
        self.error_bound + self.params.b_w * f64::from(self.information_age().saturating_sub(1))
    }

    /// After a gap, the track started again from the neighbours' ranges of this tick, if the
    /// fix is worth more than the prediction: its worst-case bound (every range off by `b_v`,
    /// all in its weakest direction, plus `dt` of the stale velocity's) below `rho_before`, the
    /// grown one. `None` without a gap, with too few ranges to fix a point, or when the
    /// prediction is still the better of the two (a skipped tick or two on a loaded machine).
    ///
    /// The fix then stands where the tracked estimate stood, and so does its bound: the bound
    /// the agent had before the gap, against which the tick's own rows are tested. The fix
    /// rests on as many ranges of the noise `b_v` bounds as the tracked estimate did; its
    /// worst case (about 4 m on the default graphs) is far looser than its error (tenths of
    /// a metre), and held as the bound it let a 3 m attack through for ten ticks: measured on
    /// case 5 with an outage of ticks 51-150, alg2's TPR over ticks 151-200 was 0.667 with it,
    /// 0.803 with the bound from before the gap, and 0.785 without the outage.
    pub(super) fn reacquisition(&self, inbox: &Inbox, predicted: &State, rho_before: f64) -> Option<Reacquired> {
        let fixed = self.fix_after_gap(inbox)?;
        let p = &self.params;
        let worst = fixed.bound(p.b_v) + p.dt * self.velocity_bound();
        if !(worst < rho_before) {
            return None;
        }
        let mut state = *predicted;
        state.fixed_rows_mut::<3>(0).copy_from(&fixed.position);
        let threshold = detector::threshold(self.norm_a, self.error_bound, self.mismatch, p.b_w, p.b_v);
        Some(Reacquired { state, bound: self.error_bound, threshold })
    }

    /// After a gap, the position the neighbours' ranges of this tick fix (their liars' trimmed
    /// with W-MSR's F); `None` without a gap or with too few ranges.
    pub(super) fn fix_after_gap(&self, inbox: &Inbox) -> Option<fix::Fix> {
        if self.information_age() <= 1 {
            return None;
        }
        let ranges: Vec<(Vector3<f64>, f64)> = inbox
            .ranges()
            .iter()
            .enumerate()
            .filter_map(|(row, r)| Some((self.geometry.neighbour_position(row), (*r)?)))
            .collect();
        fix::from_ranges(&ranges, self.params.resilient_f as usize)
    }

    /// The dkf's re-acquisition: after a gap, if the prediction's position is less certain than
    /// the neighbours' ranges fix it (the largest eigenvalue of its covariance above the
    /// fix's), the ranges are linearised at the fixed position (with the predicted velocity)
    /// instead of at the prediction. Linearised tens of metres off, their information would
    /// mislead the first ticks; the prior keeps its mean and grown covariance, whose
    /// correlations let the ranges correct the stale velocity too.
    pub(super) fn dkf_reacquisition(
        &self,
        inbox: &Inbox,
        predicted: &State,
        covariance: &nalgebra::Matrix6<f64>,
        sigma_r: f64,
    ) -> Option<State> {
        let fixed = self.fix_after_gap(inbox)?;
        let fix_covariance = fixed.unit_covariance * (sigma_r * sigma_r);
        let predicted_position = covariance.fixed_view::<3, 3>(0, 0).into_owned();
        if !(predicted_position.symmetric_eigenvalues().max() > fix_covariance.symmetric_eigenvalues().max()) {
            return None;
        }
        let mut at = *predicted;
        at.fixed_rows_mut::<3>(0).copy_from(&fixed.position);
        Some(at)
    }
}
