//! Control socket end to end: the server against a fake daemon loop (a task answering
//! envelopes), the `ctl` client and binary against the server.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use northfinder::control::client;
use northfinder::control::{
    ControlSocket, Counters, DaemonState, Envelope, ErrorCode, JournalHealth, Reply, ReplyBody,
    Request, ServerSettings, StatusReport, serve,
};
use northfinder::journal::{Record, Status};
use serde_json::Value;
use tokio::sync::{mpsc, oneshot};

use crate::common::{BIN, HANG_S};

/// What the fake daemon loop saw.
#[derive(Default)]
struct Seen {
    requests: AtomicUsize,
}

fn status_report(survey_count: u64) -> StatusReport {
    StatusReport {
        state: DaemonState::Idle,
        survey_id: None,
        queued: 0,
        board_position: Some(0),
        board_locked: true,
        connected: true,
        link: northfinder::control::LinkStatus {
            state: northfinder::control::events::LinkState::Up,
            since_utc: "2026-12-14T01:15:30Z".into(),
            reason: None,
        },
        device_path: "/dev/fake".into(),
        device: None,
        counters: Counters { surveys: survey_count, ..Default::default() },
        journal: JournalHealth {
            path: "/tmp/journal.jsonl".into(),
            ok: true,
            records_written: survey_count,
            write_errors: 0,
            last_error: None,
        },
        last_result: None,
        uptime_s: 1.0,
        static_recording: None,
        open_run: None,
    }
}

/// A stand-in for the daemon loop: answers every envelope the way the real loop is specified
/// to. A `survey` with `wait` is answered after `survey_time`, from a separate task, so the
/// loop keeps answering others meanwhile; a label "reject me" gives a rejected record.
async fn fake_daemon(mut rx: mpsc::Receiver<Envelope>, seen: Arc<Seen>, survey_time: Duration) {
    let mut next_id = 0u64;
    while let Some(Envelope { request, reply }) = rx.recv().await {
        seen.requests.fetch_add(1, Ordering::SeqCst);
        match request {
            Request::Status => {
                let _ = reply.send(Reply::Ok(ReplyBody::Status(Box::new(status_report(next_id)))));
            }
            Request::Last => {
                let _ = reply.send(Reply::Ok(ReplyBody::Last { record: None }));
            }
            Request::Cancel => {
                let _ = reply.send(Reply::Ok(ReplyBody::Cancelled { survey_ids: vec![] }));
            }
            Request::Reload | Request::Watch | Request::RunStart(_) | Request::RunEnd => {
                let _ = reply.send(Reply::error(ErrorCode::Internal, "not in the fake daemon"));
            }
            Request::Survey(survey) => {
                next_id += 1;
                let survey_id = format!("s-{next_id}");
                if survey.wait {
                    tokio::spawn(async move {
                        tokio::time::sleep(survey_time).await;
                        let status = if survey.label.as_deref() == Some("reject me") {
                            Status::Rejected
                        } else {
                            Status::Accepted
                        };
                        let record =
                            stand_in_record(&survey_id, status, survey.label, survey.depth_m);
                        let record = Some(Box::new(record));
                        let _ = reply.send(Reply::Ok(ReplyBody::Survey { survey_id, record }));
                    });
                } else {
                    let _ = reply.send(Reply::Ok(ReplyBody::Queued { survey_id, ahead: 0 }));
                }
            }
            Request::RecordStatic(_) => {
                let _ = reply.send(Reply::error(ErrorCode::Internal, "not in this stand-in"));
            }
        }
    }
}

/// The stand-in's final record of a survey: a solved record of the 0.1.0 journal, renamed,
/// labelled and placed as asked, its azimuth 42°.
fn stand_in_record(
    survey_id: &str,
    status: Status,
    label: Option<String>,
    depth_m: Option<f64>,
) -> Record {
    let journal = include_str!("../fixtures/journal-v1.jsonl");
    let mut record: Record = serde_json::from_str(journal.lines().next().unwrap()).unwrap();
    (record.survey_id, record.status, record.attempt) = (survey_id.into(), status, 1);
    (record.label, record.depth_m) = (label, depth_m);
    record.solution.as_mut().unwrap().angles.azimuth_deg = 42.0;
    record
}

struct Harness {
    path: PathBuf,
    seen: Arc<Seen>,
    stop: Option<oneshot::Sender<()>>,
    server: tokio::task::JoinHandle<()>,
    _dir: tempfile::TempDir,
}

impl Harness {
    async fn start(adjust: impl FnOnce(&mut ServerSettings)) -> Harness {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("control.sock");
        let mut settings = ServerSettings::new(&path);
        adjust(&mut settings);
        let socket = ControlSocket::bind(&settings).unwrap();
        let (tx, rx) = mpsc::channel(16);
        let seen = Arc::new(Seen::default());
        tokio::spawn(fake_daemon(rx, Arc::clone(&seen), Duration::from_millis(300)));
        let (stop, stopped) = oneshot::channel::<()>();
        let server = tokio::spawn(async move {
            serve(socket, settings, tx, async {
                let _ = stopped.await;
            })
            .await
            .unwrap();
        });
        Harness { path, seen, stop: Some(stop), server, _dir: dir }
    }

    async fn stop(mut self) {
        let _ = self.stop.take().unwrap().send(());
        tokio::time::timeout(Duration::from_secs(HANG_S), &mut self.server)
            .await
            .expect("server stops")
            .unwrap();
    }

    /// One request through the library client, off the runtime's threads.
    async fn ask(&self, request: Request) -> Reply {
        let path = self.path.clone();
        tokio::task::spawn_blocking(move || {
            client::request(&path, &request, Some(Duration::from_secs(HANG_S))).unwrap().reply
        })
        .await
        .unwrap()
    }
}

/// Sends raw bytes on a fresh connection and reads every reply line until the server closes.
fn raw_exchange(path: &Path, bytes: &[u8]) -> Vec<Value> {
    let mut stream = UnixStream::connect(path).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(HANG_S))).unwrap();
    stream.write_all(bytes).unwrap();
    stream.shutdown(std::net::Shutdown::Write).unwrap();
    BufReader::new(stream)
        .lines()
        .map(|line| serde_json::from_str(&line.unwrap()).unwrap())
        .collect()
}

