//! The log every cotrack process writes: `COTRACK_LOG` (an `EnvFilter`, e.g. `info` or
//! `cotrack_agent=debug,zenoh=info`) to stderr. zenoh prints a session's whole config, the
//! user/password credential included, at debug level when it opens: that one event never gets
//! through, whatever `COTRACK_LOG` says.

use tracing_subscriber::filter::{filter_fn, EnvFilter};
use tracing_subscriber::prelude::*;

/// Installs the subscriber; `default` applies when `COTRACK_LOG` is unset or invalid.
pub fn init(default: &str) {
    let wanted = EnvFilter::try_from_env("COTRACK_LOG").unwrap_or_else(|_| EnvFilter::new(default));
    let layer = tracing_subscriber::fmt::layer().with_writer(std::io::stderr).with_filter(wanted).with_filter(filter_fn(|meta| !dumps_config(meta.target(), *meta.level())));
    let _ = tracing_subscriber::registry().with(layer).try_init();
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
}
