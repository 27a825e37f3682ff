use cotrack_core::{ckf, config::*, metrics, sim::*, world::World};
fn main() {
    let mut c = Config::default();
    let args: Vec<String> = std::env::args().skip(1).collect();
    for a in &args { let (k, v) = parse_assignment(a).unwrap(); c.set(&k, &v).unwrap(); }
    for seed in 1..=5 {
        let w = World::draw(&c, seed).unwrap();
        let mut line = format!("seed {seed} D={} ", w.graph.diameter());
        for alg in [Algorithm::Alg1, Algorithm::Alg2] {
            let out = run_consensus(&w, &c, alg, Delivery::Fifo).unwrap();
            let est: Vec<Vec<_>> = out.reports.iter().map(|r| r.iter().map(|x| x.estimate).collect()).collect();
            let (p, f) = metrics::average_msee(&est, &w.truth);
            let flagged: Vec<Vec<bool>> = out.reports.iter().map(|r| r.iter().map(|x| x.flagged).collect()).collect();
            let attacked: Vec<Vec<bool>> = (1..=w.ticks() as u32).map(|k| (0..w.agents()).map(|i| w.attacked(i, k)).collect()).collect();
            let d = metrics::detection(&flagged, &attacked, 20);
            let last = &out.reports[w.ticks()-1][0];
            line += &format!("{alg:?}: pos {p:.3} full {f:.3} tpr {:?} fpr {:?} fprw {:?} delay {:?}/{:?} miss {} | thr {:.2} stat {:?} f {:.2}; ", d.tpr, d.fpr.map(|x| (x*1000.0).round()/1000.0), d.fpr_after_warmup.map(|x| (x*1000.0).round()/1000.0), d.delay_mean, d.delay_max, d.episodes_missed, last.threshold, last.statistic.map(|s| (s*100.0).round()/100.0), last.mismatch_used);
        }
        let ranges: Vec<Vec<Option<f64>>> = w.measurements.iter().map(|r| r.iter().map(|m| m.range(c.signal_speed)).collect()).collect();
        let ck = ckf::run_ckf(&c, &w.positions, &w.initial_estimates, &ranges);
        let (p, _) = metrics::average_msee(&ck.iter().map(|x| vec![*x]).collect::<Vec<_>>(), &w.truth);
        line += &format!("ckf {p:.4}");
        println!("{line}");
    }
}
