//! What the app needs from the outside world, as a trait, so views run natively in tests.
//!
//! The browser implementation (web socket + fetch) lives in `web.rs`; tests use
//! [`FakeTransport`], which records every request.

use std::cell::RefCell;
use std::rc::Rc;

use gaitcast_wire::{ClientMsg, ServerMsg};

use crate::api::ApiCall;

/// An event delivered to the app by the transport.
#[derive(Debug, Clone, PartialEq)]
pub enum Incoming {
    /// The websocket opened.
    Connected,
    /// The websocket closed or failed; the transport reconnects by itself.
    Disconnected { reason: String },
    /// A message from `/ws`.
    Server(ServerMsg),
    /// A websocket text that did not parse as a [`ServerMsg`] (shown as an error).
    BadMessage { error: String },
    /// The answer to an API request.
    Api {
        call: ApiCall,
        result: Result<ApiReply, String>,
    },
}

/// An HTTP answer: status and body text.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiReply {
    pub status: u16,
    pub body: String,
}

impl ApiReply {
    pub fn is_success(&self) -> bool {
        (200..300).contains(&self.status)
    }
}

/// The app's link to the server.
pub trait Transport {
    /// Sends a websocket message (dropped silently while disconnected: the app re-subscribes
    /// on every [`Incoming::Connected`]).
    fn send(&mut self, msg: ClientMsg);
    /// Starts an HTTP request; its answer arrives later as [`Incoming::Api`].
    fn request(&mut self, call: ApiCall);
    /// Starts a browser download of `path` (a plain link to a server URL).
    fn download(&mut self, path: String);
    /// Offers `bytes` to the user as a file download named `name` (e.g. a PNG export).
    fn save_file(&mut self, name: String, mime: &str, bytes: Vec<u8>);
    /// Everything that arrived since the last poll.
    fn poll(&mut self) -> Vec<Incoming>;
}

/// What a [`FakeTransport`] saw, shared with the test that owns it.
#[derive(Debug, Default)]
pub struct FakeLog {
    pub sent: Vec<ClientMsg>,
    pub requests: Vec<ApiCall>,
    pub downloads: Vec<String>,
    /// Files offered for download: (name, mime type, bytes).
    pub saved: Vec<(String, String, Vec<u8>)>,
    pub inbox: Vec<Incoming>,
}

/// In-memory transport for native tests: requests are recorded, incoming events are queued
/// by the test through the shared [`FakeLog`].
#[derive(Debug, Clone, Default)]
pub struct FakeTransport {
    pub log: Rc<RefCell<FakeLog>>,
}

impl FakeTransport {
    pub fn new() -> Self {
        Self::default()
    }

    /// Queues an event for the app's next poll.
    pub fn push(&self, event: Incoming) {
        self.log.borrow_mut().inbox.push(event);
    }

    pub fn push_server(&self, msg: ServerMsg) {
        self.push(Incoming::Server(msg));
    }

    pub fn requests(&self) -> Vec<ApiCall> {
        self.log.borrow().requests.clone()
    }
}

impl Transport for FakeTransport {
    fn send(&mut self, msg: ClientMsg) {
        self.log.borrow_mut().sent.push(msg);
    }

    fn request(&mut self, call: ApiCall) {
        self.log.borrow_mut().requests.push(call);
    }

    fn download(&mut self, path: String) {
        self.log.borrow_mut().downloads.push(path);
    }

    fn save_file(&mut self, name: String, mime: &str, bytes: Vec<u8>) {
        self.log
            .borrow_mut()
            .saved
            .push((name, mime.to_string(), bytes));
    }

    fn poll(&mut self) -> Vec<Incoming> {
        std::mem::take(&mut self.log.borrow_mut().inbox)
    }
}
