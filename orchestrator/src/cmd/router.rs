//! `cotrack router`: a zenoh session in router mode inside our own binary (no separate zenohd
//! build), listening on explicit endpoints, multicast scouting off.

use anyhow::Result;
use clap::Args;
use cotrack_net::args::Mode;
use cotrack_net::ZenohArgs;

#[derive(Args)]
pub struct RouterArgs {
    /// Exit when the parent process dies.
    #[arg(long)]
    pub die_with_parent: bool,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

pub fn run(mut args: RouterArgs) -> Result<()> {
    if args.die_with_parent {
        cotrack_net::process::die_with_parent();
    }
    args.zenoh.mode = Some(args.zenoh.mode.unwrap_or(Mode::Router));
    if args.zenoh.listen.is_empty() && args.zenoh.config.is_none() {
        args.zenoh.listen.push("tcp/127.0.0.1:7447".into());
    }
    let runtime = cotrack_net::runtime()?;
    runtime.block_on(async {
        let session = cotrack_net::open(&args.zenoh).await?;
        eprintln!("cotrack router: listening on {:?}", args.zenoh.listen);
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
        let why = tokio::select! {
            _ = tokio::signal::ctrl_c() => "interrupted",
            _ = term.recv() => "SIGTERM",
        };
        eprintln!("cotrack router: {why}: shutting down");
        let _ = session.close().await;
        Ok(())
    })
}
