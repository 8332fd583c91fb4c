//! One module per view; each exposes a `*_ui` function and, where it has any, its state.
pub mod fitting;
pub mod lacing;
pub mod live;
pub mod models;
pub mod series;
pub mod sessions;
