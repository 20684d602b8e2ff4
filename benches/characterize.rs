//! Criterion benchmarks of `characterize` on a 12 h, 100 Hz static recording (4.32 M samples):
//! the one-pass Allan accumulation of the three sensors plus the fits, the fits alone, and
//! the CSV row parsing that feeds them.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use northfinder::characterize::{Characterizer, SampleRow};
use northfinder::protocol::{Command, Message};
use northfinder::sim::{SimConfig, Sonde};

const RATE_HZ: u32 = 100;
const DURATION_S: u64 = 12 * 3600;

/// The recording, from the simulator's sans-IO sonde with a navigation-grade gyro.
fn recording() -> Vec<SampleRow> {
    let mut config = SimConfig::default();
    config.gyro.arw_deg_rt_h = 0.002;
    config.gyro.bias_instability_dph = 0.05;
    config.gyro.bias_random_walk_dph_rt_h = 0.01;
    let mut sonde = Sonde::new(&config).unwrap();
    let mut messages = sonde.handle(&Command::Stream { rate_hz: RATE_HZ }, 0);
    let mut rows = Vec::with_capacity((RATE_HZ as u64 * DURATION_S) as usize + 1);
    for minute in 1..=DURATION_S / 60 {
        sonde.advance_into(minute * 60_000_000, &mut messages);
        rows.extend(messages.drain(..).filter_map(|m| match m {
            Message::Sample(s) => Some(SampleRow {
                device_time_us: s.device_time_us,
                gyro_rad_s: s.gyro_rad_s,
                accel_x_m_s2: s.accel_x_m_s2,
                accel_y_m_s2: s.accel_y_m_s2,
            }),
            _ => None,
        }));
    }
    rows
}

fn bench(c: &mut Criterion) {
    let rows = recording();
    let mut group = c.benchmark_group("characterize");
    group.sample_size(10).measurement_time(Duration::from_secs(40));
    group.throughput(Throughput::Elements(rows.len() as u64));
    group.bench_function("12h_100hz_accumulate_and_fit", |b| {
        b.iter(|| {
            let mut characterizer = Characterizer::default();
            for (i, row) in rows.iter().enumerate() {
                characterizer.push(*row, i + 2).unwrap();
            }
            black_box(characterizer.finish().unwrap())
        })
    });
    let mut filled = Characterizer::default();
    for (i, row) in rows.iter().enumerate() {
        filled.push(*row, i + 2).unwrap();
    }
    group.throughput(Throughput::Elements(3));
    group.bench_function("fit_three_sensors", |b| b.iter(|| black_box(filled.finish().unwrap())));
    let lines: Vec<String> = rows[..1_000_000]
        .iter()
        .enumerate()
        .map(|(seq, r)| {
            format!(
                "{seq},{},{},{},{},25.0,dwelling,0,0",
                r.device_time_us, r.gyro_rad_s, r.accel_x_m_s2, r.accel_y_m_s2
            )
        })
        .collect();
    group.throughput(Throughput::Elements(lines.len() as u64));
    group.bench_function("parse_1m_raw_rows", |b| {
        b.iter(|| {
            let mut characterizer = Characterizer::default();
            characterizer
                .line(1, "seq,device_time_us,gyro_rad_s,accel_x_m_s2,accel_y_m_s2,temperature_c,phase,slot,index")
                .unwrap();
            for (i, line) in lines.iter().enumerate() {
                characterizer.line(i + 2, line).unwrap();
            }
            black_box(characterizer.samples())
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
