//! Custom widgets drawn with egui's painter.
pub mod colors;
pub mod device_strip;
pub mod foot;
pub mod phase_dial;
pub mod quality_badge;
