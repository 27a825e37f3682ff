//! The command line: one subcommand per file under `cmd/`.

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use std::process::ExitCode;

/// How `cotrack --help` groups the commands: by where a run happens. Every visible command is
/// in exactly one group (tested).
const GROUPS: [(&str, &[&str]); 3] = [
    ("Experiments in this process", &["sim", "compare", "replay", "wire", "report", "bench"]),
    ("A network of processes on this machine", &["run", "up", "status", "watch", "attack", "down"]),
    ("Containers and other machines", &["deploy", "router", "health"]),
];

/// The root command with its subcommands listed under [`GROUPS`]; the one-line descriptions
/// are the commands' own doc comments, so they cannot drift from `cotrack <COMMAND> --help`.
fn command() -> clap::Command {
    let root = Cli::command();
    let width = GROUPS.iter().flat_map(|(_, names)| names.iter()).map(|n| n.len()).max().unwrap_or(0);
    let mut listing = String::new();
    for (heading, names) in GROUPS {
        listing.push_str(&format!("{heading}:\n"));
        for name in names {
            let about =
                root.find_subcommand(name).and_then(|c| c.get_about()).map(ToString::to_string).unwrap_or_default();
            listing.push_str(&format!("  {name:<width$}  {about}\n"));
        }
        listing.push('\n');
    }
    root.help_template(format!(
        "{{about-with-newline}}\n{{usage-heading}} {{usage}}\n\n{listing}Options:\n{{options}}{{after-help}}"
    ))
    .after_help("`cotrack <COMMAND> --help` gives a command's flags. First run: cotrack run scenarios/case4.toml")
}

#[derive(Parser)]
#[command(
    name = "cotrack",
    version,
    about = "Resilient consensus-based target tracking under false data injection: simulate, run as processes or containers, attack live, report, benchmark."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario in process: Monte Carlo over seeds, summary.json, ticks.csv and figures.
    Sim(crate::cmd::sim::SimArgs),
    /// Compare algorithms across scenarios on the same seeds: one table (markdown, CSV), one figure.
    Compare(crate::cmd::compare::CompareArgs),
    /// Run a scenario as a distributed system on loopback: one process per agent, lockstep.
    Run(crate::cmd::run::RunArgs),
    /// Start a realtime network that keeps running (then: status, attack, down).
    Up(crate::cmd::live::UpArgs),
    /// The running network: who is alive, the tick, who is flagged, the running MSEE.
    Status(crate::cmd::live::StatusArgs),
    /// A live dashboard of the running network in the browser, or the replay of a results directory.
    Watch(crate::cmd::watch::WatchArgs),
    /// Live false data injection on the running network.
    #[command(subcommand)]
    Attack(crate::cmd::live::AttackArgs),
    /// Stop the running network and every process it started.
    Down(crate::cmd::live::DownArgs),
    /// A zenoh router (router-mode session) on explicit endpoints, no scouting.
    Router(crate::cmd::router::RouterArgs),
    /// The collector process of `cotrack up` and of compose deployments (started by them).
    #[command(hide = true)]
    Collect(crate::cmd::collect::CollectArgs),
    /// The supervisor of `cotrack up` (started by it): starts the network, restarts what crashes.
    #[command(hide = true)]
    Supervise(crate::cmd::supervise::SuperviseArgs),
    /// Deploy a scenario as containers: docker compose, a swarm stack or Kubernetes (compose,
    /// swarm, k8s; then up, down, logs, status).
    #[command(subcommand)]
    Deploy(crate::cmd::deploy::DeployArgs),
    /// A container healthcheck: is this process (or the router) seen by the network?
    Health(crate::cmd::health::HealthArgs),
    /// Run an MCAP recording again from its recorded inputs: the same ticks.csv as the recorded run.
    Replay(crate::cmd::replay::ReplayArgs),
    /// Decode the wire of an MCAP recording (--record-wire): each message as JSON, or counts per key.
    Wire(crate::cmd::wire::WireArgs),
    /// Redraw the figures of a results directory from its ticks.csv and network.json.
    Report(crate::cmd::report::ReportArgs),
    /// Measure the simulator's speed.
    Bench(crate::cmd::bench::BenchArgs),
}

pub fn main() -> ExitCode {
    let cli = match Cli::from_arg_matches(&command().get_matches()) {
        Ok(cli) => cli,
        Err(error) => error.exit(),
    };
    // Commands that talk to a run say themselves why a session failed; zenoh's own retries
    // would only repeat it (COTRACK_LOG shows them).
    let quiet_zenoh = matches!(
        cli.command,
        Command::Status(_) | Command::Attack(_) | Command::Down(_) | Command::Health(_) | Command::Watch(_)
    );
    cotrack_net::logging::init(if quiet_zenoh {
        "warn,zenoh=off,zenoh_transport=off,zenoh_link_tcp=off,zenoh_link_tls=off"
    } else {
        "warn"
    });
    // The router carries every message of the run: it keeps zenoh's default pools.
    if !matches!(cli.command, Command::Router(_)) {
        cotrack_net::small_zenoh_runtime();
    }
    let result = match cli.command {
        Command::Sim(args) => crate::cmd::sim::run(args),
        Command::Compare(args) => crate::cmd::compare::run(args),
        Command::Run(args) => crate::cmd::run::run(args),
        Command::Up(args) => crate::cmd::live::up(args),
        Command::Status(args) => crate::cmd::live::status(args),
        Command::Attack(args) => crate::cmd::live::attack(args),
        Command::Watch(args) => crate::cmd::watch::run(args),
        Command::Down(args) => crate::cmd::live::down(args),
        Command::Router(args) => crate::cmd::router::run(args),
        Command::Collect(args) => crate::cmd::collect::collect(args),
        Command::Supervise(args) => crate::cmd::supervise::run(args),
        Command::Deploy(args) => crate::cmd::deploy::run(args),
        Command::Health(args) => return crate::cmd::health::run(args),
        Command::Replay(args) => crate::cmd::replay::run(args),
        Command::Wire(args) => crate::cmd::wire::run(args),
        Command::Report(args) => crate::cmd::report::run(args),
        Command::Bench(args) => crate::cmd::bench::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            // A run that failed, or a router that refused or could not be reached: 1. A wrong
            // flag, scenario or file: 2.
            if error
                .chain()
                .any(|e| e.is::<cotrack_runtime::client::Unreachable>() || e.is::<cotrack_runtime::Failure>())
            {
                ExitCode::from(1)
            } else {
                ExitCode::from(2)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_visible_command_is_in_one_help_group() {
        let root = Cli::command();
        let visible: Vec<&str> = root.get_subcommands().filter(|c| !c.is_hide_set()).map(|c| c.get_name()).collect();
        for name in &visible {
            let groups = GROUPS.iter().filter(|(_, names)| names.contains(name)).count();
            assert_eq!(groups, 1, "{name} is in {groups} help groups");
        }
        for name in GROUPS.iter().flat_map(|(_, names)| names.iter()) {
            assert!(visible.contains(name), "help lists {name}, which is no visible command");
        }
        let help = command().render_help().to_string();
        let deploy_line = help.lines().any(|l| {
            l.starts_with("  deploy ") && l.trim_start_matches("  deploy").trim_start().starts_with("Deploy a scenario")
        });
        assert!(help.contains("Containers and other machines:") && deploy_line, "{help}");
    }
}
