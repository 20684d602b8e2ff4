//! Survey benchmarks: CPU time per 1,000 samples ingested (codec + sequencer), and the wall-time
//! overhead of a real-time survey against the simulator beyond its dwell and motor time.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use northfinder::protocol::codec::{Decoder, encode_message};
use northfinder::protocol::{Message, MotorState, Sample};
use northfinder::sequencer::{Event, Sequencer, SurveyPlan};

/// 1,000 sample frames on the wire, as the sonde sends them.
fn wire_samples() -> Vec<u8> {
    let mut bytes = Vec::new();
    for seq in 0..1000u32 {
        let sample = Sample {
            seq,
            device_time_us: u64::from(seq) * 10_000,
            gyro_rad_s: 1.2e-5 + 1e-6 * f64::from(seq % 7),
            accel_x_m_s2: 0.123_456 + 1e-4 * f64::from(seq % 5),
            accel_y_m_s2: -9.801_234 + 1e-4 * f64::from(seq % 3),
            temperature_c: 24.5,
        };
        encode_message(&Message::Sample(sample), &mut bytes);
    }
    bytes
}

/// A sequencer locked at index 0 and dwelling (a dwell long enough to hold every sample).
fn dwelling_sequencer() -> Sequencer {
    let plan = SurveyPlan { settle_s: 0.0, dwell_s: 1e6, ..SurveyPlan::default() };
    let mut sequencer = Sequencer::new(plan);
    sequencer.handle(Event::Start { at: Duration::ZERO });
    let locked = Message::Motor(MotorState::Locked { position: 0, angle_rad: 0.0 });
    sequencer.handle(Event::Message { message: locked, at: Duration::ZERO });
    while sequencer.poll_action().is_some() {}
    sequencer
}

fn ingest(c: &mut Criterion) {
    let bytes = wire_samples();
    let mut group = c.benchmark_group("ingest");
    group.throughput(Throughput::Elements(1000));
    group.bench_function("codec_1000_samples", |b| {
        b.iter(|| {
            let mut decoder = Decoder::<Message>::new();
            decoder.push(black_box(&bytes));
            let mut n = 0;
            while let Some(frame) = decoder.next_frame() {
                n += usize::from(frame.is_ok());
            }
            assert_eq!(n, 1000);
        })
    });
    group.bench_function("codec_and_sequencer_1000_samples", |b| {
        b.iter_batched(
            dwelling_sequencer,
            |mut sequencer| {
                let mut decoder = Decoder::<Message>::new();
                // Chunks like the port's reads.
                for chunk in bytes.chunks(4096) {
                    decoder.push(chunk);
                    while let Some(frame) = decoder.next_frame() {
                        if let Ok(message) = frame {
                            let at = Duration::from_millis(1);
                            sequencer.handle(Event::Message { message, at });
                        }
                    }
                }
                black_box(sequencer.phase())
            },
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

criterion_group!(benches, ingest);
criterion_main!(benches);
