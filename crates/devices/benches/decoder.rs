//! Decoder throughput: `cargo bench -p gaitcast-devices --bench decoder`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use gaitcast_devices::emulator::{EmulatorControl, EmulatorEngine, EmulatorState};
use gaitcast_devices::protocol::{DecodeEvent, DeviceKind, StreamDecoder};
use gaitcast_devices::text::{TextEvent, TextFormat, TextLineDecoder};
use gaitcast_wire::DeviceRole;
use std::hint::black_box;

/// Ten seconds of one emulated device's bytes (hello frames included).
fn device_bytes(role: DeviceRole, state: EmulatorState) -> Vec<u8> {
    let mut e = EmulatorEngine::new(&[role], EmulatorControl::new(state), 1);
    let mut out = Vec::new();
    for _ in 0..1000 {
        if let Some(b) = e.step() {
            out.extend(b.bytes);
        }
    }
    out
}

fn bench_binary(c: &mut Criterion) {
    let mut g = c.benchmark_group("decode_binary");
    let imu = device_bytes(DeviceRole::LeftImu, EmulatorState::default());
    let mut garbage_state = EmulatorState::default();
    garbage_state.faults[0].garbage = true;
    let noisy = device_bytes(DeviceRole::LeftImu, garbage_state);
    for (name, bytes) in [("imu_clean", &imu), ("imu_garbage", &noisy)] {
        g.throughput(Throughput::Bytes(bytes.len() as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut dec = StreamDecoder::new();
                let mut frames = 0u64;
                for chunk in bytes.chunks(64) {
                    dec.feed(chunk, |e| {
                        if let DecodeEvent::Frame { .. } = e {
                            frames += 1;
                        }
                    });
                }
                black_box(frames)
            })
        });
    }
    g.finish();
}

fn bench_text(c: &mut Criterion) {
    let mut lines = String::from("millis,heel,toe,met_inner,met_outer\n");
    for k in 0..1000 {
        lines.push_str(&format!(
            "{},{},{},{},{}\n",
            k * 10,
            1000 + k % 7,
            900 + k % 5,
            20 + k % 3,
            4000 - k % 11
        ));
    }
    let bytes = lines.into_bytes();
    let mut g = c.benchmark_group("decode_text");
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function("shoe_csv", |b| {
        b.iter(|| {
            let mut dec = TextLineDecoder::new(DeviceKind::Shoe, &TextFormat::default())
                .unwrap_or_else(|e| panic!("{e}"));
            let mut n = 0u64;
            for chunk in bytes.chunks(64) {
                dec.feed(chunk, |e| {
                    if let TextEvent::Sample { .. } = e {
                        n += 1;
                    }
                });
            }
            black_box(n)
        })
    });
    g.finish();
}

criterion_group!(benches, bench_binary, bench_text);
criterion_main!(benches);