fn error_text(reply: &Value) -> &str {
    assert_eq!(reply["ok"], false, "{reply}");
    reply["error"].as_str().unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn socket_is_created_with_its_mode_and_removed_on_shutdown() {
    let harness = Harness::start(|_| {}).await;
    let metadata = std::fs::symlink_metadata(&harness.path).unwrap();
    assert!(metadata.file_type().is_socket());
    assert_eq!(metadata.permissions().mode() & 0o777, 0o660);
    let path = harness.path.clone();
    harness.stop().await;
    assert!(!path.exists(), "socket file removed on shutdown");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn many_concurrent_clients_all_get_their_answer() {
    let harness = Arc::new(Harness::start(|_| {}).await);
    let mut clients = Vec::new();
    for i in 0..40 {
        let harness = Arc::clone(&harness);
        clients.push(tokio::spawn(async move {
            let request = match i % 4 {
                0 => Request::Status,
                1 => Request::Last,
                2 => Request::Cancel,
                _ => Request::Survey(Default::default()),
            };
            (i, harness.ask(request).await)
        }));
    }
    for client in clients {
        let (i, reply) = client.await.unwrap();
        match (i % 4, reply) {
            (0, Reply::Ok(ReplyBody::Status(status))) => assert!(status.connected),
            (1, Reply::Ok(ReplyBody::Last { record: None })) => {}
            (2, Reply::Ok(ReplyBody::Cancelled { .. })) => {}
            (3, Reply::Ok(ReplyBody::Queued { survey_id, .. })) => {
                assert!(survey_id.starts_with("s-"))
            }
            (kind, reply) => panic!("client {i} (kind {kind}) got {reply:?}"),
        }
    }
    assert_eq!(harness.seen.requests.load(Ordering::SeqCst), 40);
    Arc::into_inner(harness).unwrap().stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_gets_error_replies_and_reaches_nothing() {
    let harness = Harness::start(|_| {}).await;
    let garbage: &[&[u8]] = &[
        b"hello\n",
        b"{\n",
        b"\xff\xfe\x00\x01\n",
        b"[]\n",
        b"{\"cmd\":\"format-disk\"}\n",
        b"{\"cmd\":\"status\",\"verbose\":true}\n",
        b"{\"cmd\":\"survey\",\"depth_m\":-5}\n",
        b"{\"cmd\":\"survey\",\"label\":\"bell\\u0007\"}\n",
        b"{\"cmd\":\"survey\",\"wait\":1}\n",
        b"\n",
    ];
    for bytes in garbage {
        let path = harness.path.clone();
        let replies =
            tokio::task::spawn_blocking(move || raw_exchange(&path, bytes)).await.unwrap();
        assert_eq!(replies.len(), 1, "{:?}", String::from_utf8_lossy(bytes));
        assert!(!error_text(&replies[0]).is_empty());
        assert_eq!(replies[0]["code"], "bad_request");
    }
    assert_eq!(
        harness.seen.requests.load(Ordering::SeqCst),
        0,
        "no refused request may reach the daemon loop"
    );
    // Good and bad lines on one connection: answered in order, one reply each.
    let path = harness.path.clone();
    let replies = tokio::task::spawn_blocking(move || {
        raw_exchange(
            &path,
            b"{\"cmd\":\"status\"}\nnope\n{\"cmd\":\"last\"}\r\n{\"cmd\":\"cancel\"}",
        )
    })
    .await
    .unwrap();
    assert_eq!(replies.len(), 4);
    assert_eq!(replies[0]["reply"], "status");
    assert!(error_text(&replies[1]).contains("malformed JSON"));
    assert_eq!(replies[1]["code"], "bad_request");
    assert_eq!(replies[2]["reply"], "last");
    assert_eq!(replies[3]["reply"], "cancelled");
    assert_eq!(harness.seen.requests.load(Ordering::SeqCst), 3);
    harness.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_oversized_line_is_refused_without_being_buffered() {
    let harness = Harness::start(|_| {}).await;
    // 100 kB: an error reply, then the connection is closed.
    let path = harness.path.clone();
    let replies = tokio::task::spawn_blocking(move || {
        let mut stream = UnixStream::connect(&path).unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(HANG_S))).unwrap();
        let line = format!("{{\"cmd\":\"survey\",\"label\":\"{}\"}}\n", "x".repeat(100_000));
        // The server stops reading at the cap, so this write may fail with EPIPE; the reply
        // must be readable either way.
        let _ = stream.write_all(line.as_bytes());
        let mut text = String::new();
        let _ = stream.read_to_string(&mut text);
        text
    })
    .await
    .unwrap();
    let reply: Value = serde_json::from_str(replies.lines().next().unwrap()).unwrap();
    assert!(error_text(&reply).contains("too long"), "{reply}");
    assert_eq!(reply["code"], "bad_request", "{reply}");

    // 16 MB without a newline: if the server buffered it, the write would complete; because
    // it stops reading at the 4 KiB cap and closes, the write must fail with a broken pipe
    // long before (the socket buffers hold a few hundred kB at most).
    let path = harness.path.clone();
    let write_result = tokio::task::spawn_blocking(move || {
        let mut stream = UnixStream::connect(&path).unwrap();
        stream.set_write_timeout(Some(Duration::from_secs(HANG_S))).unwrap();
        stream.write_all(&vec![b'{'; 16 << 20])
    })
    .await
    .unwrap();
    let error = write_result.expect_err("the server must not swallow 16 MB");
    assert!(
        matches!(
            error.kind(),
            std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::ConnectionReset
        ),
        "{error}"
    );
    assert_eq!(harness.seen.requests.load(Ordering::SeqCst), 0);
    // And the server carries on.
    assert!(harness.ask(Request::Status).await.is_ok());
    harness.stop().await;
}

/// A line just over the cap (4097 bytes of content and its newline, all of it read): the error
/// reply, then the connection closed, as for any oversized line (docs/DAEMON.md).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_line_one_byte_over_the_cap_closes_the_connection() {
    let harness = Harness::start(|_| {}).await;
    let path = harness.path.clone();
    let text = tokio::task::spawn_blocking(move || {
        let mut stream = UnixStream::connect(&path).unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(HANG_S))).unwrap();
        let head = "{\"cmd\":\"status\",\"label\":\"";
        let line = format!("{head}{}\"}}\n", "x".repeat(4097 - head.len() - 2));
        assert_eq!(line.len(), 4098);
        stream.write_all(line.as_bytes()).unwrap();
        // A read timeout (the connection left open) fails the test via the error below.
        let mut text = String::new();
        stream.read_to_string(&mut text).map(|_| text)
    })
    .await
    .unwrap()
    .expect("the server closes the connection after the error");
    let replies: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(replies.len(), 1, "{text}");
    assert!(error_text(&replies[0]).contains("too long"), "{text}");
    assert_eq!(replies[0]["code"], "bad_request");
    harness.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stalled_clients_hold_nothing_up() {
    let harness = Harness::start(|settings| {
        settings.read_timeout = Duration::from_secs(2);
        settings.write_timeout = Duration::from_secs(1);
    })
    .await;
    let path = harness.path.clone();
    let stalled = tokio::task::spawn_blocking(move || {
        let mut held = Vec::new();
        for i in 0..30 {
            let mut stream = UnixStream::connect(&path).unwrap();
            match i % 3 {
                // Connects and says nothing.
                0 => {}
                // Half a request, no newline.
                1 => stream.write_all(b"{\"cmd\":\"sta").unwrap(),
                // Pipelines requests and never reads the replies.
                _ => {
                    for _ in 0..50 {
                        stream.write_all(b"{\"cmd\":\"status\"}\n").unwrap();
                    }
                }
            }
            held.push(stream);
        }
        held
    })
    .await
    .unwrap();
    // While all thirty stall, other clients are served, including one waiting for a survey.
    let waiting = harness.ask(Request::Survey(northfinder::control::SurveyRequest {
        wait: true,
        ..Default::default()
    }));
    let (status, survey) = tokio::join!(harness.ask(Request::Status), waiting);
    assert!(matches!(status, Reply::Ok(ReplyBody::Status(_))), "{status:?}");
    assert!(matches!(survey, Reply::Ok(ReplyBody::Survey { .. })), "{survey:?}");
    // A silent client is told why it is dropped, then closed, once the read timeout passes.
    let silent = tokio::task::spawn_blocking(move || {
        let mut silent = stalled.into_iter().next().unwrap();
        silent.set_read_timeout(Some(Duration::from_secs(HANG_S))).unwrap();
        let mut text = String::new();
        silent.read_to_string(&mut text).unwrap();
        text
    })
    .await
    .unwrap();
    let reply: Value = serde_json::from_str(silent.trim()).unwrap();
    assert!(error_text(&reply).contains("no complete request line"), "{reply}");
    assert_eq!(reply["code"], "bad_request", "{reply}");
    harness.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_beyond_the_cap_are_told_so() {
    let harness = Harness::start(|settings| settings.max_connections = 2).await;
    let path = harness.path.clone();
    let (held, refused) = tokio::task::spawn_blocking(move || {
        let held: Vec<_> = (0..2).map(|_| UnixStream::connect(&path).unwrap()).collect();
        let third = UnixStream::connect(&path).unwrap();
        third.set_read_timeout(Some(Duration::from_secs(HANG_S))).unwrap();
        let mut text = String::new();
        let _ = BufReader::new(third).read_line(&mut text);
        (held, text)
    })
    .await
    .unwrap();
    let reply: Value = serde_json::from_str(&refused).unwrap();
    assert!(error_text(&reply).contains("too many control connections"), "{reply}");
    assert_eq!(reply["code"], "busy", "{reply}");
    drop(held);
    harness.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn survey_wait_round_trip_carries_the_final_record() {
    let harness = Harness::start(|_| {}).await;
    let reply = harness
        .ask(Request::Survey(northfinder::control::SurveyRequest {
            wait: true,
            label: Some("stn 7".into()),
            depth_m: Some(1234.5),
            repeat: false,
            target_sigma_heading_deg: None,
        }))
        .await;
    let Reply::Ok(ReplyBody::Survey { survey_id, record }) = reply else {
        panic!("{reply:?}");
    };
    // The record as the socket carried it: the journal's JSON of the stand-in's record.
    let record = serde_json::to_value(record).unwrap();
    assert_eq!(record["survey_id"], survey_id.as_str());
    assert_eq!(record["label"], "stn 7");
    assert_eq!(record["depth_m"], 1234.5);
    assert_eq!(record["status"], "accepted");
    assert_eq!(record["azimuth_deg"], 42.0);
    harness.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_daemon_that_drops_or_ignores_requests_gives_errors_not_hangs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("control.sock");
    let mut settings = ServerSettings::new(&path);
    settings.reply_timeout = Duration::from_millis(500);
    let socket = ControlSocket::bind(&settings).unwrap();
    let (tx, mut rx) = mpsc::channel::<Envelope>(4);
    // This loop drops `status` unanswered and sits on everything else.
    tokio::spawn(async move {
        let mut kept = Vec::new();
        while let Some(envelope) = rx.recv().await {
            if envelope.request != Request::Status {
                kept.push(envelope);
            }
        }
    });
    let (stop, stopped) = oneshot::channel::<()>();
    let server = tokio::spawn(serve(socket, settings, tx, async {
        let _ = stopped.await;
    }));
    let ask = |request: Request| {
        let path = path.clone();
        tokio::task::spawn_blocking(move || {
            client::request(&path, &request, Some(Duration::from_secs(HANG_S))).unwrap().reply
        })
    };
    let Reply::Error { code: ErrorCode::ShuttingDown, error: dropped } =
        ask(Request::Status).await.unwrap()
    else {
        panic!("a dropped request must be an error reply");
    };
    assert!(dropped.contains("without answering"), "{dropped}");
    let Reply::Error { code: ErrorCode::Busy, error: ignored } = ask(Request::Last).await.unwrap()
    else {
        panic!("an unanswered request must time out into an error reply");
    };
    assert!(ignored.contains("did not answer"), "{ignored}");
    stop.send(()).unwrap();
    server.await.unwrap().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctl_binary_prints_replies_and_exits_by_outcome() {
    let harness = Harness::start(|_| {}).await;
    let socket = harness.path.to_str().unwrap().to_owned();
    let ctl = |args: Vec<String>| {
        tokio::task::spawn_blocking(move || {
            Command::new(BIN).arg("ctl").args(args).output().unwrap()
        })
    };
    let args = |rest: &[&str]| -> Vec<String> {
        ["--socket", &socket].iter().chain(rest).map(|s| s.to_string()).collect()
    };

    let out = ctl(args(&["status"])).await.unwrap();
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    let printed: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(printed["ok"], true);
    assert_eq!(printed["state"], "idle");

    let out = ctl(args(&["--compact", "survey", "--wait", "--label", "stn 1"])).await.unwrap();
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    assert_eq!(out.stdout.iter().filter(|&&b| b == b'\n').count(), 1, "one line");
    let printed: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(printed["record"]["status"], "accepted");

    let out = ctl(args(&["survey", "--wait", "--label", "reject me"])).await.unwrap();
    assert_eq!(out.status.code(), Some(4), "a survey not accepted: {out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("ended rejected"));

    let out = ctl(args(&["survey", "--depth-m", "-1"])).await.unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("depth_m"));

    let missing = harness.path.with_file_name("absent.sock");
    let out = ctl(vec!["--socket".into(), missing.to_str().unwrap().into(), "status".into()])
        .await
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("is the daemon running?") && stderr.contains("absent.sock"),
        "{stderr}"
    );

    let stale = harness.path.with_file_name("stale.sock");
    drop(std::os::unix::net::UnixListener::bind(&stale).unwrap());
    let out =
        ctl(vec!["--socket".into(), stale.to_str().unwrap().into(), "last".into()]).await.unwrap();
    assert_eq!(out.status.code(), Some(3), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("connection refused"));
    harness.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctl_reports_an_error_reply_with_exit_1() {
    // A server that refuses everything, as the real one does for e.g. a full queue.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("control.sock");
    let settings = ServerSettings::new(&path);
    let socket = ControlSocket::bind(&settings).unwrap();
    let (tx, mut rx) = mpsc::channel::<Envelope>(4);
    tokio::spawn(async move {
        while let Some(envelope) = rx.recv().await {
            let _ =
                envelope.reply.send(Reply::error(ErrorCode::QueueFull, "survey queue full (8)"));
        }
    });
    let (stop, stopped) = oneshot::channel::<()>();
    let server = tokio::spawn(serve(socket, settings, tx, async {
        let _ = stopped.await;
    }));
    let socket_arg = path.to_str().unwrap().to_owned();
    let out = tokio::task::spawn_blocking(move || {
        Command::new(BIN).args(["ctl", "--socket", &socket_arg, "survey"]).output().unwrap()
    })
    .await
    .unwrap();
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("survey queue full"));
    let printed: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(printed["ok"], false);
    stop.send(()).unwrap();
    server.await.unwrap().unwrap();
}

// ------------------------------------------------------------------------------------------
// End to end: `northfinder simulate` on a real pty, `northfinder run` on it, requests over the
// control socket (library client and the `ctl` binary).
// ------------------------------------------------------------------------------------------

mod e2e {
    use super::*;
    use crate::common::daemon::{
        Daemon, FAST_SURVEY, Sim, ctl, daemon_config, queue_survey, records_of, wait_mid_survey,
    };
    use crate::common::wait_for;
    use nix::sys::signal::Signal;
    use std::process::Stdio;

    #[test]
    fn ctl_survey_wait_returns_an_accepted_record_and_garbage_changes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let sim = Sim::start(dir.path(), "", 11);
        let mut daemon =
            Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));

        // Garbage and a 100 kB line: error replies, nothing queued, the daemon stays up.
        for bytes in [&b"hello\n"[..], b"{\"cmd\":\"survey\",\"depth_m\":-1}\n", b"\x00\xff\n"] {
            let replies = raw_exchange(&daemon.socket, bytes);
            assert!(!error_text(&replies[0]).is_empty());
            assert_eq!(replies[0]["code"], "bad_request");
        }
        let mut big = UnixStream::connect(&daemon.socket).unwrap();
        big.set_read_timeout(Some(Duration::from_secs(HANG_S))).unwrap();
        let _ = big.write_all(
            format!("{{\"cmd\":\"survey\",\"label\":\"{}\"}}\n", "x".repeat(100_000)).as_bytes(),
        );
        let mut text = String::new();
        let _ = big.read_to_string(&mut text);
        let reply: Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
        assert!(error_text(&reply).contains("too long"), "{reply}");
        assert_eq!(reply["code"], "bad_request", "{reply}");
        assert!(daemon.alive());
        let status = daemon.status();
        assert_eq!((status.queued, status.survey_id.as_deref()), (0, None), "nothing was queued");
        assert!(daemon.journal_records().is_empty(), "nothing was surveyed");

        // The main job, as an operator runs it.
        let out = ctl(
            &daemon.socket,
            &["--compact", "survey", "--wait", "--label", "stn 1", "--depth-m", "1234.5"],
        );
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}\n{}",
            String::from_utf8_lossy(&out.stderr),
            daemon.log_text()
        );
        let printed: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(printed["ok"], true);
        let record = &printed["record"];
        assert_eq!(record["status"], "accepted", "{record}");
        assert_eq!(record["label"], "stn 1");
        assert_eq!(record["depth_m"], 1234.5);
        assert_eq!(record["survey_id"], printed["survey_id"]);
        assert_eq!(record["device"]["serial"], "SIM-0001");
        assert!(record["azimuth_deg"].is_number() && record["sigma_heading_deg"].is_number());
        // It is what the journal holds, durably.
        let journal = daemon.journal_records();
        assert_eq!(journal.last(), Some(record), "the reply is the journal's final record");

        let out = ctl(&daemon.socket, &["last"]);
        assert_eq!(out.status.code(), Some(0));
        let last: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(&last["record"], record);

        let status = daemon.status();
        assert!(status.connected);
        assert_eq!(status.state, DaemonState::Idle);
        assert_eq!(status.device.as_ref().map(|d| d.serial.as_str()), Some("SIM-0001"));
        assert!(status.counters.frames > 0 && status.counters.surveys == 1, "{status:?}");
        assert!(status.journal.ok && status.journal.records_written == journal.len() as u64);
        let last_result = status.last_result.unwrap();
        assert_eq!(last_result.status, Some(northfinder::journal::Status::Accepted));
        assert_eq!(
            last_result.survey_id.as_ref(),
            record["survey_id"].as_str().map(String::from).as_ref()
        );

        // SIGTERM when idle: a clean exit that removes the socket.
        daemon.signal(Signal::SIGTERM);
        assert_eq!(daemon.wait_exit(), Some(0));
        assert!(!daemon.socket.exists());
        assert!(!daemon.log_text().contains("panicked"));
    }

    /// Random faults of every kind the simulator has, seeded: vibration bursts at random times
    /// (about one per minute of device time, so a few surveys are shaken), corrupted bytes and
    /// dropped frames throughout, one silent window and one unplug window (device time).
    const SOAK_FAULTS: &str = "[faults.vibration]\nenabled = true\nrandom_rate_per_h = 60.0\n\
        duration_s = 2.0\n[faults.corruption]\nenabled = true\nbyte_rate = 0.0002\n\
        [faults.drop]\nenabled = true\nframe_rate = 0.002\n[faults.silence]\nenabled = true\n\
        start_s = 300.0\nduration_s = 3.0\n[faults.unplug]\nenabled = true\nstart_s = 700.0\n\
        duration_s = 2.0\n";

    /// The soak: 100 consecutive surveys against a faulty sonde. Zero panics, the daemon up
    /// throughout, and every survey accounted for in the journal: one record per attempt,
    /// attempts numbered 1..=n, the reply's final record being the journal's last attempt.
    #[test]
    fn soak_100_surveys_with_random_faults_all_accounted_for() {
        const SURVEYS: usize = 100;
        let dir = tempfile::tempdir().unwrap();
        let sim = Sim::start(dir.path(), SOAK_FAULTS, 20261214);
        let mut daemon =
            Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
        let mut finals = Vec::new();
        for i in 0..SURVEYS {
            finals.push(daemon.survey_wait(&format!("soak {i}")));
            assert!(daemon.alive(), "daemon died during survey {i}:\n{}", daemon.log_text());
        }
        let journal = daemon.journal_records();
        let mut by_survey: std::collections::BTreeMap<String, Vec<&Value>> = Default::default();
        for record in &journal {
            let id = record["survey_id"].as_str().expect("every record has a survey id");
            by_survey.entry(id.to_owned()).or_default().push(record);
        }
        assert_eq!(by_survey.len(), SURVEYS, "one journal survey per request, no strays");
        let mut tally: std::collections::BTreeMap<String, usize> = Default::default();
        for (i, (survey_id, final_record)) in finals.iter().enumerate() {
            let attempts = by_survey
                .get(survey_id)
                .unwrap_or_else(|| panic!("survey {i} ({survey_id}) is not in the journal"));
            let numbers: Vec<u64> =
                attempts.iter().map(|r| r["attempt"].as_u64().unwrap()).collect();
            let expected: Vec<u64> = (1..=attempts.len() as u64).collect();
            assert_eq!(numbers, expected, "survey {survey_id}: attempts out of order");
            assert_eq!(*attempts.last().unwrap(), final_record, "survey {survey_id}: final record");
            assert_eq!(final_record["label"], format!("soak {i}"));
            for record in attempts {
                let status = record["status"].as_str().unwrap();
                assert!(
                    ["accepted", "rejected", "aborted", "failed"].contains(&status),
                    "{record}"
                );
                if status != "accepted" && status != "rejected" {
                    assert!(record["error"].is_string(), "{status} without an error: {record}");
                }
            }
            let final_status = final_record["status"].as_str().unwrap();
            if final_status != "accepted" {
                eprintln!("soak: survey {i} ended {final_status}: {}", final_record["error"]);
            }
            *tally.entry(final_status.to_owned()).or_default() += 1;
        }
        eprintln!("soak: {SURVEYS} surveys, {} attempts, final statuses {tally:?}", journal.len());
        // Faults are sparse: most surveys must still succeed, or the daemon is not coping.
        assert!(tally.get("accepted").copied().unwrap_or(0) >= SURVEYS * 3 / 4, "{tally:?}");
        let status = daemon.status();
        eprintln!("soak: counters {:?}", status.counters);
        assert_eq!(status.counters.surveys, SURVEYS as u64);
        assert!(status.counters.errors > 0, "the corruption fault was on: {status:?}");
        daemon.signal(Signal::SIGTERM);
        assert_eq!(daemon.wait_exit(), Some(0));
        let log = daemon.log_text();
        assert!(!log.contains("panicked"), "{log}");
    }

    /// Device time at 10x: a test survey (4 × (travel + settle + dwell) ≈ 18 s of device time)
    /// takes about 2 s of wall time, long enough to act in the middle of it.
    #[test]
    fn a_full_survey_queue_refuses_more_and_cancel_empties_it() {
        use northfinder::daemon::service::MAX_QUEUED_SURVEYS;
        let dir = tempfile::tempdir().unwrap();
        // Real time: the first survey takes seconds, so every request below finds it running.
        let sim = Sim::start_at(dir.path(), "1.0", "", 5);
        let mut daemon =
            Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
        let survey = || {
            Request::Survey(northfinder::control::SurveyRequest {
                wait: false,
                label: None,
                depth_m: None,
                repeat: false,
                target_sigma_heading_deg: None,
            })
        };
        let replies: Vec<Reply> =
            (0..MAX_QUEUED_SURVEYS + 4).map(|_| daemon.ask(survey())).collect();
        let refused: Vec<(ErrorCode, &String)> = replies
            .iter()
            .filter_map(|r| {
                if let Reply::Error { code, error } = r { Some((*code, error)) } else { None }
            })
            .collect();
        // One survey runs (it may leave the queue before or after the second request), at most
        // MAX_QUEUED_SURVEYS wait, the rest are refused with a reason and its code.
        assert!((3..=4).contains(&refused.len()), "{replies:?}");
        assert!(
            refused
                .iter()
                .all(|(code, text)| *code == ErrorCode::QueueFull && text.contains("queue full")),
            "{refused:?}"
        );
        let status = daemon.status();
        assert_eq!(status.queued, MAX_QUEUED_SURVEYS, "{status:?}");
        assert!(daemon.alive());
        // Cancel empties the queue and stops the running survey.
        assert!(matches!(daemon.ask(Request::Cancel), Reply::Ok(_)));
        assert_eq!(daemon.status().queued, 0);
    }

    const TEN_X: &str = "10.0";

    #[test]
    fn simulator_killed_mid_survey_and_restarted_gives_aborted_then_accepted() {
        let dir = tempfile::tempdir().unwrap();
        let mut sim = Sim::start_at(dir.path(), TEN_X, "", 3);
        let mut daemon =
            Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
        let pid = daemon.pid();
        let survey_id = queue_survey(&daemon, "pulled cable");
        assert_eq!(wait_mid_survey(&daemon), survey_id);
        sim.kill();
        let journal = wait_for("the interrupted survey's record", || {
            let journal = daemon.journal_records();
            (!records_of(&journal, &survey_id).is_empty()).then_some(journal)
        });
        // Its last attempt (an earlier one may have been rejected on S) is the aborted one.
        let aborted = *records_of(&journal, &survey_id).last().unwrap();
        assert_eq!(aborted["status"], "aborted", "{aborted}");
        assert!(aborted["error"].is_string());
        let status = daemon.status();
        assert!(!status.connected, "{status:?}");
        // While the sonde is away, the daemon waits with backoff instead of spinning.
        assert!(daemon.alive());
        sim.restart();
        wait_for("the daemon to reconnect", || daemon.status().connected.then_some(()));
        let (_, record) = daemon.survey_wait("after re-plug");
        assert_eq!(record["status"], "accepted", "{record}\n{}", daemon.log_text());
        assert_eq!(daemon.pid(), pid, "no restart of the daemon");
        assert!(daemon.alive());
        assert!(daemon.status().counters.reconnects >= 1);
        daemon.signal(Signal::SIGTERM);
        assert_eq!(daemon.wait_exit(), Some(0));
    }

    #[test]
    fn sighup_applies_a_good_config_and_keeps_the_old_one_on_a_bad_one() {
        let dir = tempfile::tempdir().unwrap();
        let sim = Sim::start(dir.path(), "", 5);
        let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
        let mut daemon = Daemon::start(dir.path(), &config);
        let (_, first) = daemon.survey_wait("before reload");
        assert_eq!(first["status"], "accepted", "{first}");

        // A good new config: a longer dwell, so a different digest.
        std::fs::write(&daemon.config, config.replace("dwell_s = 2.0", "dwell_s = 3.0")).unwrap();
        daemon.signal(Signal::SIGHUP);
        wait_for("the reload to be logged", || {
            daemon.log_text().contains("configuration reloaded").then_some(())
        });
        let (_, second) = daemon.survey_wait("after a good reload");
        assert_eq!(second["status"], "accepted", "{second}");
        assert_ne!(second["config_digest"], first["config_digest"], "the new config is in force");

        // A bad one: refused, logged with the key, the running config kept.
        std::fs::write(&daemon.config, config.replace("dwell_s = 2.0", "dwell_s = -3.0")).unwrap();
        daemon.signal(Signal::SIGHUP);
        wait_for("the refusal to be logged", || {
            daemon.log_text().contains("new configuration refused").then_some(())
        });
        let log = daemon.log_text();
        assert!(log.contains("dwell_s"), "the refusal names the key:\n{log}");
        assert!(daemon.alive());
        let (_, third) = daemon.survey_wait("after a bad reload");
        assert_eq!(third["status"], "accepted", "{third}");
        assert_eq!(third["config_digest"], second["config_digest"], "the old config stays");
        daemon.signal(Signal::SIGTERM);
        assert_eq!(daemon.wait_exit(), Some(0));
    }

    #[test]
    fn sigterm_mid_survey_records_it_aborted_and_exits_cleanly() {
        let dir = tempfile::tempdir().unwrap();
        let sim = Sim::start_at(dir.path(), TEN_X, "", 6);
        let mut daemon =
            Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
        // A client waiting on the survey, and one queued behind it.
        let socket = daemon.socket.clone();
        let waiter = std::thread::spawn(move || {
            let request = Request::Survey(northfinder::control::SurveyRequest {
                wait: true,
                ..Default::default()
            });
            client::request(&socket, &request, Some(Duration::from_secs(HANG_S)))
        });
        let survey_id = wait_mid_survey(&daemon);
        let queued_id = queue_survey(&daemon, "never started");
        daemon.signal(Signal::SIGTERM);
        assert_eq!(daemon.wait_exit(), Some(0), "{}", daemon.log_text());
        let journal = daemon.journal_records();
        let last = *records_of(&journal, &survey_id).last().unwrap();
        assert_eq!(last["status"], "aborted", "{last}");
        assert!(last["error"].as_str().unwrap().contains("shutting down"));
        assert!(
            records_of(&journal, &queued_id).is_empty(),
            "a survey never started has no record"
        );
        // The waiting client is answered (its record, or the shutdown), never left hanging.
        match waiter.join().unwrap() {
            Ok(client::Exchange { reply: Reply::Ok(ReplyBody::Survey { record, .. }), .. }) => {
                assert_eq!(record.map(|r| r.status), Some(Status::Aborted))
            }
            Ok(client::Exchange {
                reply: Reply::Error { code: ErrorCode::ShuttingDown, error },
                ..
            }) => assert!(!error.is_empty()),
            Ok(other) => panic!("{other:?}"),
            Err(client::ClientError::NoReply { .. }) => {
                panic!("the waiting client got no answer before the daemon exited")
            }
            Err(other) => panic!("{other}"),
        }
        assert!(!daemon.socket.exists(), "socket removed on exit");
        assert!(!daemon.log_text().contains("panicked"));
    }

    /// What the unit's `Type=notify` and `WatchdogSec=` rely on, checked without systemd: the
    /// daemon tells NOTIFY_SOCKET `READY=1` once the journal is open and the control socket
    /// bound, feeds the watchdog at least every half period while idle and while surveying,
    /// and says `STOPPING=1` on SIGTERM.
    #[test]
    fn sd_notify_ready_watchdog_and_stopping_reach_the_service_manager() {
        use std::os::unix::net::UnixDatagram;
        let dir = tempfile::tempdir().unwrap();
        let notify_path = dir.path().join("notify.sock");
        let manager = UnixDatagram::bind(&notify_path).unwrap();
        manager.set_read_timeout(Some(Duration::from_secs(HANG_S))).unwrap();
        let next_message = || {
            let mut buffer = [0u8; 4096];
            let n = manager.recv(&mut buffer).expect("a notification in time");
            String::from_utf8_lossy(&buffer[..n]).into_owned()
        };
        // 5x: a survey lasts about 3.6 s of wall time, long enough to see pings within it.
        let sim = Sim::start_at(dir.path(), "5.0", "", 8);
        let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
        // Half a second: the daemon must ping every 0.25 s.
        let mut daemon = Daemon::start_with_env(
            dir.path(),
            &config,
            &[
                ("NOTIFY_SOCKET", notify_path.as_os_str()),
                ("WATCHDOG_USEC", std::ffi::OsStr::new("500000")),
            ],
        );
        let first = next_message();
        assert!(first.lines().any(|l| l == "READY=1"), "first notification: {first:?}");
        assert!(daemon.journal.exists(), "READY only once the journal is open");
        // Idle: pings keep coming.
        for _ in 0..3 {
            let message = next_message();
            assert!(message.lines().any(|l| l == "WATCHDOG=1"), "{message:?}");
        }
        // Surveying: the loop is busy with samples and still feeds the watchdog.
        let survey_id = queue_survey(&daemon, "watchdog");
        wait_mid_survey(&daemon);
        for _ in 0..3 {
            let message = next_message();
            assert!(message.lines().any(|l| l == "WATCHDOG=1"), "{message:?}");
        }
        assert_eq!(daemon.status().state, DaemonState::Surveying, "pinged while surveying");
        daemon.signal(Signal::SIGTERM);
        let stopping = wait_for("STOPPING=1", || {
            let message = next_message();
            message.lines().any(|l| l == "STOPPING=1").then_some(message)
        });
        assert!(!stopping.is_empty());
        assert_eq!(daemon.wait_exit(), Some(0));
        let journal = daemon.journal_records();
        assert_eq!(records_of(&journal, &survey_id).last().unwrap()["status"], "aborted");
    }

    /// Journal write failures, as with a full disk: the daemon is restarted on an existing
    /// journal under a file-size limit 10 bytes above that journal's size (`prlimit`, which
    /// binds root too, unlike permissions; `ulimit -f` semantics: SIGXFSZ left at its default,
    /// which kills a process that does not ignore it), so the first append is torn after 10
    /// bytes and every later one fails. The daemon logs it, reports it on `status`, keeps
    /// surveying and answering, and loses nothing already written (the reader skips the torn
    /// line).
    #[test]
    fn a_failing_journal_is_reported_on_status_and_the_daemon_carries_on() {
        use std::os::unix::process::CommandExt;
        if Command::new("prlimit").arg("--version").output().is_err() {
            eprintln!("skipped: prlimit (util-linux) not installed");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let sim = Sim::start(dir.path(), "", 9);
        let config = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
        let mut daemon = Daemon::start(dir.path(), &config);
        let (_, first) = daemon.survey_wait("before the disk fills");
        assert_eq!(first["status"], "accepted");
        daemon.signal(Signal::SIGTERM);
        assert_eq!(daemon.wait_exit(), Some(0));
        let written = std::fs::read(&daemon.journal).unwrap();

        let mut command = Command::new("prlimit");
        command
            .arg(format!("--fsize={0}:{0}", written.len() + 10))
            .arg("--")
            .arg(BIN)
            .args(["run", "--config"])
            .arg(&daemon.config)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            // A pipe: the log is not subject to the file-size limit.
            .stderr(Stdio::piped());
        // SAFETY: only an async-signal-safe sigaction between fork and exec. SIGXFSZ at its
        // default, as a shell's `ulimit -f` leaves it (the test harness might not): the daemon
        // must ignore it itself to get EFBIG instead of being killed (exit 153).
        unsafe {
            command.pre_exec(|| {
                nix::sys::signal::signal(Signal::SIGXFSZ, nix::sys::signal::SigHandler::SigDfl)
                    .map(|_| ())
                    .map_err(std::io::Error::from)
            });
        }
        let mut child = command.spawn().unwrap();
        let mut stderr = child.stderr.take().unwrap();
        let log_copy = daemon.log.clone();
        let copier = std::thread::spawn(move || {
            let mut file = std::fs::File::create(log_copy).unwrap();
            let _ = std::io::copy(&mut stderr, &mut file);
        });
        daemon.adopt(child);
        let (_, second) = daemon.survey_wait("disk full");
        assert_eq!(second["status"], "accepted", "the survey itself is fine: {second}");
        let status = daemon.status();
        assert!(!status.journal.ok, "{:?}", status.journal);
        assert_eq!(status.journal.write_errors, 1);
        assert!(status.journal.last_error.is_some());
        // The log goes through a pipe and the copying thread: wait for it rather than race.
        wait_for("the journal failure in the log", || {
            daemon.log_text().contains("journal write failed").then_some(())
        });
        // Still surveying and answering.
        let (_, third) = daemon.survey_wait("still full");
        assert_eq!(third["status"], "accepted");
        assert_eq!(daemon.status().journal.write_errors, 2);
        assert!(daemon.alive());
        let now = std::fs::read(&daemon.journal).unwrap();
        assert!(now.starts_with(&written), "nothing written is lost");
        assert!(now.len() <= written.len() + 10, "at most the torn 10 bytes were added");
        // (The first survey may have taken more than one attempt: all of them are kept.)
        let before: Vec<Value> = String::from_utf8(written)
            .unwrap()
            .lines()
            .map(|line| serde_json::from_str(line).unwrap())
            .collect();
        assert_eq!(before.last(), Some(&first));
        assert_eq!(daemon.journal_records(), before);
        daemon.signal(Signal::SIGTERM);
        assert_eq!(daemon.wait_exit(), Some(0));
        assert!(!daemon.socket.exists(), "no stale control socket");
        copier.join().unwrap();
    }
}

