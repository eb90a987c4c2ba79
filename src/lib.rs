//! # palpate — the glue between controller and adapters
//!
//! Skeleton: the world, runner and CLI grow here in issues 5 and 6.
