//! The control socket: JSON-lines requests and replies over a Unix stream socket, its server
//! (which hands each request to the daemon loop) and the `northfinder ctl` client.

pub mod protocol;

pub use protocol::{
    Counters, DaemonState, JournalHealth, Reply, ReplyBody, Request, RequestError, ResultSummary,
    StatusReport, SurveyRequest, parse_request,
};
