//! What the tokio drivers share: sleeping until an optional deadline.

use tokio::time::Instant;

/// Sleeps until `deadline`, or forever when there is none (for a `select!` arm whose timer may be
/// unset).
pub async fn sleep_until(deadline: Option<Instant>) {
    match deadline {
        Some(at) => tokio::time::sleep_until(at).await,
        None => std::future::pending().await,
    }
}