/// Output nobody can read (stdout or stderr on `/dev/full`, or a pipe whose reader has gone)
/// never kills the daemon and never panics a printing command.
mod unwritable_output {
    use super::*;
    use crate::common::daemon::{Daemon, FAST_SURVEY, Sim, daemon_config};
    use std::os::fd::OwnedFd;
    use std::process::Stdio;

    fn dev_full() -> Stdio {
        Stdio::from(std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap())
    }

    /// The write end of a pipe whose read end is already closed: every write gets EPIPE.
    fn closed_pipe() -> Stdio {
        let (read, write): (OwnedFd, OwnedFd) = nix::unistd::pipe().unwrap();
        drop(read);
        Stdio::from(write)
    }

    fn assert_no_panic(what: &str, output: &std::process::Output) {
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!stderr.contains("panicked"), "{what}: {stderr}");
        assert_ne!(output.status.code(), Some(101), "{what}: {stderr}");
        assert!(output.status.code().is_some(), "{what}: killed by a signal: {stderr}");
    }

    #[test]
    fn the_daemon_surveys_with_its_stderr_on_dev_full_or_a_closed_pipe() {
        for (name, stderr) in
            [("/dev/full", dev_full as fn() -> Stdio), ("closed pipe", closed_pipe)]
        {
            let dir = tempfile::tempdir().unwrap();
            let sim = Sim::start(dir.path(), "", 31);
            let config = dir.path().join("northfinder.toml");
            std::fs::write(&config, daemon_config(dir.path(), &sim.link, FAST_SURVEY)).unwrap();
            let status = Command::new(BIN)
                .args(["run", "--once", "--config"])
                .arg(&config)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(stderr())
                .status()
                .unwrap();
            assert_eq!(status.code(), Some(0), "stderr on {name}: {status:?}");
            let journal = std::fs::read_to_string(dir.path().join("journal.jsonl")).unwrap();
            assert!(journal.contains("\"accepted\""), "stderr on {name}: {journal}");
        }
    }

    #[test]
    fn printing_commands_report_an_unwritable_stdout_instead_of_panicking() {
        let dir = tempfile::tempdir().unwrap();
        let sim = Sim::start(dir.path(), "", 32);
        let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
        let socket = daemon.socket.to_str().unwrap().to_owned();
        let csv = dir.path().join("capture.csv");
        std::fs::write(&csv, "capture,index,gyro_rad_s,accel_x_m_s2,accel_y_m_s2\n1,0,0,0,9.8\n")
            .unwrap();
        let csv = csv.to_str().unwrap().to_owned();
        let solve = [
            "solve",
            "--input",
            &csv,
            "--latitude-deg",
            "45",
            "--gyro-sigma-rad-s",
            "1e-7",
            "--accel-sigma-m-s2",
            "1e-4",
        ];
        let commands: [&[&str]; 6] = [
            &solve,
            &["ctl", "--socket", &socket, "status"],
            &["ctl", "--socket", &socket, "last"],
            &[
                "plan",
                "--latitude-deg",
                "45",
                "--gyro-sigma-rad-s",
                "1e-7",
                "--accel-sigma-m-s2",
                "1e-4",
            ],
            &[
                "plan",
                "--json",
                "--latitude-deg",
                "45",
                "--gyro-sigma-rad-s",
                "1e-7",
                "--accel-sigma-m-s2",
                "1e-4",
            ],
            &["demo", "--dwell-s", "2"],
        ];
        for args in commands {
            // A full disk: a message on stderr naming stdout, and a non-zero exit.
            let output = Command::new(BIN).args(args).stdout(dev_full()).output().unwrap();
            assert_no_panic(&format!("{args:?} > /dev/full"), &output);
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert_eq!(output.status.code(), Some(74), "{args:?} > /dev/full: {stderr}");
            assert!(stderr.contains("standard output"), "{args:?} > /dev/full: {stderr}");
            // The reader gone: quietly, as `| head` expects.
            let output = Command::new(BIN).args(args).stdout(closed_pipe()).output().unwrap();
            assert_no_panic(&format!("{args:?} | (closed)"), &output);
            assert_eq!(output.status.code(), Some(141), "{args:?} | (closed)");
            // Both streams gone at once still ends by exit status, not a panic.
            let output = Command::new(BIN)
                .args(args)
                .stdout(dev_full())
                .stderr(dev_full())
                .status()
                .unwrap();
            assert_eq!(output.code(), Some(74), "{args:?} > /dev/full 2>&1");
        }
    }

    /// `ctl watch > /dev/full` says so and exits 74 at its first event, as every command does
    /// (it exited 0 without a word).
    #[test]
    fn watch_reports_an_unwritable_stdout() {
        let dir = tempfile::tempdir().unwrap();
        let sim = Sim::start(dir.path(), "", 33);
        let daemon = Daemon::start(dir.path(), &daemon_config(dir.path(), &sim.link, FAST_SURVEY));
        let socket = daemon.socket.to_str().unwrap().to_owned();
        let mut watch = Command::new(BIN)
            .args(["ctl", "--socket", &socket, "watch"])
            .stdout(dev_full())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(300));
        let survey = Command::new(BIN).args(["ctl", "--socket", &socket, "survey"]).output();
        assert!(survey.unwrap().status.success());
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        let status = loop {
            if let Some(status) = watch.try_wait().unwrap() {
                break status;
            }
            assert!(std::time::Instant::now() < deadline, "ctl watch > /dev/full never ended");
            std::thread::sleep(std::time::Duration::from_millis(50));
        };
        let mut stderr = String::new();
        std::io::Read::read_to_string(&mut watch.stderr.take().unwrap(), &mut stderr).unwrap();
        assert_eq!(status.code(), Some(74), "{stderr}");
        assert!(stderr.contains("standard output"), "{stderr}");
    }
}

