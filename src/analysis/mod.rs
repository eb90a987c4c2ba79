//! What a researcher does with trials: the paper's [`experiment`] protocol (in the world or on a
//! cell), the same protocol over a grid of settings ([`sweep`]), its [`stats`] (the exact Wilcoxon
//! rank-sum test), SVG [`figures`], AR-model fitting from recordings ([`fitar`]) and the
//! stiffness-against-depth check of the contact point ([`depth`]).

pub mod depth;
pub mod experiment;
pub mod figures;
pub mod fitar;
pub mod phantomfit;
pub mod stats;
pub mod sweep;
pub mod timing;
