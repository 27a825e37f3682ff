use super::*;
use crate::information::prior_covariance;
use proptest::prelude::*;

#[test]
fn wmsr_by_hand() {
    // own 5, neighbours 1, 4, 6, 9, 100 with F = 1: above 5 are 6, 9, 100 -> 100 goes;
    // below are 1, 4 -> 1 goes. Kept 4, 6, 9: 5 - 0.1 * ((5-4) + (5-6) + (5-9)) = 5.4.
    let values = [1.0, 4.0, 6.0, 9.0, 100.0];
    assert_eq!(kept(5.0, &values, 1), [false, true, true, true, false]);
    let own = State::repeat(5.0);
    let neighbours: Vec<State> = values.iter().map(|v| State::repeat(*v)).collect();
    let next = wmsr_step(&own, &neighbours, 0.1, 1);
    assert!((next[0] - 5.4).abs() < 1e-12 && (next[5] - 5.4).abs() < 1e-12, "{next:?}");
    // F = 2: one value above, fewer than F, so it goes; three below, the two smallest go.
    assert_eq!(kept(5.0, &[1.0, 2.0, 3.0, 9.0], 2), [false, false, true, false]);
    // Equal to one's own is never trimmed; ties above break by position.
    assert_eq!(kept(5.0, &[5.0, 7.0, 7.0], 1), [true, true, false]);
    // F = 0 is plain consensus, to the bit.
    let plain = crate::consensus::consensus_step(&own, &neighbours, 0.1);
    assert_eq!(wmsr_step(&own, &neighbours, 0.1, 0), plain);
}

#[test]
fn a_trimmed_hull_ignores_f_inflated_hulls() {
    let point = |v: f64| Hull::point(&State::repeat(v));
    let own = point(0.0);
    let mut liar = point(0.0);
    liar.max = [1e6; 6];
    liar.min = [-1e6; 6];
    let merged = merge_hulls(&own, &[point(1.0), liar, point(-2.0)], 1);
    assert_eq!((merged.max[0], merged.min[0]), (1.0, -2.0));
    // Plain max/min (F = 0) takes the liar's.
    assert_eq!(merge_hulls(&own, &[point(1.0), liar, point(-2.0)], 0).max[3], 1e6);
    // With F or fewer hulls nothing can be trusted beyond one's own.
    assert_eq!(merge_hulls(&own, &[liar], 1), own);
}

fn pair_at(x: f64, weight: f64) -> Information {
    Information::of_estimate(&State::new(x, x, x, 0.0, 0.0, 0.0), &prior_covariance(5.0), weight)
        .expect("positive definite")
}

#[test]
fn a_trimmed_information_round_leaves_out_the_liar() {
    let own = pair_at(0.0, 0.05);
    let honest = [pair_at(1.0, 0.05), pair_at(-1.0, 0.05), pair_at(0.5, 0.05)];
    // A liar far away, and one claiming a hundred times the confidence at a plausible estimate.
    let far = pair_at(40.0, 0.05);
    let sure = pair_at(0.2, 5.0);
    let mut all = honest.to_vec();
    all.push(far);
    let next = information_step(&own, &all, 0.1, 1);
    let (x, _) = next.estimate(1.0).expect("positive definite");
    assert!(x[0].abs() < 1.0, "the far liar pulled the estimate to {}", x[0]);
    let mut all = honest.to_vec();
    all.push(sure);
    let next = information_step(&own, &all, 0.1, 1);
    assert!(next.matrix.trace() < 2.0 * own.matrix.trace(), "the confident liar's weight got in");
    // By hand: every honest pair has the own pair's matrix, so the cap is its trace and the
    // liar's pair is scaled by 0.05 / 5 to the same matrix; the round leaves the matrix as it
    // is and moves the estimate as an honest neighbour at 0.2 would.
    assert!((next.matrix - own.matrix).norm() < 1e-12 * own.matrix.norm(), "capped to an honest confidence");
    let as_honest = information_step(&own, &[honest.as_slice(), &[pair_at(0.2, 0.05)]].concat(), 0.1, 1);
    assert!((next.vector - as_honest.vector).norm() < 1e-12 * as_honest.vector.norm());
    // Without trimming both get in.
    let plain = information_step(&own, &[honest.as_slice(), &[far]].concat(), 0.1, 0);
    assert!(plain.estimate(1.0).expect("pd").0[0] > 3.0);
}