/// The control socket appears at its path already with its configured mode, even under
/// umask 000: no moment when anyone could connect to a world-writable socket.
#[test]
fn the_control_socket_never_appears_with_a_mode_wider_than_configured() {
    use crate::common::daemon::{FAST_SURVEY, daemon_config};
    use std::os::unix::process::CommandExt;
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("northfinder.toml");
    // No sonde: the daemon binds its socket and keeps looking for the device.
    let text = daemon_config(dir.path(), &dir.path().join("no-sonde"), FAST_SURVEY);
    std::fs::write(
        &config,
        format!("{text}\n").replace("[control]\n", "[control]\nsocket_mode = \"0600\"\n"),
    )
    .unwrap();
    let socket = dir.path().join("control.sock");
    // Each start races a tight stat loop against the daemon's bind; the first mode seen
    // must be the final one. Before the fix the loop caught the 0777 window about once in 13
    // starts here (start 13 of the first run), so 200 starts miss a present window with
    // probability about (12/13)^200 = 1e-7.
    for start in 0..200 {
        let mut command = Command::new(BIN);
        command
            .args(["run", "--config"])
            .arg(&config)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        // SAFETY: umask is async-signal-safe.
        unsafe {
            command.pre_exec(|| {
                nix::sys::stat::umask(nix::sys::stat::Mode::empty());
                Ok(())
            });
        }
        let mut child = command.spawn().unwrap();
        let started = std::time::Instant::now();
        let first_mode = loop {
            if let Ok(metadata) = std::fs::symlink_metadata(&socket) {
                break metadata.permissions().mode() & 0o777;
            }
            assert!(started.elapsed() < Duration::from_secs(HANG_S), "no socket appeared");
        };
        let _ = nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(child.id() as i32),
            nix::sys::signal::Signal::SIGTERM,
        );
        child.wait().unwrap();
        assert_eq!(first_mode, 0o600, "start {start}: the socket appeared with {first_mode:o}");
        assert!(!socket.exists());
        let leftovers: Vec<_> =
            std::fs::read_dir(dir.path()).unwrap().flatten().map(|e| e.file_name()).collect();
        assert!(leftovers.iter().all(|n| !n.to_string_lossy().contains(".tmp")), "{leftovers:?}");
    }
}

