//! The zenoh settings every process of a network reads besides its flags (the `zenoh.json5` of
//! a run's directory; a router's `router.json5` holds them too, with its access control).

use serde_json::{json, Value};

/// The lease is short so that a killed, frozen or cut-off process (a router among them) counts
/// as gone within seconds instead of zenoh's default 10 s: a client then fails over to another
/// router, and a lockstep network stops waiting for an agent that died. A client cut off from
/// its routers tries them again at most a second apart (zenoh: 4 s), so a router back from an
/// outage is found within about a second.
pub fn zenoh_settings(lease_ms: u64) -> Value {
    json!({
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false }, "delay": 0 },
        "transport": { "link": { "tx": { "lease": lease_ms, "keep_alive": 4 } } },
        "connect": { "retry": { "period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2 } },
    })
}

/// The lease of a network that keeps running (`cotrack up`, deployments).
pub const LEASE_MS: u64 = 3000;

/// `zenoh.json5`: every process's settings.
pub fn zenoh_config(lease_ms: u64) -> anyhow::Result<String> {
    Ok(format!(
        "// zenoh settings of every cotrack process of this network (client or router).\n\
         // Multicast scouting stays off: every process connects to its routers by explicit endpoints.\n{}\n",
        serde_json::to_string_pretty(&zenoh_settings(lease_ms))?
    ))
}

/// `router.json5`: the same settings, and the router's own (`router`: access control, the
/// listener's limits).
pub fn router_config(lease_ms: u64, router: Value) -> anyhow::Result<String> {
    let mut settings = zenoh_settings(lease_ms);
    merge(&mut settings, router);
    Ok(format!(
        "// zenoh settings of this network's routers: those of zenoh.json5, their access control\n\
         // (default deny, one policy per process) and the limits of their listeners. No secret.\n{}\n",
        serde_json::to_string_pretty(&settings)?
    ))
}

/// Adds `extra` into `base`, object by object.
fn merge(base: &mut Value, extra: Value) {
    match (base, extra) {
        (Value::Object(b), Value::Object(e)) => {
            for (key, value) in e {
                merge(b.entry(key).or_insert(Value::Null), value);
            }
        }
        (b, e) => *b = e,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_router_config_keeps_the_shared_settings_and_adds_its_own() {
        let text = router_config(
            1500,
            json!({ "access_control": { "enabled": true }, "transport": { "unicast": { "accept_pending": 9 } } }),
        )
        .expect("config");
        let body: String = text.lines().filter(|l| !l.starts_with("//")).collect();
        let v: Value = serde_json::from_str(&body).expect("json");
        assert_eq!(v["transport"]["link"]["tx"]["lease"], 1500);
        assert_eq!(v["transport"]["unicast"]["accept_pending"], 9);
        assert_eq!(v["access_control"]["enabled"], true);
        assert_eq!(v["scouting"]["multicast"]["enabled"], false);
    }
}
