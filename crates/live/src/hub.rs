//! A Foxglove WebSocket protocol v1 server (subprotocol [`SUBPROTOCOL`]) that publishes
//! JSON messages on a fixed set of channels, synchronous and without an async runtime.
//!
//! A listener thread accepts connections (at most [`HubConfig::max_clients`] at a time; the
//! others are closed at once and counted); each client has its own thread, which does the
//! handshake, sends `serverInfo` and one `advertise` of every channel, reads the client's
//! `subscribe` and `unsubscribe` and writes the message data frames waiting in the
//! client's bounded queue. [`Hub::publish`] never blocks: it puts a frame in the queue of
//! every client subscribed to the channel, and a frame that finds a queue full is dropped
//! and counted. A client that stops reading fills its socket, then its queue, and is cut
//! off once a write has waited [`HubConfig::write_timeout`]; the publisher never notices.
//!
//! A malformed or unsupported client message is answered with a `status` message and
//! otherwise ignored.

use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::http::{HeaderValue, StatusCode};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// The WebSocket subprotocol of the Foxglove WebSocket protocol, version 1.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The opcode of a binary message data frame (server to client).
pub const MESSAGE_DATA: u8 = 0x01;

/// At most this many subscriptions per client (a client asking for more gets a status).
const MAX_SUBSCRIPTIONS: usize = 256;

/// The largest message a client may send (bytes).
const MAX_CLIENT_MESSAGE: usize = 1 << 16;

/// How long a client thread waits for the client's next message before it writes what
/// its queue holds: the stream's latency at worst.
const POLL: Duration = Duration::from_millis(5);

/// How often the listener looks for a new connection or the hub's end.
const ACCEPT_POLL: Duration = Duration::from_millis(20);

/// One channel as advertised: JSON messages with a JSON schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSpec {
    /// The topic, e.g. `/helictl/state`.
    pub topic: String,
    /// The schema's name, e.g. `helictl.State`.
    pub schema_name: String,
    /// The JSON schema, as text.
    pub schema: String,
}

/// Limits of a [`Hub`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HubConfig {
    /// Clients connected at once; a connection beyond them is closed at once (counted in
    /// [`HubStats::clients_refused`]).
    pub max_clients: usize,
    /// Frames waiting per client; a frame that finds the queue full is dropped (counted in
    /// [`HubStats::messages_dropped`]).
    pub queue: usize,
    /// A write to a client that waits longer than this cuts the client off.
    pub write_timeout: Duration,
    /// A client that has not finished its handshake within this is cut off.
    pub handshake_timeout: Duration,
}

impl Default for HubConfig {
    fn default() -> Self {
        HubConfig {
            max_clients: 8,
            queue: 4096,
            write_timeout: Duration::from_millis(500),
            handshake_timeout: Duration::from_secs(2),
        }
    }
}

/// What a hub did, counted since it started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct HubStats {
    /// Clients that completed the handshake.
    pub clients_connected: u64,
    /// Connections closed at once because [`HubConfig::max_clients`] were connected.
    pub clients_refused: u64,
    /// Message data frames written to clients.
    pub messages_sent: u64,
    /// Message data frames dropped because a client's queue was full (a slow client), or
    /// left in the queue of a client that went away.
    pub messages_dropped: u64,
}

/// A client's subscriptions and the sending end of its queue.
struct Client {
    /// `(subscription id, channel id)`.
    subs: Mutex<Vec<(u32, u32)>>,
    tx: SyncSender<Vec<u8>>,
}

/// What the hub's threads share.
struct Shared {
    stop: AtomicBool,
    active: AtomicUsize,
    connected: AtomicU64,
    refused: AtomicU64,
    sent: AtomicU64,
    dropped: AtomicU64,
    clients: Mutex<Vec<Arc<Client>>>,
    /// The `serverInfo` and `advertise` texts every client gets first.
    hello: [String; 2],
    channels: u32,
    cfg: HubConfig,
}

/// A lock that a panicking holder cannot poison for the others (the data is plain).
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A running server (see the module docs). Dropping it stops it.
pub struct Hub {
    shared: Arc<Shared>,
    addr: SocketAddr,
    listener: Option<JoinHandle<()>>,
}

