//! Criterion benchmark of the protocol codec alone: encode and decode of sample frames.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use northfinder::protocol::codec::{Decoder, encode_message};
use northfinder::protocol::{Message, Sample};
use std::hint::black_box;

/// Frames per batch: large enough that per-batch overhead vanishes.
const FRAMES: usize = 10_000;
/// Bytes per push, like one read from a serial port.
const READ_CHUNK: usize = 4096;

/// Realistic samples: Earth-rate-sized gyro readings and ~1 g of specific force with noise-like
/// low digits, so the numbers have their typical wire length (a 60-byte line).
fn samples() -> Vec<Message> {
    (0..FRAMES as u32)
        .map(|i| {
            let wiggle = f64::from(i.wrapping_mul(2_654_435_761) % 1000) * 1e-9;
            Message::Sample(Sample {
                seq: 1_000_000 + i,
                device_time_us: 3_600_000_000 + u64::from(i) * 10_000,
                gyro_rad_s: 5.2e-5 + wiggle * 1e3,
                accel_x_m_s2: -0.341_1 + wiggle * 1e5,
                accel_y_m_s2: -3.995_5 - wiggle * 1e5,
                temperature_c: 41.281,
            })
        })
        .collect()
}

fn bench_codec(c: &mut Criterion) {
    let messages = samples();
    let mut wire = Vec::new();
    for m in &messages {
        encode_message(m, &mut wire);
    }

    let mut group = c.benchmark_group("codec");
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.bench_function("encode_sample", |b| {
        let mut out = Vec::with_capacity(wire.len());
        b.iter(|| {
            out.clear();
            for m in &messages {
                encode_message(black_box(m), &mut out);
            }
            black_box(out.len())
        })
    });
    group.bench_function("decode_sample", |b| {
        let mut decoder = Decoder::<Message>::new();
        b.iter(|| {
            let mut decoded = 0usize;
            for chunk in wire.chunks(READ_CHUNK) {
                decoder.push(black_box(chunk));
                while let Some(frame) = decoder.next_frame() {
                    decoded += usize::from(frame.is_ok());
                }
            }
            assert_eq!(decoded, FRAMES);
            decoded
        })
    });
    group.finish();
}

criterion_group!(benches, bench_codec);
criterion_main!(benches);
