//! cotrack-compose: a scenario as containers. [`spec`] is the compose file (one container per
//! process on a private network, each a zenoh client of the router by service name, each with
//! only its own credential); [`project`] writes a deployment directory, finds it again and runs
//! the compose tool on it; [`sensor_start`] says when a deployment fed by sensors begins;
//! [`swarm`] turns the same spec into a Docker Swarm stack and [`stack`] runs `docker stack` on
//! it; [`k8s`] writes Kubernetes manifests from the stack.
//!
//! ```no_run
//! let written = cotrack_compose::project::Written::find(None).unwrap();
//! cotrack_compose::project::down(&written).unwrap();
//! ```

pub mod k8s;
pub mod project;
pub mod sensor_start;
pub mod spec;
pub mod stack;
pub mod swarm;
