//! The log every cotrack process writes: `COTRACK_LOG` (an `EnvFilter`, e.g. `info` or
//! `cotrack_agent=debug,zenoh=info`) to stderr. zenoh prints a session's whole config, the
//! user/password credential included, at debug level when it opens: that one event never gets
//! through, whatever `COTRACK_LOG` says.

use tracing_subscriber::filter::{filter_fn, EnvFilter, FilterExt};
use tracing_subscriber::prelude::*;

/// Installs the subscriber; `default` applies when `COTRACK_LOG` is unset or invalid.
pub fn init(default: &str) {
    let wanted = EnvFilter::try_from_env("COTRACK_LOG").unwrap_or_else(|_| EnvFilter::new(default));
    let _ = subscriber(wanted).try_init();
}

/// The fmt layer behind `wanted` and the config dump's filter, as one filter: nested (a
/// per-layer filter around a filtered layer), the outer one, which passes every span, made the
/// registry build every span zenoh opens per message, the inner one's "no" notwithstanding:
/// 6% of a lockstep run's CPU went to spans nobody logs.
fn subscriber(wanted: EnvFilter) -> impl tracing::Subscriber + Send + Sync {
    let filter = wanted.and(filter_fn(|meta| !dumps_config(meta.target(), *meta.level())));
    tracing_subscriber::registry()
        .with(tracing_subscriber::fmt::layer().with_writer(std::io::stderr).with_filter(filter))
}

/// zenoh's "Config: {...}" event of `Session::new` (debug level, module `zenoh::api::session`).
fn dumps_config(target: &str, level: tracing::Level) -> bool {
    target.starts_with("zenoh::api::session") && level > tracing::Level::INFO
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_config_dump_is_held_back_at_every_level() {
        assert!(super::dumps_config("zenoh::api::session", tracing::Level::DEBUG));
        assert!(super::dumps_config("zenoh::api::session", tracing::Level::TRACE));
        assert!(!super::dumps_config("zenoh::api::session", tracing::Level::WARN));
        assert!(!super::dumps_config("zenoh::net::runtime", tracing::Level::DEBUG));
    }

    #[test]
    fn spans_below_the_wanted_level_are_not_built() {
        let subscriber = super::subscriber(tracing_subscriber::EnvFilter::new("warn"));
        tracing::subscriber::with_default(subscriber, || {
            assert!(tracing::trace_span!("per_message").is_disabled(), "a trace span was built at warn");
            assert!(!tracing::warn_span!("kept").is_disabled(), "a warn span was dropped at warn");
        });
    }
}
