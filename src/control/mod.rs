//! The control socket: JSON-lines requests and replies over a Unix stream socket, its server
//! (which hands each request to the daemon loop) and the `northfinder ctl` client.

pub mod client;
pub mod protocol;
pub mod server;

pub use protocol::{
    Counters, DaemonState, JournalHealth, Reply, ReplyBody, Request, RequestError, ResultSummary,
    StatusReport, SurveyRequest, parse_request,
};
pub use server::{
    ControlSocket, DEFAULT_SOCKET_MODE, DEFAULT_SOCKET_PATH, Envelope, ServerError, ServerSettings,
    serve,
};