impl Hub {
    /// Binds `addr` and starts serving `channels` (advertised with ids 1, 2, … in this
    /// order). `name` is the `serverInfo` name, `metadata` its metadata.
    pub fn bind(
        addr: SocketAddr,
        name: &str,
        metadata: &[(String, String)],
        channels: &[ChannelSpec],
        cfg: HubConfig,
    ) -> std::io::Result<Hub> {
        let listener = TcpListener::bind(addr)?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            active: AtomicUsize::new(0),
            connected: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            sent: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            clients: Mutex::new(Vec::new()),
            hello: [server_info(name, metadata), advertise(channels)],
            channels: u32::try_from(channels.len()).unwrap_or(u32::MAX),
            cfg,
        });
        let s = shared.clone();
        let listener = std::thread::Builder::new()
            .name("live-listener".into())
            .spawn(move || listen(listener, &s))?;
        Ok(Hub {
            shared,
            addr,
            listener: Some(listener),
        })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Whether any client is subscribed to anything (nothing to encode otherwise).
    pub fn has_subscribers(&self) -> bool {
        lock(&self.shared.clients)
            .iter()
            .any(|c| !lock(&c.subs).is_empty())
    }

    /// Queues the message `payload` of channel `channel` (its advertised id), time-stamped
    /// `time_ns`, for every client subscribed to it; never blocks (a full queue drops it).
    pub fn publish(&self, channel: u32, time_ns: u64, payload: &[u8]) {
        for c in lock(&self.shared.clients).iter() {
            for &(sub, _) in lock(&c.subs).iter().filter(|(_, ch)| *ch == channel) {
                let mut frame = Vec::with_capacity(13 + payload.len());
                frame.push(MESSAGE_DATA);
                frame.extend_from_slice(&sub.to_le_bytes());
                frame.extend_from_slice(&time_ns.to_le_bytes());
                frame.extend_from_slice(payload);
                if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) =
                    c.tx.try_send(frame)
                {
                    self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> HubStats {
        let s = &self.shared;
        HubStats {
            clients_connected: s.connected.load(Ordering::Relaxed),
            clients_refused: s.refused.load(Ordering::Relaxed),
            messages_sent: s.sent.load(Ordering::Relaxed),
            messages_dropped: s.dropped.load(Ordering::Relaxed),
        }
    }

    /// Closes every connection and stops the threads (within a write timeout); returns
    /// the final counters.
    pub fn shutdown(mut self) -> HubStats {
        self.stop();
        self.stats()
    }

    fn stop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.listener.take() {
            let _ = h.join();
        }
    }
}

impl Drop for Hub {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The `serverInfo` message: no optional capability (the clients only subscribe).
fn server_info(name: &str, metadata: &[(String, String)]) -> String {
    let metadata: serde_json::Map<String, serde_json::Value> = metadata
        .iter()
        .map(|(k, v)| (k.clone(), serde_json::Value::String(v.clone())))
        .collect();
    let session = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    serde_json::json!({
        "op": "serverInfo",
        "name": name,
        // no optional capability; `supportedEncodings` is only for client publishing and
        // services, which this server does not offer
        "capabilities": [],
        "metadata": metadata,
        "sessionId": session.to_string(),
    })
    .to_string()
}

/// The `advertise` message of every channel, ids from 1.
fn advertise(channels: &[ChannelSpec]) -> String {
    let list: Vec<serde_json::Value> = channels
        .iter()
        .enumerate()
        .map(|(i, c)| {
            serde_json::json!({
                "id": i + 1,
                "topic": c.topic,
                "encoding": "json",
                "schemaName": c.schema_name,
                "schema": c.schema,
                "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    serde_json::json!({"op": "advertise", "channels": list}).to_string()
}

/// The listener thread: accepts until the hub stops, then waits for every client thread.
fn listen(listener: TcpListener, shared: &Arc<Shared>) {
    let mut threads: Vec<JoinHandle<()>> = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        threads.retain(|h| !h.is_finished());
        let stream = match listener.accept() {
            Ok((stream, _)) => stream,
            // nothing waiting (WouldBlock), or a connection that failed before it was taken
            Err(_) => {
                std::thread::sleep(ACCEPT_POLL);
                continue;
            }
        };
        if shared.active.load(Ordering::Relaxed) >= shared.cfg.max_clients {
            shared.refused.fetch_add(1, Ordering::Relaxed);
            drop(stream);
            continue;
        }
        shared.active.fetch_add(1, Ordering::Relaxed);
        let s = shared.clone();
        let spawned = std::thread::Builder::new()
            .name("live-client".into())
            .spawn(move || {
                serve_client(stream, &s);
                s.active.fetch_sub(1, Ordering::Relaxed);
            });
        match spawned {
            Ok(h) => threads.push(h),
            Err(_) => {
                shared.active.fetch_sub(1, Ordering::Relaxed);
            }
        }
    }
    for h in threads {
        let _ = h.join();
    }
}

/// Accepts the handshake only from a client that offers [`SUBPROTOCOL`], and selects it.
#[allow(clippy::result_large_err)] // tungstenite's callback signature
fn select_subprotocol(req: &Request, mut resp: Response) -> Result<Response, ErrorResponse> {
    let offered = req
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if !offered {
        let mut e = ErrorResponse::new(Some(format!(
            "this server speaks the Foxglove WebSocket protocol: offer the subprotocol {SUBPROTOCOL}"
        )));
        *e.status_mut() = StatusCode::BAD_REQUEST;
        return Err(e);
    }
    resp.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        HeaderValue::from_static(SUBPROTOCOL),
    );
    Ok(resp)
}

/// One client's thread: handshake, hello, then its messages and its queue until it goes
/// away, a write waits too long, or the hub stops.
fn serve_client(stream: TcpStream, shared: &Arc<Shared>) {
    let cfg = shared.cfg;
    let setup = stream
        .set_nonblocking(false)
        .and_then(|_| stream.set_read_timeout(Some(cfg.handshake_timeout)))
        .and_then(|_| stream.set_write_timeout(Some(cfg.write_timeout)))
        .and_then(|_| stream.set_nodelay(true));
    if setup.is_err() {
        return;
    }
    // a client's messages are small JSON objects: a larger one is refused, not buffered
    let limits = WebSocketConfig::default()
        .max_message_size(Some(MAX_CLIENT_MESSAGE))
        .max_frame_size(Some(MAX_CLIENT_MESSAGE));
    let Ok(mut ws) = tungstenite::accept_hdr_with_config(stream, select_subprotocol, Some(limits))
    else {
        return;
    };
    if ws.get_ref().set_read_timeout(Some(POLL)).is_err() {
        return;
    }
    for text in &shared.hello {
        if ws.send(Message::text(text.clone())).is_err() {
            return;
        }
    }
    shared.connected.fetch_add(1, Ordering::Relaxed);
    let (tx, rx) = sync_channel(cfg.queue.max(1));
    let client = Arc::new(Client {
        subs: Mutex::new(Vec::new()),
        tx,
    });
    lock(&shared.clients).push(client.clone());
    client_loop(&mut ws, &client, &rx, shared);
    lock(&shared.clients).retain(|c| !Arc::ptr_eq(c, &client));
    // frames still queued never reach the client
    let left = rx.try_iter().count() as u64;
    shared.dropped.fetch_add(left, Ordering::Relaxed);
}

/// Reads the client's messages (waiting at most [`POLL`]) and writes its queue, until
/// the connection ends or the hub stops.
fn client_loop(
    ws: &mut WebSocket<TcpStream>,
    client: &Client,
    rx: &Receiver<Vec<u8>>,
    shared: &Shared,
) {
    loop {
        if shared.stop.load(Ordering::Relaxed) {
            // what was published before the end still goes out, then the close
            if write_queued(ws, rx, shared) {
                let _ = ws.close(None);
                let _ = ws.flush();
            }
            return;
        }
        match ws.read() {
            Ok(Message::Text(t)) => {
                if let Some(reply) = on_text(client, t.as_str(), shared.channels)
                    && ws.send(Message::text(reply)).is_err()
                {
                    return;
                }
            }
            Ok(Message::Binary(_)) => {
                let reply = status(1, "this server takes no client messages (no clientPublish)");
                if ws.send(Message::text(reply)).is_err() {
                    return;
                }
            }
            Ok(Message::Close(_)) => {
                // the close handshake: tungstenite answers on the next write or flush
                let _ = ws.flush();
                return;
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => return,
        }
        if !write_queued(ws, rx, shared) {
            return;
        }
    }
}

/// Writes the frames waiting in the queue; false when the connection failed.
fn write_queued(ws: &mut WebSocket<TcpStream>, rx: &Receiver<Vec<u8>>, shared: &Shared) -> bool {
    let mut n = 0;
    for frame in rx.try_iter() {
        if ws.write(Message::binary(frame)).is_err() {
            shared.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        n += 1;
    }
    if n > 0 {
        if ws.flush().is_err() {
            return false;
        }
        shared.sent.fetch_add(n, Ordering::Relaxed);
    }
    true
}

/// A `status` message: level 0 info, 1 warning, 2 error.
fn status(level: u8, message: &str) -> String {
    serde_json::json!({"op": "status", "level": level, "message": message}).to_string()
}

/// A subscription as the client asks for it.
#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct Subscription {
    id: u32,
    channel_id: u32,
}

/// The client messages this server acts on.
#[derive(Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
enum ClientOp {
    Subscribe {
        subscriptions: Vec<Subscription>,
    },
    Unsubscribe {
        #[serde(rename = "subscriptionIds")]
        subscription_ids: Vec<u32>,
    },
}

/// Acts on a client's text message; returns the `status` to answer with, if any.
fn on_text(client: &Client, text: &str, channels: u32) -> Option<String> {
    let op: ClientOp = match serde_json::from_str(text) {
        Ok(op) => op,
        Err(e) => {
            return Some(status(
                2,
                &format!("not a message this server takes (subscribe, unsubscribe): {e}"),
            ));
        }
    };
    let mut subs = lock(&client.subs);
    let mut problems = Vec::new();
    match op {
        ClientOp::Subscribe { subscriptions } => {
            for s in subscriptions {
                if s.channel_id == 0 || s.channel_id > channels {
                    problems.push(format!("channel {}: no such channel", s.channel_id));
                } else if subs.iter().any(|(id, _)| *id == s.id) {
                    problems.push(format!("subscription {}: the id is in use", s.id));
                } else if subs.iter().any(|(_, ch)| *ch == s.channel_id) {
                    problems.push(format!(
                        "channel {}: already subscribed (one subscription per channel)",
                        s.channel_id
                    ));
                } else if subs.len() >= MAX_SUBSCRIPTIONS {
                    problems.push(format!(
                        "subscription {}: at most {MAX_SUBSCRIPTIONS} subscriptions",
                        s.id
                    ));
                } else {
                    subs.push((s.id, s.channel_id));
                }
            }
        }
        ClientOp::Unsubscribe { subscription_ids } => {
            subs.retain(|(id, _)| !subscription_ids.contains(id));
        }
    }
    (!problems.is_empty()).then(|| status(1, &problems.join("; ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn client() -> Client {
        Client {
            subs: Mutex::new(Vec::new()),
            tx: sync_channel(1).0,
        }
    }

    #[test]
    fn subscriptions_are_checked_and_a_malformed_message_gets_a_status() {
        let c = client();
        let sub =
            r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":2},{"id":1,"channelId":9}]}"#;
        let reply = on_text(&c, sub, 6).expect("a status for channel 9");
        assert!(reply.contains("channel 9: no such channel"), "{reply}");
        assert_eq!(*lock(&c.subs), vec![(0, 2)]);
        let again = r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3}]}"#;
        assert!(on_text(&c, again, 6).unwrap().contains("in use"));
        for bad in [
            "",
            "{",
            "[]",
            r#"{"op":"nope"}"#,
            r#"{"op":"subscribe"}"#,
            "\u{0}",
        ] {
            let reply = on_text(&c, bad, 6).expect("a status");
            assert!(reply.contains(r#""level":2"#), "{bad}: {reply}");
        }
        let unsub = r#"{"op":"unsubscribe","subscriptionIds":[0,7]}"#;
        assert_eq!(on_text(&c, unsub, 6), None);
        assert!(lock(&c.subs).is_empty());
    }

    proptest::proptest! {
        #[test]
        fn no_text_makes_the_handler_panic(text in ".{0,200}") {
            let c = client();
            let _ = on_text(&c, &text, 6);
        }
    }
}
