//! The control socket: JSON-lines requests and replies over a Unix stream socket, its server
//! (which hands each request to the daemon loop) and the `northfinder ctl` client.
//!
//! Files: [`request`] (request types and their parser), [`reply`] (reply and status types),
//! [`events`] (progress events for `watch` and their hub), [`server`], [`client`].

pub mod client;
pub mod events;
pub mod reply;
pub mod request;
pub mod server;

pub use events::{Event, EventHub};
pub use reply::{
    ConfigRefusal, Counters, DaemonState, JournalHealth, LinkStatus, Reply, ReplyBody,
    ResultSummary, StatusReport,
};
pub use request::{
    HoleFileText, Request, RequestError, RunStartRequest, StaticRequest, SurveyRequest,
    parse_request,
};
pub use server::{
    ControlSocket, DEFAULT_SOCKET_MODE, DEFAULT_SOCKET_PATH, Envelope, ServerError, ServerSettings,
    serve,
};
