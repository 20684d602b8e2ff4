//! The daemon and the simulated sonde as child processes (`northfinder run` on the pty that
//! `northfinder simulate` publishes), and the requests the end-to-end tests make of them over
//! the control socket, through the library client and the `ctl` binary.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use northfinder::control::client;
use northfinder::control::events::Event;
use northfinder::control::{DaemonState, Reply, ReplyBody, Request, StatusReport};
use serde_json::Value;

use super::{BIN, HANG_S, wait_for};

/// The simulated sonde, a child process publishing its pty at `link`.
pub struct Sim {
    child: Option<Child>,
    pub link: PathBuf,
    config: PathBuf,
    log: PathBuf,
    /// More `simulate` arguments (e.g. `--trajectory FILE`).
    args: Vec<std::ffi::OsString>,
}

impl Sim {
    /// Starts the simulator at full speed with `faults` (TOML, `[faults.*]` tables) and `seed`.
    pub fn start(dir: &Path, faults: &str, seed: u64) -> Sim {
        Sim::start_at(dir, "\"max\"", faults, seed)
    }

    /// Starts the simulator with device time running at `time_scale` (TOML value).
    pub fn start_at(dir: &Path, time_scale: &str, faults: &str, seed: u64) -> Sim {
        Sim::start_with(dir, time_scale, faults, seed, &[])
    }

    /// [`Sim::start_at`] with more `simulate` arguments.
    pub fn start_with(
        dir: &Path,
        time_scale: &str,
        faults: &str,
        seed: u64,
        args: &[&std::ffi::OsStr],
    ) -> Sim {
        let config = dir.join("simulator.toml");
        std::fs::write(&config, format!("seed = {seed}\ntime_scale = {time_scale}\n{faults}\n"))
            .unwrap();
        let mut sim = Sim {
            child: None,
            link: dir.join("sonde"),
            config,
            log: dir.join("simulator.log"),
            args: args.iter().map(|a| a.to_os_string()).collect(),
        };
        sim.restart();
        sim
    }

