//! Throughput of the session writer, the reader and the MCAP export on a live-layout session
//! (both legs, every measured and live column: 84 columns at 100 Hz).
//!
//! cargo bench -p gaitcast-recording --bench recording
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::hint::black_box;
use std::io::Cursor;

use criterion::{criterion_group, criterion_main, Criterion};
use gaitcast_recording::{columns, export_mcap, Recording, SessionMeta, SessionWriter};
use gaitcast_wire::Leg;

const ROWS: usize = 6000; // one minute at 100 Hz

fn row(k: usize, n: usize) -> Vec<Option<f64>> {
    (0..n)
        .map(|c| {
            if c == 0 {
                Some(k as f64 / 100.0)
            } else {
                Some(((k * 31 + c * 7) % 4096) as f64 * 0.37)
            }
        })
        .collect()
}

fn write_session(root: &std::path::Path, id: &str) {
    let cols = columns::live_both_legs();
    let n = cols.len();
    let mut w = SessionWriter::create(
        root,
        SessionMeta::new(id, 100.0, vec![Leg::Left, Leg::Right], "bench"),
        cols,
        None,
    )
    .expect("create");
    for k in 0..ROWS {
        w.append_values(&row(k, n)).expect("append");
    }
    w.finish().expect("finish");
}

fn bench(c: &mut Criterion) {
    let tmp = tempfile::tempdir().expect("tmp");
    let mut i = 0usize;
    c.bench_function("writer: 6000 rows x 84 columns + finish", |b| {
        b.iter(|| {
            i += 1;
            write_session(tmp.path(), &format!("w{i}"));
        })
    });
    write_session(tmp.path(), "read");
    let dir = tmp.path().join("read");
    c.bench_function("reader: open + validate 6000 rows x 84 columns", |b| {
        b.iter(|| black_box(Recording::open(&dir).expect("open").len()))
    });
    let rec = Recording::open(&dir).expect("open");
    c.bench_function("mcap export: 6000 rows, 7 JSON channels", |b| {
        b.iter(|| {
            let mut buf = Cursor::new(Vec::with_capacity(8 << 20));
            export_mcap(&rec, &mut buf).expect("mcap");
            black_box(buf.into_inner().len())
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