/// By hand, F = 1, equal confidence (so the cap scales nobody), estimates on the diagonal: the
/// squared distances go as the square of the offset. Neighbours at 1.0, 0.9 and 0.5: the
/// furthest (1.0) is within 1.5 times the second's (0.81 x 1.5 = 1.215 >= 1) and stays; at 1.0,
/// 0.7 and 0.5 it is not (0.49 x 1.5 = 0.735 < 1) and is left out, as W-MSR would.
#[test]
fn the_furthest_pair_stays_when_the_honest_spread_covers_it() {
    let own = pair_at(0.0, 0.05);
    let close = [pair_at(1.0, 0.05), pair_at(0.9, 0.05), pair_at(0.5, 0.05)];
    let all_in = crate::information::consensus_step(&own, close.iter().copied(), 0.1);
    assert_eq!(information_step(&own, &close, 0.1, 1), all_in);
    let spread = [pair_at(1.0, 0.05), pair_at(0.7, 0.05), pair_at(0.5, 0.05)];
    let without_furthest = crate::information::consensus_step(&own, spread[1..].iter().copied(), 0.1);
    assert_eq!(information_step(&own, &spread, 0.1, 1), without_furthest);
}

proptest! {
    /// With at most F liars among the neighbours, each component of a W-MSR round stays within
    /// one's own and the honest neighbours' values, whatever the liars send.
    #[test]
    fn wmsr_stays_inside_the_honest_hull(
        own in -50.0f64..50.0,
        honest in prop::collection::vec(-50.0f64..50.0, 1..8),
        lies in prop::collection::vec(prop_oneof![-1e9f64..1e9, Just(1e12), Just(-1e12)], 0..3),
        at in 0usize..8,
    ) {
        let f = lies.len();
        let mut values = honest.clone();
        for (n, lie) in lies.iter().enumerate() {
            values.insert((at + n) % (values.len() + 1), *lie);
        }
        let eps = 0.99 / values.len() as f64;
        let neighbours: Vec<State> = values.iter().map(|v| State::repeat(*v)).collect();
        let next = wmsr_step(&State::repeat(own), &neighbours, eps, f)[0];
        let low = honest.iter().copied().fold(own, f64::min);
        let high = honest.iter().copied().fold(own, f64::max);
        prop_assert!(low - 1e-9 <= next && next <= high + 1e-9, "{next} outside [{low}, {high}]");
    }
}

#[test]
fn a_trimmed_mean_by_hand() {
    // 1, 2, 3, 1000 with F = 1: 1 and 1000 go, the mean of 2 and 3 is 2.5.
    let values: Vec<State> = [1.0, 1000.0, 2.0, 3.0].iter().map(|v| State::repeat(*v)).collect();
    assert_eq!(trimmed_mean(&values, 1), Some(State::repeat(2.5)));
    // F = 0 is the plain mean; too few to trim F each way trims fewer (two: none; three: one).
    assert_eq!(trimmed_mean(&values, 0), Some(State::repeat(1006.0 / 4.0)));
    assert_eq!(trimmed_mean(&values[..2], 1), Some(State::repeat(500.5)));
    assert_eq!(trimmed_mean(&values[..3], 2), Some(State::repeat(2.0)));
    assert_eq!(trimmed_mean(&[], 1), None);
    // Per component: a liar extreme in one component only is trimmed in that one.
    let mut mixed = values.clone();
    mixed[1] = State::new(2.0, 1000.0, 2.0, 2.0, 2.0, 2.0);
    let mean = trimmed_mean(&mixed, 1).expect("values");
    assert_eq!((mean[0], mean[1]), (2.0, 2.5));
}
