//! Service-facing components the daemon's runtime plugs together: the configuration file,
//! the pipeline configuration it describes, systemd notification, the gpsd-compatible client protocol and server, and the chrony
//! SOCK refclock feed. Each is self-contained and tested on its own.

pub mod chrony;
pub mod config;
pub mod gpsd_json;
pub mod logging;
pub mod notify;
pub mod pipeline_config;
pub mod server;
pub mod signals;
