//! Statistics for the palpation experiment.

pub mod ranksum;
