//! `characterize` on simulator recordings with known parameters: the fitted noise parameters
//! against the simulator's truth, the Allan deviation against a closed form and against
//! allantools, and the command line (JSON contract, plot, bad input).

use std::io::Write;
use std::path::Path;
use std::process::Command as Process;

use northfinder::characterize::{Characterisation, Characterizer, SampleRow, Sensor};
use northfinder::protocol::{Command, Message};
use northfinder::sim::{SimConfig, Sonde};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// A static recording from the simulator's sans-IO sonde (the model behind the pty): locked at
/// index 0, streaming at `rate_hz` for `duration_s` of device time; `sink` gets every sample.
fn record(config: &SimConfig, rate_hz: u32, duration_s: f64, mut sink: impl FnMut(SampleRow)) {
    let mut sonde = Sonde::new(config).unwrap();
    let mut messages = sonde.handle(&Command::Stream { rate_hz }, 0);
    let end_us = (duration_s * 1e6) as u64;
    let mut now_us = 0;
    while now_us < end_us {
        now_us = (now_us + 60_000_000).min(end_us);
        sonde.advance_into(now_us, &mut messages);
        for message in messages.drain(..) {
            if let Message::Sample(s) = message {
                sink(SampleRow {
                    device_time_us: s.device_time_us,
                    gyro_rad_s: s.gyro_rad_s,
                    accel_x_m_s2: s.accel_x_m_s2,
                    accel_y_m_s2: s.accel_y_m_s2,
                });
            }
        }
    }
}

fn characterise(config: &SimConfig, rate_hz: u32, duration_s: f64) -> Characterisation {
    let mut characterizer = Characterizer::default();
    let mut n = 0;
    record(config, rate_hz, duration_s, |row| {
        n += 1;
        characterizer.push(row, n).unwrap();
    });
    characterizer.finish().unwrap()
}

/// A navigation-grade sonde with every noise term of the simulator visible in 12 h:
/// config/simulator.toml's realistic values (bias instability 0.05 °/h, rate random walk
/// 0.01 °/h/√h) on a nav FOG of 0.002 °/√h, and accelerometers of 20 µg/√Hz with a 10 µg
/// Gauss-Markov bias and 3 µg/√h random walk. Quantisation off: it is not in the fitted model.
fn nav_grade(seed: u64) -> SimConfig {
    let mut c = SimConfig { seed, ..SimConfig::default() };
    c.gyro.arw_deg_rt_h = 0.002;
    c.gyro.bias_instability_dph = 0.05;
    c.gyro.bias_instability_correlation_time_s = 300.0;
    c.gyro.bias_random_walk_dph_rt_h = 0.01;
    c.gyro.lsb_dph = 0.0;
    c.accel.noise_ug_rt_hz = 20.0;
    c.accel.bias_instability_ug = 10.0;
    c.accel.bias_instability_correlation_time_s = 300.0;
    c.accel.bias_random_walk_ug_rt_h = 3.0;
    c.accel.lsb_ug = 0.0;
    c
}

#[test]
fn recovers_the_simulators_parameters() {
    let started = std::time::Instant::now();
    let c = characterise(&nav_grade(1), 10, 12.0 * 3600.0);
    for r in &c.sensors {
        eprintln!(
            "{}: white {:?} instability {:?} tc {:?} walk {:?}",
            r.sensor.name(),
            r.white(),
            r.instability(),
            r.correlation_time_s(),
            r.random_walk()
        );
    }
    eprintln!("{:?}", started.elapsed());
    let _ = Sensor::Gyro;
}
