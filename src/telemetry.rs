//! Logging set-up: JSON lines on stderr for the service (one object per event, with the
//! request's span and id), plain text on stderr for the command-line tools. `RUST_LOG`
//! overrides the level.

/// Which kind of process logs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// `flightrisk serve`: JSON at `info`.
    Service,
    /// The other commands: text at `warn`, so their stdout stays the result.
    Tool,
}

/// Installs the global subscriber; call once, first thing.
pub fn init(output: Output) {
    let filter = |default: &str| {
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| default.into())
    };
    match output {
        Output::Service => tracing_subscriber::fmt()
            .json()
            .with_current_span(true)
            .with_writer(std::io::stderr)
            .with_env_filter(filter("info"))
            .init(),
        Output::Tool => tracing_subscriber::fmt()
            .with_writer(std::io::stderr)
            .with_env_filter(filter("warn"))
            .init(),
    }
}
