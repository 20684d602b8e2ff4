//! The control socket: JSON-lines requests and replies over a Unix stream socket, its server
//! (which hands each request to the daemon loop) and the `northfinder ctl` client.
//!
//! Files: [`request`] (request types and their parser), [`reply`] (reply and status types),
//! [`events`] (progress events for `watch` and their hub), [`server`], [`client`].

pub mod client;
pub mod events;
pub(crate) mod reply;
pub(crate) mod request;
pub(crate) mod server;

pub(crate) use events::{Event, EventHub};
pub(crate) use reply::ConfigRefusal;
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
pub(crate) use request::StaticRequest;
pub use request::{Request, SurveyRequest};
pub use request::{RequestError, parse_request};
pub(crate) use server::ServerError;
pub use server::{ControlSocket, Envelope, ServerSettings, serve};
