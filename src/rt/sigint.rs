//! Ctrl-C (SIGINT) as a future that the drivers' loops wait on beside their devices, so that an
//! interrupt never kills the process while a device is open: the caller stops it, closes its files
//! and prints its summary.

use tokio::signal::unix::{Signal, SignalKind, signal};

/// SIGINT, handled (the process is not killed while this exists).
#[derive(Debug)]
pub(crate) struct Sigint(Option<Signal>);

impl Sigint {
    /// Installs the handler (inside a tokio runtime). When it cannot be installed, [`Sigint::recv`]
    /// never resolves and Ctrl-C keeps its default action.
    pub(crate) fn new() -> Self {
        Self(signal(SignalKind::interrupt()).ok())
    }

    /// Resolves at the next Ctrl-C. Cancel-safe.
    pub(crate) async fn recv(&mut self) {
        match self.0.as_mut() {
            Some(s) => {
                if s.recv().await.is_none() {
                    std::future::pending::<()>().await;
                }
            }
            None => std::future::pending().await,
        }
    }
}