/// Quick restarts on one journal never reuse a survey id, and a raw file already on disk is
/// never overwritten; raw files get the journal's mode (0640).
#[test]
fn survey_ids_are_unique_across_restarts_and_raw_files_are_never_overwritten() {
    use crate::common::daemon::{FAST_SURVEY, Sim, daemon_config};
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let sim = Sim::start(dir.path(), "", 41);
    let raw = dir.path().join("raw");
    let config = dir.path().join("northfinder.toml");
    let text = daemon_config(dir.path(), &sim.link, FAST_SURVEY);
    std::fs::write(
        &config,
        format!("{text}\n[raw]\nenabled = true\ndirectory = \"{}\"\n", raw.display()),
    )
    .unwrap();
    // Three `--once` runs, each well under a second: often within one UTC second.
    for _ in 0..3 {
        // The simulator re-publishes its link on a fresh pty after each client leaves.
        std::thread::sleep(Duration::from_millis(100));
        crate::common::wait_for("the simulator's link", || sim.link.exists().then_some(()));
        let status = Command::new(BIN)
            .args(["run", "--once", "--config"])
            .arg(&config)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .unwrap();
        // Accepted or not (a re-measure under load is not what this test is about).
        assert!(matches!(status.code(), Some(0 | 1)), "{status:?}");
    }
    let journal: Vec<Value> = std::fs::read_to_string(dir.path().join("journal.jsonl"))
        .unwrap()
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .collect();
    let mut keys: Vec<(String, u64)> = journal
        .iter()
        .map(|r| (r["survey_id"].as_str().unwrap().to_owned(), r["attempt"].as_u64().unwrap()))
        .collect();
    let count = keys.len();
    keys.sort();
    keys.dedup();
    assert_eq!(keys.len(), count, "a (survey_id, attempt) repeats: {keys:?}");
    assert!(count >= 3, "three runs, at least three records: {keys:?}");
    // Each record's capture file holds that record's own data (not a later run's).
    for record in &journal {
        let Some(capture) = record["raw_capture_path"].as_str().filter(|p| !p.is_empty()) else {
            continue; // an attempt without a complete capture
        };
        let text = std::fs::read_to_string(capture).unwrap();
        let gyro = record["positions"][0]["gyro_mean_rad_s"].as_f64().unwrap();
        assert!(text.contains(&format!("{gyro:?}")), "{capture} is not {record}");
        let mode = std::fs::metadata(capture).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640, "{capture}");
    }
}

