//! CPU cost of one dashboard frame (egui layout + plot building + tessellation) on the Live
//! view with 10 s of 100 Hz history for both legs (4 forces measured/predicted/forecast with
//! bands, limit cycle, tilt, phase: more than 20 channels), natively. The browser adds the
//! GPU/WebGL work on top; BENCHMARKS.md has the in-browser figures.
//!
//! `live_view_streaming_1440x900` takes in 2 new frames before each frame (as when
//! streaming: the plot data is rebuilt every frame); the others draw the same history again
//! (cache hits).
//!
//! `cargo bench -p gaitcast-web --bench live_frame [-- streaming]`

use criterion::{criterion_group, criterion_main, Criterion};
use gaitcast_web::transport::FakeTransport;
use gaitcast_web::{Dashboard, View};
use gaitcast_wire::{Estimate, Frame, LegFrame};

fn walking_frames(n: u64) -> Vec<Frame> {
    walking_frames_from(0, n)
}

/// Frames `seq0 .. seq0 + n` of the same walking pattern, 10 ms apart (`t_ms = 10 seq`).
fn walking_frames_from(seq0: u64, n: u64) -> Vec<Frame> {
    (seq0..seq0 + n)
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
                prior_steps_learned: None,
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
/// Streaming: every iteration first takes in the next frames (2: the server's 20 ms batch at
/// 100 Hz), so the plot data is never a cache hit, as in the browser at any frame rate below
/// 50 fps. Prints the tessellated vertices and clipped primitives of one frame.
/// `per_frame`: frames taken in before each painted frame (2 at 50 fps and faster; about 250
/// in headless Chromium with software WebGL at 0.4 fps).
fn bench_streaming(c: &mut Criterion, size: [f32; 2], per_frame: u64, name: &str) {
    let mut dash = Dashboard::new(Box::new(FakeTransport::new()));
    dash.live.set_history_secs(10.0);
    dash.live.ingest(&walking_frames(1000), 0, 10_000.0);
    dash.set_view(View::Live);
    let ctx = egui::Context::default();
    let mut seq = 1000;
    let mut frame = |dash: &mut Dashboard| {
        let now_ms = seq as f64 * 10.0;
        dash.live
            .ingest(&walking_frames_from(seq, per_frame), 0, now_ms);
        seq += per_frame;
        let mut output = ctx.run_ui(raw_input(size), |ui| dash.ui(ui, now_ms));
        output.textures_delta.clear(); // no renderer here: the font atlas is not uploaded
        ctx.tessellate(output.shapes, output.pixels_per_point)
    };
    for _ in 0..3 {
        frame(&mut dash);
    }
    let primitives = frame(&mut dash);
    let vertices: usize = primitives
        .iter()
        .map(|p| match &p.primitive {
            egui::epaint::Primitive::Mesh(m) => m.vertices.len(),
            egui::epaint::Primitive::Callback(_) => 0,
        })
        .sum();
    println!(
        "{name}: {vertices} vertices in {} clipped primitives per frame",
        primitives.len()
    );
    c.bench_function(name, |b| {
        b.iter(|| std::hint::black_box(frame(&mut dash).len()))
    });
}

fn benches(c: &mut Criterion) {
    bench_streaming(c, [1440.0, 900.0], 2, "live_view_streaming_1440x900");
    bench_streaming(
        c,
        [1440.0, 900.0],
        250,
        "live_view_streaming_250_per_frame_1440x900",
    );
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
