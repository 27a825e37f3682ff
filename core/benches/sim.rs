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

fn bench_algorithm(bencher: Bencher, c: Config, algorithm: Algorithm) {
    let world = World::draw(&c, 1).expect("connected");
    let agent_rounds = u64::from(c.agents) * u64::from(c.ticks) * u64::from(c.rounds + 1);
    bencher
        .counter(ItemsCount::new(agent_rounds))
        .bench(|| sim::run_consensus(&world, &c, algorithm, Delivery::Fifo).expect("runs"));
}

/// The paper's size: N = 20, p = 0.5, L = 20, 200 ticks.
fn paper_size() -> Config {
    config(20, 0.5, 20, 0.04)
}

/// N = 1000 on a sparse graph (p = 0.01, mean degree about 10), L = 100, 200 ticks.
fn thousand() -> Config {
    config(1000, 0.01, 100, 0.03)
}

/// N = 10 000, p = 0.001 (mean degree about 10), L = 20, 100 ticks.
fn ten_thousand() -> Config {
    let mut c = config(10_000, 0.001, 20, 0.03);
    c.ticks = 100;
    c
}

#[divan::bench(sample_count = 20)]
fn n20_l20_200_ticks_alg1(bencher: Bencher) {
    bench_algorithm(bencher, paper_size(), Algorithm::Alg1);
}

#[divan::bench(sample_count = 20)]
fn n20_l20_200_ticks_alg2(bencher: Bencher) {
    bench_algorithm(bencher, paper_size(), Algorithm::Alg2);
}

/// The dkf: 27 floats a message, a 6x6 Cholesky per agent and tick.
#[divan::bench(sample_count = 20)]
fn n20_l20_200_ticks_dkf(bencher: Bencher) {
    bench_algorithm(bencher, paper_size(), Algorithm::Dkf);
}

#[divan::bench(sample_count = 2, sample_size = 1)]
fn n1000_sparse_l100_200_ticks_alg2(bencher: Bencher) {
    bench_algorithm(bencher, thousand(), Algorithm::Alg2);
}

#[divan::bench(sample_count = 2, sample_size = 1)]
fn n1000_sparse_l100_200_ticks_dkf(bencher: Bencher) {
    bench_algorithm(bencher, thousand(), Algorithm::Dkf);
}

/// Tens of seconds a sample: `cargo bench -p cotrack-core -- n10000` to run it alone.
#[divan::bench(sample_count = 1, sample_size = 1)]
fn n10000_sparse_l20_100_ticks_alg2(bencher: Bencher) {
    bench_algorithm(bencher, ten_thousand(), Algorithm::Alg2);
}

/// One consensus round of one agent with 10 neighbours.
#[divan::bench]
fn consensus_round_10_neighbours(bencher: Bencher) {
    let own = State::repeat(1.0);
    let neighbours: Vec<State> = (0..10).map(|i| State::repeat(f64::from(i))).collect();
    bencher.bench(|| consensus::consensus_step(divan::black_box(&own), divan::black_box(&neighbours), 0.04));
}
