//! Simulator throughput (divan): `cargo bench -p cotrack-core`. Counters are agent-rounds:
//! agents x ticks x (L consensus rounds + 1 range exchange).

use cotrack_core::config::Config;
use cotrack_core::consensus;
use cotrack_core::ncv::State;
use cotrack_core::sim::{self, Algorithm, Delivery};
use cotrack_core::world::World;
use divan::counter::ItemsCount;
use divan::Bencher;

fn main() {
    divan::main();
}

fn config(agents: u32, p: f64, rounds: u32, eps: f64) -> Config {
    let mut c = Config::default();
    c.agents = agents;
    c.p = p;
    c.rounds = rounds;
    c.eps = eps;
    c
}

fn bench_run(bencher: Bencher, c: Config) {
    bench_algorithm(bencher, c, Algorithm::Alg2);
}

fn bench_algorithm(bencher: Bencher, c: Config, algorithm: Algorithm) {
    let world = World::draw(&c, 1).expect("connected");
    let agent_rounds = u64::from(c.agents) * u64::from(c.ticks) * u64::from(c.rounds + 1);
    bencher
        .counter(ItemsCount::new(agent_rounds))
        .bench(|| sim::run_consensus(&world, &c, algorithm, Delivery::Fifo).expect("runs"));
}

/// One N = 20, L = 20, 200-tick run of Algorithm 2.
#[divan::bench(sample_count = 20)]
fn n20_l20_200_ticks(bencher: Bencher) {
    bench_run(bencher, config(20, 0.5, 20, 0.04));
}

/// The same run with the dkf (27 floats a message, a 6x6 Cholesky per agent and tick).
#[divan::bench(sample_count = 20)]
fn n20_l20_200_ticks_dkf(bencher: Bencher) {
    bench_algorithm(bencher, config(20, 0.5, 20, 0.04), Algorithm::Dkf);
}

/// N = 1000 on a sparse graph (p = 0.01, mean degree about 10), L = 100, 200 ticks.
#[divan::bench(sample_count = 2, sample_size = 1)]
fn n1000_sparse_l100_200_ticks(bencher: Bencher) {
    bench_run(bencher, config(1000, 0.01, 100, 0.03));
}

/// One consensus round of one agent with 10 neighbours.
#[divan::bench]
fn consensus_round_10_neighbours(bencher: Bencher) {
    let own = State::repeat(1.0);
    let neighbours: Vec<State> = (0..10).map(|i| State::repeat(f64::from(i))).collect();
    bencher.bench(|| consensus::consensus_step(divan::black_box(&own), divan::black_box(&neighbours), 0.04));
}
