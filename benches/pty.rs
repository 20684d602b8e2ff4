//! End-to-end pty benchmark: samples per second decoded by a client through the simulator's
//! pty at time scale `max`, and a real-time check that a 10 kHz stream loses no sample.

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use northfinder::protocol::codec::{Decoder, encode_command};
use northfinder::protocol::{Command, CommandKind, Message, MotorState};
use northfinder::sim::{SimConfig, Simulator, TimeScale};

/// A simulator on its own thread, and a raw blocking client on its pty.
struct Rig {
    _dir: tempfile::TempDir,
    file: File,
    decoder: Decoder<Message>,
    last_seq: Option<u32>,
    gaps: u64,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Rig {
    fn start(time_scale: TimeScale, rate_hz: u32) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("sonde");
        let config = SimConfig { time_scale, ..SimConfig::default() };
        let sim = Simulator::start(config, &link).unwrap();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
            rt.block_on(sim.run(async {
                let _ = stopped.await;
            }))
            .unwrap();
        });
        let file = File::options().read(true).write(true).open(&link).unwrap();
        let mut t = tcgetattr(file.as_fd()).unwrap();
        cfmakeraw(&mut t);
        tcsetattr(file.as_fd(), SetArg::TCSANOW, &t).unwrap();
        let mut rig = Self {
            _dir: dir,
            file,
            decoder: Decoder::new(),
            last_seq: None,
            gaps: 0,
            stop: Some(stop),
            thread: Some(thread),
        };
        if rate_hz > 0 {
            rig.send(&Command::Stream { rate_hz });
        }
        rig
    }

    /// Reads until `n` more samples have been decoded.
    fn samples(&mut self, n: u64) {
        let mut got = 0;
        let mut buf = [0u8; 65536];
        loop {
            while got < n {
                let Some(frame) = self.decoder.next_frame() else { break };
                if let Ok(Message::Sample(s)) = frame {
                    if let Some(last) = self.last_seq {
                        self.gaps += u64::from(s.seq.wrapping_sub(last).wrapping_sub(1));
                    }
                    self.last_seq = Some(s.seq);
                    got += 1;
                }
            }
            if got == n {
                return;
            }
            let len = self.file.read(&mut buf).unwrap();
            self.decoder.push(&buf[..len]);
        }
    }
}

impl Rig {
    fn send(&mut self, command: &Command) {
        let mut bytes = Vec::new();
        encode_command(command, &mut bytes);
        self.file.write_all(&bytes).unwrap();
    }

    /// Reads frames until `pred` matches one.
    fn until(&mut self, mut pred: impl FnMut(&Message) -> bool) {
        let mut buf = [0u8; 65536];
        loop {
            while let Some(frame) = self.decoder.next_frame() {
                if frame.as_ref().is_ok_and(&mut pred) {
                    return;
                }
            }
            let len = self.file.read(&mut buf).unwrap();
            self.decoder.push(&buf[..len]);
        }
    }

    /// One full survey as the daemon runs it: for each of the four positions index, wait for
    /// the lock, stream at 100 Hz, take 2 s of settling and a 20 s dwell, stop the stream.
    fn survey(&mut self) {
        for position in 0..4u8 {
            self.send(&Command::Index { position });
            self.until(|m| matches!(m, Message::Motor(MotorState::Locked { .. })));
            self.send(&Command::Stream { rate_hz: 100 });
            self.until(|m| *m == Message::Ack(CommandKind::Stream));
            self.last_seq = None;
            self.samples(2200);
            self.send(&Command::Stream { rate_hz: 0 });
            self.until(|m| *m == Message::Ack(CommandKind::Stream));
        }
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        let _ = self.stop.take().unwrap().send(());
        // The simulator polls its shutdown first, even while its writer waits on a full pty.
        let _ = self.thread.take().unwrap().join();
    }
}

/// Streams at 10 kHz in real time for a few seconds and checks that no sample was lost.
fn realtime_10khz_check() {
    let duration = Duration::from_secs(3);
    let mut rig = Rig::start(TimeScale::Factor(1.0), 10_000);
    let start = Instant::now();
    let mut samples = 0;
    while start.elapsed() < duration {
        rig.samples(1000);
        samples += 1000;
    }
    let elapsed = start.elapsed().as_secs_f64();
    let stats = rig.decoder.stats();
    println!(
        "pty real time at 10 kHz: {samples} samples in {elapsed:.2} s ({:.0} /s), seq gaps {}, \
         rejected lines {}",
        samples as f64 / elapsed,
        rig.gaps,
        stats.bad_checksum + stats.overlong + stats.malformed + stats.truncated
    );
    assert_eq!(rig.gaps, 0, "samples lost at 10 kHz");
}

fn bench_max(c: &mut Criterion) {
    let mut group = c.benchmark_group("pty");
    const BATCH: u64 = 20_000;
    group.throughput(Throughput::Elements(BATCH));
    group.sample_size(20);
    let mut rig = Rig::start(TimeScale::Max, 10_000);
    group.bench_function("samples decoded end to end, time scale max", |b| {
        b.iter(|| rig.samples(BATCH));
    });
    assert_eq!(rig.gaps, 0, "samples lost at time scale max");
    drop(rig);
    group.finish();

    let mut group = c.benchmark_group("pty");
    group.sample_size(10);
    let mut rig = Rig::start(TimeScale::Max, 0);
    group.bench_function(
        "full survey, 4 x (2 s settle + 20 s dwell) at 100 Hz, time scale max",
        |b| {
            b.iter(|| rig.survey());
        },
    );
    group.finish();
}

fn main() {
    realtime_10khz_check();
    let mut criterion = Criterion::default().configure_from_args();
    bench_max(&mut criterion);
    criterion.final_summary();
}
