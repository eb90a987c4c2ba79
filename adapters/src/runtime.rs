//! What the tokio drivers share: the earlier of two optional deadlines, and sleeping until one.

use std::time::Duration;

use tokio::time::Instant;

/// Sleeps until `deadline`, or forever when there is none (for a `select!` arm whose timer may be
/// unset).
pub async fn sleep_until(deadline: Option<Instant>) {
    match deadline {
        Some(at) => tokio::time::sleep_until(at).await,
        None => std::future::pending().await,
    }
}

/// The earlier of two optional deadlines (`None` when neither is set).
pub(crate) fn earliest(a: Option<Duration>, b: Option<Duration>) -> Option<Duration> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}