/// `ctl` says what is at the socket path when it is not a socket, and names the valid range of
/// a `--timeout-s` it refuses.
#[test]
fn ctl_names_a_non_socket_path_and_an_out_of_range_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("file");
    std::fs::write(&file, "x").unwrap();
    for (path, expected) in [
        (file.as_path(), "a regular file"),
        (dir.path(), "a directory"),
        (Path::new("/dev/null"), "a character device"),
    ] {
        let output = crate::common::daemon::ctl(path, &["status"]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(3), "{stderr}");
        assert!(stderr.contains(expected) && !stderr.contains("stale"), "{path:?}: {stderr}");
    }
    for value in ["1e10", "1e-300", "0", "nan"] {
        let output = crate::common::daemon::ctl(&file, &["--timeout-s", value, "status"]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{value}: {stderr}");
        assert!(stderr.contains("between 0.001 and 1000000000"), "{value}: {stderr}");
    }
}

/// A journal path that is not a regular file (a FIFO, which blocks an open for ever; a device
/// like /dev/full, whose read never ends; a directory) is refused with a clear error and exit
/// 2: at the daemon's start, and by the offline readers `journal` and `hole --journal` (which
/// before ran until killed: the FIFO blocked, /dev/full spun at 100 % CPU).
#[test]
fn a_journal_that_is_not_a_regular_file_is_refused_by_the_daemon_and_the_readers() {
    use crate::common::daemon::{FAST_SURVEY, daemon_config};
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo");
    nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::from_bits_truncate(0o600)).unwrap();
    let config = dir.path().join("northfinder.toml");
    std::fs::write(&config, daemon_config(dir.path(), &dir.path().join("no-sonde"), FAST_SURVEY))
        .unwrap();
    let config = config.to_str().unwrap();
    let commands: [&[&str]; 3] = [
        &["run", "--once", "--config", config, "--journal"],
        &["journal", "--journal"],
        &["hole", "--hole", "H", "--journal"],
    ];
    for (journal, kind) in [
        (fifo.as_path(), "a FIFO"),
        (Path::new("/dev/full"), "a character device"),
        (dir.path(), "a directory"),
    ] {
        for args in commands {
            let child = Command::new(BIN)
                .args(args)
                .arg(journal)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            let output =
                crate::common::output_within(child, &format!("{args:?} {journal:?}: did not exit"));
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert_eq!(output.status.code(), Some(2), "{args:?} {journal:?}: {stderr}");
            assert!(
                stderr.contains(kind) && stderr.contains("not a regular file"),
                "{args:?} {journal:?}: {stderr}"
            );
        }
    }
}