    /// (Re)starts the process on the same link path.
    pub fn restart(&mut self) {
        assert!(self.child.is_none());
        let log = std::fs::OpenOptions::new().create(true).append(true).open(&self.log).unwrap();
        let child = Command::new(BIN)
            .args(["simulate", "--link"])
            .arg(&self.link)
            .arg("--config")
            .arg(&self.config)
            .args(&self.args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        self.child = Some(child);
        let link = self.link.clone();
        wait_for("the simulator's pty link", || link.exists().then_some(()));
    }

    /// SIGKILL: the pty vanishes as with a pulled cable, no goodbye.
    pub fn kill(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The simulator's time scale for device time at 10× wall time: slow enough that a silence or a
/// kill mid-survey lasts seconds of wall time.
pub const TEN_X: &str = "10.0";

/// Survey settings short enough for tests (device time, which the simulator runs at full
/// speed) and link timeouts short enough that a dead port is noticed quickly.
pub const FAST_SURVEY: &str = "settle_s = 1.0\ndwell_s = 2.0\nlock_timeout_s = 3.0\n\
    silence_timeout_s = 1.0\nmax_attempts = 3\nmax_dwell_retries = 2\n";

/// The daemon, a child process.
pub struct Daemon {
    child: Option<Child>,
    pub socket: PathBuf,
    pub journal: PathBuf,
    pub config: PathBuf,
    pub log: PathBuf,
}

/// A daemon config for `device`: the simulator's site, quick surveys, quick reconnects.
pub fn daemon_config(dir: &Path, device: &Path, survey: &str) -> String {
    format!(
        "[serial]\ndevice = \"{device}\"\nreply_timeout_s = 1.0\nreconnect_min_s = 0.05\n\
         reconnect_max_s = 0.5\n\n[site]\nlatitude_deg = 60.5\n\n[survey]\n{survey}\n\
         [journal]\npath = \"{journal}\"\n\n[control]\nsocket_path = \"{socket}\"\n\n\
         [log]\nlevel = \"info\"\n",
        device = device.display(),
        journal = dir.join("journal.jsonl").display(),
        socket = dir.join("control.sock").display(),
    )
}

impl Daemon {
    /// Starts `northfinder run` with `config` text and waits until it answers `status`.
    pub fn start(dir: &Path, config: &str) -> Daemon {
        Daemon::start_with_env(dir, config, &[])
    }

    /// [`Daemon::start`] with extra environment variables.
    pub fn start_with_env(dir: &Path, config: &str, env: &[(&str, &std::ffi::OsStr)]) -> Daemon {
        let config_path = dir.join("northfinder.toml");
        std::fs::write(&config_path, config).unwrap();
        let log = dir.join("daemon.log");
        let child = Command::new(BIN)
            .envs(env.iter().copied())
            .args(["run", "--config"])
            .arg(&config_path)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        let mut daemon = Daemon {
            child: None,
            socket: dir.join("control.sock"),
            journal: dir.join("journal.jsonl"),
            config: config_path,
            log,
        };
        daemon.adopt(child);
        daemon
    }

    /// Takes `child`, a `northfinder run` on this daemon's config (started by the caller, e.g.
    /// under `prlimit`), as the running daemon and waits until it answers `status`.
    pub fn adopt(&mut self, child: Child) {
        assert!(self.child.is_none(), "the previous daemon is still running");
        self.child = Some(child);
        wait_for("the daemon's control socket", || {
            client::request(&self.socket, &Request::Status, Some(Duration::from_secs(2))).ok()
        });
    }

    /// The daemon's process id.
    pub fn pid(&self) -> Pid {
        Pid::from_raw(self.child.as_ref().unwrap().id() as i32)
    }

    /// Sends `signal` to the daemon.
    pub fn signal(&self, signal: Signal) {
        kill(self.pid(), signal).unwrap();
    }

    /// Whether the process is still running.
    pub fn alive(&mut self) -> bool {
        self.child.as_mut().unwrap().try_wait().unwrap().is_none()
    }

    /// Waits for the process to exit and returns its exit code.
    pub fn wait_exit(&mut self) -> Option<i32> {
        let child = self.child.as_mut().unwrap();
        let status = wait_for("the daemon to exit", || child.try_wait().unwrap());
        self.child = None;
        status.code()
    }

    /// One request through the library client; its reply.
    pub fn ask(&self, request: Request) -> Reply {
        client::request(&self.socket, &request, Some(Duration::from_secs(HANG_S))).unwrap().reply
    }

    /// The daemon's `status` report.
    pub fn status(&self) -> StatusReport {
        match self.ask(Request::Status) {
            Reply::Ok(ReplyBody::Status(status)) => *status,
            other => panic!("status: {other:?}"),
        }
    }

    /// `survey --wait` through the library client: the final record.
    pub fn survey_wait(&self, label: &str) -> (String, Value) {
        let request = Request::Survey(northfinder::control::SurveyRequest {
            wait: true,
            label: Some(label.into()),
            depth_m: None,
            repeat: false,
            target_sigma_heading_deg: None,
        });
        match client::request(&self.socket, &request, Some(Duration::from_secs(120))).unwrap().reply
        {
            Reply::Ok(ReplyBody::Survey { survey_id, record }) => {
                (survey_id, serde_json::to_value(record).unwrap())
            }
            other => panic!("survey: {other:?}\n{}", self.log_text()),
        }
    }

    /// Every complete record in the journal.
    pub fn journal_records(&self) -> Vec<Value> {
        std::fs::read_to_string(&self.journal)
            .unwrap_or_default()
            .lines()
            .filter_map(|line| serde_json::from_str(line).ok())
            .collect()
    }

    /// Everything the daemon has logged so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// `northfinder ctl --socket SOCKET ARGS...`, run to completion.
pub fn ctl(socket: &Path, args: &[&str]) -> std::process::Output {
    Command::new(BIN).arg("ctl").arg("--socket").arg(socket).args(args).output().unwrap()
}

/// The survey the daemon is running, once it is past its first position.
pub fn wait_mid_survey(daemon: &Daemon) -> String {
    wait_for("a survey in progress", || {
        let status = daemon.status();
        (status.state == DaemonState::Surveying && status.board_position.unwrap_or(0) >= 1)
            .then(|| status.survey_id.unwrap())
    })
}

/// Queues a survey labelled `label` without waiting; its id.
pub fn queue_survey(daemon: &Daemon, label: &str) -> String {
    let request = Request::Survey(northfinder::control::SurveyRequest {
        wait: false,
        label: Some(label.into()),
        depth_m: None,
        repeat: false,
        target_sigma_heading_deg: None,
    });
    match daemon.ask(request) {
        Reply::Ok(ReplyBody::Queued { survey_id, .. }) => survey_id,
        other => panic!("{other:?}"),
    }
}

/// The records of `survey_id` in `journal`, in journal order.
pub fn records_of<'a>(journal: &'a [Value], survey_id: &str) -> Vec<&'a Value> {
    journal.iter().filter(|r| r["survey_id"] == survey_id).collect()
}

/// `ctl --json --compact ARGS`, which must succeed; its reply.
pub fn ctl_ok(socket: &Path, args: &[&str]) -> Value {
    let out = ctl(socket, &[&["--json", "--compact"], args].concat());
    assert!(out.status.success(), "ctl {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `ctl --json --compact ARGS`, which must exit `code` with `says` in its stderr.
pub fn ctl_refused(socket: &Path, args: &[&str], code: i32, says: &str) {
    let out = ctl(socket, &[&["--json", "--compact"], args].concat());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "ctl {args:?}: {stderr}");
    assert!(stderr.contains(says), "ctl {args:?}: {stderr:?} lacks {says:?}");
}

/// Events of `survey_id` from `watch` until it ends.
pub fn events_until_end(watch: &mut client::Watch, survey_id: &str) -> Vec<Event> {
    let mut events = Vec::new();
    loop {
        let line = watch.next_line().unwrap().expect("the daemon closed the stream");
        let Some(event) = line.event else { panic!("unknown event {}", line.raw) };
        if event.survey_id() != Some(survey_id) {
            continue;
        }
        let ended = matches!(event, Event::SurveyEnded { .. });
        events.push(event);
        if ended {
            return events;
        }
    }
}
