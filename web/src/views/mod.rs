//! One module per view; each exposes a `*_ui` function and, where it has any, its state.
pub mod band_mesh;
pub mod dense_line;
pub mod fitting;
pub mod lacing;
pub mod live;
pub mod live_cache;
pub mod live_series;
pub mod models;
pub mod plot_background;
pub mod series;
pub mod sessions;

use crate::api::ApiCall;
use crate::app::ViewCtx;
use gaitcast_wire::{EmulatorFaults, EmulatorRequest};

/// A checkbox that switches one emulator fault (only drawn when the server runs on the
/// emulator); a change sends all fault switches (`POST /api/emulator` replaces the set).
pub fn emulator_switch_ui(
    ui: &mut egui::Ui,
    ctx: &mut ViewCtx<'_>,
    text: &str,
    field: fn(&mut EmulatorFaults) -> &mut bool,
) {
    let Some(faults) = ctx.emulator.as_deref_mut() else {
        return;
    };
    let check = ui.checkbox(field(faults), text);
    if ctx.actions.target(text, check).changed() {
        let request = EmulatorRequest {
            faults: Some(faults.clone()),
            ..Default::default()
        };
        ctx.actions.calls.push(ApiCall::Emulator(request));
    }
}
