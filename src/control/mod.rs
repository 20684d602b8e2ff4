//! The control socket: JSON-lines requests and replies, server and client. STUB.
