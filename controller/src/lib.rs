//! # controller — the palpation controller, pure and sans-IO
//!
//! Skeleton: filled in by issue 2.
