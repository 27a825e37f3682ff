pub mod bench;
pub mod bench_net;
pub mod live;
pub mod report;
pub mod router;
pub mod run;
pub mod sim;