/// A journal that stalls the daemon's start (another process's lease holds its `open` for
/// `lease-break-time`, as a hung network filesystem would) does not keep SIGTERM from stopping
/// the daemon (fault 4).
mod journal_start {
    use super::*;
    use crate::common::daemon::{FAST_SURVEY, daemon_config};
    use crate::common::wait_for;
    use northfinder::journal::{Record, Status};
    use std::os::fd::AsRawFd;
    use std::process::Stdio;

    fn record(survey_id: &str) -> Record {
        let mut record = Record::for_test(survey_id, Status::Failed);
        record.label = Some("the newest".into());
        record
    }

    #[test]
    fn sigterm_stops_a_daemon_whose_journal_open_is_stalled() {
        let lease_break_s: u64 = std::fs::read_to_string("/proc/sys/fs/lease-break-time")
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert!(
            lease_break_s > 2 * crate::common::HANG_S,
            "the stall must outlast the test's bound: lease-break-time is {lease_break_s} s"
        );
        let dir = tempfile::tempdir().unwrap();
        let config_path = dir.path().join("northfinder.toml");
        std::fs::write(
            &config_path,
            daemon_config(dir.path(), &dir.path().join("no-sonde"), FAST_SURVEY),
        )
        .unwrap();
        let journal = dir.path().join("journal.jsonl");
        let content = format!("{}\n", record("20261214T011530Z-0007").to_line().unwrap());
        std::fs::write(&journal, &content).unwrap();
        // A read lease: another process's open for writing waits until we let go (or for
        // lease-break-time). The break notice (SIGIO) is ignored: the test only holds on.
        // SAFETY: installs SIG_IGN, no handler code runs.
        unsafe {
            nix::sys::signal::signal(
                nix::sys::signal::Signal::SIGIO,
                nix::sys::signal::SigHandler::SigIgn,
            )
        }
        .unwrap();
        let leased = std::fs::File::open(&journal).unwrap();
        // SAFETY: fcntl on a descriptor we own, integer arguments only.
        let set = unsafe {
            nix::libc::fcntl(leased.as_raw_fd(), nix::libc::F_SETLEASE, nix::libc::F_RDLCK)
        };
        assert_eq!(set, 0, "F_SETLEASE: {}", std::io::Error::last_os_error());
        let child = Command::new(BIN)
            .args(["run", "--config"])
            .arg(&config_path)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // The lease is being broken (F_GETLEASE says what we must downgrade to): the daemon
        // is inside its open of the journal.
        wait_for("the daemon to block opening the journal", || {
            // SAFETY: as above.
            let lease = unsafe { nix::libc::fcntl(leased.as_raw_fd(), nix::libc::F_GETLEASE) };
            (lease == nix::libc::F_UNLCK).then_some(())
        });
        nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(child.id() as i32),
            nix::sys::signal::Signal::SIGTERM,
        )
        .unwrap();
        let output = crate::common::output_within(
            child,
            "SIGTERM did not stop a daemon whose journal open is stalled",
        );
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(0), "{stderr}");
        assert!(stderr.contains("stopped while opening the journal"), "{stderr}");
        drop(leased);
        assert_eq!(std::fs::read_to_string(&journal).unwrap(), content, "journal untouched");
    }
}
