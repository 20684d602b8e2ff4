//! The winch of a rehearsal: the move socket of `northfinder simulate --trajectory FILE`, where
//! `northfinder simulate --move-to-depth-m D` asks the running simulator to lower (or raise) the
//! sonde to a depth of its trajectory. One JSON line in (`{"depth_m":60.0}`), the sonde's new
//! attitude taken before its next command, one JSON line out (`{"ok":true,"depth_m":60.0,
//! "inclination_deg":15.0,"azimuth_deg":345.0,"tool_axis":"up-hole","move":2}` or
//! `{"ok":false,"error":"..."}`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};

use super::pty::PoseHandle;
use super::trajectory::{Trajectory, attitude_for};

/// Longest request line read, bytes.
const MAX_LINE_BYTES: u64 = 256;

/// The move socket beside a simulator's link when none is named: `<link>.move`.
pub(crate) fn default_socket(link: &Path) -> PathBuf {
    let mut name = link.as_os_str().to_owned();
    name.push(".move");
    PathBuf::from(name)
}

/// A request: the depth to move to.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MoveRequest {
    depth_m: f64,
}

/// The answer to a move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct MoveReply {
    /// Whether the sonde was moved.
    pub ok: bool,
    /// Why not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The depth, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_m: Option<f64>,
    /// The hole inclination there, degrees (the truth the surveys will measure).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inclination_deg: Option<f64>,
    /// The hole azimuth there, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub azimuth_deg: Option<f64>,
    /// The mounting.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_axis: Option<crate::hole::ToolAxis>,
    /// Which move this was, from 1 (each draws its own noise stream).
    #[serde(rename = "move", default, skip_serializing_if = "Option::is_none")]
    pub move_number: Option<u64>,
}

impl MoveReply {
    fn refused(error: String) -> Self {
        Self {
            ok: false,
            error: Some(error),
            depth_m: None,
            inclination_deg: None,
            azimuth_deg: None,
            tool_axis: None,
            move_number: None,
        }
    }
}

/// The answer to one request line: the sonde moved, or why not.
fn answer(line: &str, trajectory: &Trajectory, pose: &PoseHandle) -> MoveReply {
    let request: MoveRequest = match serde_json::from_str(line) {
        Ok(request) => request,
        Err(e) => {
            return MoveReply::refused(format!("not a move request ({{\"depth_m\":D}}): {e}"));
        }
    };
    match trajectory.at(request.depth_m) {
        Ok(station) => {
            let attitude =
                attitude_for(station.inclination_deg, station.azimuth_deg, trajectory.tool_axis);
            let number = pose.set(attitude);
            tracing::info!(
                depth_m = station.depth_m,
                inclination_deg = station.inclination_deg,
                azimuth_deg = station.azimuth_deg,
                r#move = number,
                "sonde moved along the trajectory"
            );
            MoveReply {
                ok: true,
                error: None,
                depth_m: Some(station.depth_m),
                inclination_deg: Some(station.inclination_deg),
                azimuth_deg: Some(station.azimuth_deg),
                tool_axis: Some(trajectory.tool_axis),
                move_number: Some(number),
            }
        }
        Err(e) => MoveReply::refused(e.to_string()),
    }
}

/// Listens at `path` (a stale socket there is replaced; anything else is refused) and serves
/// moves until the task is dropped; the socket file is removed by the returned guard.
pub(crate) fn serve(
    path: &Path,
    trajectory: Trajectory,
    pose: PoseHandle,
) -> std::io::Result<(tokio::task::JoinHandle<()>, SocketFile)> {
    use std::os::unix::fs::FileTypeExt;
    if let Ok(meta) = std::fs::symlink_metadata(path) {
        if !meta.file_type().is_socket() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                format!("{} exists and is not a socket; refusing to replace it", path.display()),
            ));
        }
        std::fs::remove_file(path)?;
    }
    let listener = tokio::net::UnixListener::bind(path)?;
    let guard = SocketFile(path.to_owned());
    let trajectory = Arc::new(trajectory);
    let task = tokio::spawn(async move {
        loop {
            let Ok((stream, _)) = listener.accept().await else { continue };
            let (trajectory, pose) = (trajectory.clone(), pose.clone());
            tokio::spawn(async move {
                let (read, mut write) = stream.into_split();
                let mut reader =
                    BufReader::new(tokio::io::AsyncReadExt::take(read, MAX_LINE_BYTES));
                let mut line = String::new();
                let reply = match reader.read_line(&mut line).await {
                    Ok(_) => answer(line.trim(), &trajectory, &pose),
                    Err(e) => MoveReply::refused(format!("cannot read the request: {e}")),
                };
                let mut text = serde_json::to_string(&reply).unwrap_or_default();
                text.push('\n');
                let _ = write.write_all(text.as_bytes()).await;
            });
        }
    });
    Ok((task, guard))
}

/// The move socket's file, removed on drop.
#[derive(Debug)]
pub(crate) struct SocketFile(PathBuf);

impl Drop for SocketFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Asks the simulator listening at `socket` to move the sonde to `depth_m` (blocking, with
/// a 10 s bound); its reply.
pub(crate) fn request_move(socket: &Path, depth_m: f64) -> std::io::Result<MoveReply> {
    use std::io::{BufRead, Write};
    let mut stream = std::os::unix::net::UnixStream::connect(socket)?;
    stream.set_read_timeout(Some(std::time::Duration::from_secs(10)))?;
    let mut line =
        serde_json::to_string(&MoveRequest { depth_m }).map_err(std::io::Error::other)?;
    line.push('\n');
    stream.write_all(line.as_bytes())?;
    let mut reply = String::new();
    std::io::BufReader::new(stream).read_line(&mut reply)?;
    serde_json::from_str(&reply).map_err(|e| {
        std::io::Error::new(std::io::ErrorKind::InvalidData, format!("bad reply {reply:?}: {e}"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_move_sets_the_pose_of_the_depth_and_a_bad_one_changes_nothing() {
        let trajectory = Trajectory::parse(
            "[[station]]\ndepth_m = 30\ninclination_deg = 10\nazimuth_deg = 40\n",
            "t.toml",
        )
        .unwrap();
        let pose = PoseHandle::default();
        let reply = answer(r#"{"depth_m":30}"#, &trajectory, &pose);
        assert!(reply.ok && reply.move_number == Some(1), "{reply:?}");
        assert_eq!(reply.azimuth_deg, Some(40.0));
        let reply = answer(r#"{"depth_m":31}"#, &trajectory, &pose);
        assert!(!reply.ok && reply.error.as_deref().unwrap().contains("outside"), "{reply:?}");
        let reply = answer("lower it", &trajectory, &pose);
        assert!(!reply.ok && reply.error.as_deref().unwrap().contains("depth_m"), "{reply:?}");
        assert_eq!(default_socket(Path::new("/tmp/sonde")), PathBuf::from("/tmp/sonde.move"));
    }
}
