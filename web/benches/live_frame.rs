//! CPU cost of one dashboard frame (egui layout + plot building + tessellation) on the Live
//! view with 10 s of 100 Hz history for both legs (4 forces measured/predicted/forecast with
//! bands, limit cycle, tilt, phase: more than 20 channels), natively. The browser adds the
//! GPU/WebGL work on top; BENCHMARKS.md has the in-browser figures.
//!
//! `cargo bench -p gaitcast-web --bench live_frame`

use criterion::{criterion_group, criterion_main, Criterion};
use gaitcast_web::transport::FakeTransport;
use gaitcast_web::{Dashboard, View};
use gaitcast_wire::{Estimate, Frame, LegFrame};

fn walking_frames(n: u64) -> Vec<Frame> {
    (0..n)
        .map(|seq| {
            let phase = (seq % 110) as f64 / 110.0;
            let a = phase * std::f64::consts::TAU;
            let force = if phase < 0.6 {
                900.0 * (phase / 0.6 * std::f64::consts::PI).sin()
            } else {
                0.0
            };
            let e = Some(Estimate {
                mean: force * 0.95,
                sd: 40.0,
            });
            let leg = LegFrame {
                phase: Some(phase),
                phase_rate_hz: Some(0.9),
                tibia_angle_deg: Some(a.sin() * 25.0),
                tibia_vel_dps: Some(a.cos() * 150.0),
                tilt_frontal_deg: Some(1.0),
                force_counts: [Some(force); 4],
                force_raw_counts: [Some(force + 30.0); 4],
                predicted_now: [e; 4],
                predicted_ahead: [e; 4],
                heel_strike: seq % 110 == 0,
                foot_off_ground: phase >= 0.6,
                fit_nis: Some(1.0),
            };
            Frame {
                seq,
                t_ms: seq as f64 * 10.0,
                left: leg.clone(),
                right: leg,
                horizon_ms: 100.0,
                sent_ms: 0.0,
            }
        })
        .collect()
}

fn raw_input(size: [f32; 2]) -> egui::RawInput {
    egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(size[0], size[1]),
        )),
        ..Default::default()
    }
}

fn bench_frame(c: &mut Criterion, view: View, size: [f32; 2], name: &str) {
    let mut dash = Dashboard::new(Box::new(FakeTransport::new()));
    dash.live.set_history_secs(10.0);
    let frames = walking_frames(1000);
    dash.live.ingest(&frames, 0, 10_000.0);
    dash.set_view(view);
    let ctx = egui::Context::default();
    c.bench_function(name, |b| {
        b.iter(|| {
            let mut output = ctx.run_ui(raw_input(size), |ui| dash.ui(ui, 10_000.0));
            output.textures_delta.clear(); // no renderer here: the font atlas is not uploaded
            let primitives = ctx.tessellate(output.shapes, output.pixels_per_point);
            std::hint::black_box(primitives.len())
        })
    });
}

fn benches(c: &mut Criterion) {
    bench_frame(
        c,
        View::Live,
        [1280.0, 720.0],
        "live_view_frame_10s_history",
    );
    bench_frame(
        c,
        View::Live,
        [1440.0, 900.0],
        "live_view_frame_10s_history_1440x900",
    );
    bench_frame(
        c,
        View::Lacing,
        [1280.0, 720.0],
        "lacing_view_frame_10s_history",
    );
}

criterion_group!(live, benches);
criterion_main!(live);
