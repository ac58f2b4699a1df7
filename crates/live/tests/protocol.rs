//! The Foxglove WebSocket protocol v1 as tungstenite's client sees it: handshake and
//! subprotocol, serverInfo and advertise, subscribe and message data frames that decode to
//! the rows' values, unsubscribe, clients that vanish, never read or are one too many.
//! Loopback only, every wait bounded.

use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use helictl_live::{FlightStream, Hub, HubConfig, SUBPROTOCOL, flight_channels};
use helictl_rig::runtime::{FlightRow, RowSink};
use helictl_tracefile::mcapio::{CHANNELS, FLIGHT_CHANNELS};
use serde_json::Value;
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

type Ws = WebSocket<TcpStream>;

fn loopback() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

fn connect_with(addr: SocketAddr, protocol: Option<&str>) -> tungstenite::Result<Ws> {
    let mut req = format!("ws://{addr}").into_client_request()?;
    if let Some(p) = protocol {
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", p.parse().unwrap());
    }
    let stream = TcpStream::connect_timeout(&addr, Duration::from_secs(2))?;
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    let (ws, resp) = tungstenite::client(req, stream).map_err(|e| match e {
        tungstenite::HandshakeError::Failure(e) => e,
        tungstenite::HandshakeError::Interrupted(_) => {
            tungstenite::Error::Io(std::io::ErrorKind::WouldBlock.into())
        }
    })?;
    assert_eq!(
        resp.headers()
            .get("Sec-WebSocket-Protocol")
            .map(|v| v.to_str().unwrap()),
        Some(SUBPROTOCOL)
    );
    Ok(ws)
}

fn connect(addr: SocketAddr) -> Ws {
    connect_with(addr, Some(SUBPROTOCOL)).expect("the handshake")
}

fn text(ws: &mut Ws) -> Value {
    loop {
        match ws.read().expect("a message") {
            Message::Text(t) => return serde_json::from_str(t.as_str()).unwrap(),
            Message::Ping(_) | Message::Pong(_) => {}
            m => panic!("expected a text message, got {m:?}"),
        }
    }
}

/// serverInfo and advertise, read; the advertised channels returned.
fn hello(ws: &mut Ws) -> Vec<Value> {
    let info = text(ws);
    assert_eq!(info["op"], "serverInfo");
    assert!(info["name"].as_str().unwrap().starts_with("helictl"));
    assert!(info["capabilities"].as_array().unwrap().is_empty());
    let adv = text(ws);
    assert_eq!(adv["op"], "advertise");
    adv["channels"].as_array().unwrap().clone()
}

fn subscribe(ws: &mut Ws, subs: &[(u32, u32)]) {
    let list: Vec<Value> = subs
        .iter()
        .map(|(id, ch)| serde_json::json!({"id": id, "channelId": ch}))
        .collect();
    let m = serde_json::json!({"op": "subscribe", "subscriptions": list});
    ws.send(Message::text(m.to_string())).unwrap();
}

/// Waits (bounded) until `cond` holds.
fn eventually(what: &str, mut cond: impl FnMut() -> bool) {
    let start = Instant::now();
    while !cond() {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "timed out: {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A binary message data frame: (subscription id, timestamp, payload).
fn frame(m: &Message) -> (u32, u64, Value) {
    let Message::Binary(b) = m else {
        panic!("expected a binary frame, got {m:?}")
    };
    assert_eq!(b[0], 0x01, "the message data opcode");
    let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
    let t = u64::from_le_bytes(b[5..13].try_into().unwrap());
    (sub, t, serde_json::from_slice(&b[13..]).unwrap())
}

fn hub(cfg: HubConfig) -> Hub {
    Hub::bind(loopback(), "helictl test", &[], &flight_channels(), cfg).unwrap()
}

fn row(k: usize) -> FlightRow {
    FlightRow {
        sample: helictl_testkit::trace::awkward_sample(k),
        refused: k.is_multiple_of(7),
        info: helictl_rig::runtime::RowInfo {
            stopping: k > 40,
            limited: k.is_multiple_of(3),
            lateness_ns: 1000 * k as u64,
            compute_ns: 17,
            periods: 1 + (k % 2) as u64,
            lost: k as u64 / 10,
        },
    }
}

#[test]
fn the_handshake_selects_the_subprotocol_and_advertises_the_mcap_channels() {
    let h = hub(HubConfig::default());
    let mut ws = connect(h.local_addr());
    let channels = hello(&mut ws);
    assert_eq!(channels.len(), CHANNELS.len() + FLIGHT_CHANNELS.len());
    for (i, (c, want)) in channels
        .iter()
        .zip(CHANNELS.iter().chain(FLIGHT_CHANNELS.iter()))
        .enumerate()
    {
        assert_eq!(c["id"], i + 1);
        assert_eq!(c["topic"], want.topic);
        assert_eq!(c["encoding"], "json");
        assert_eq!(c["schemaName"], want.schema);
        assert_eq!(c["schemaEncoding"], "jsonschema");
        let schema: Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
        assert_eq!(schema["type"], "object");
        for (field, _) in want.fields {
            assert!(schema["properties"][field].is_object(), "{field}");
        }
    }
    assert_eq!(h.shutdown().clients_connected, 1);
}

#[test]
fn a_client_without_the_subprotocol_is_refused() {
    let h = hub(HubConfig::default());
    let e = connect_with(h.local_addr(), None).map(|_| ()).unwrap_err();
    assert!(
        matches!(e, tungstenite::Error::Http(ref r) if r.status() == 400),
        "{e}"
    );
    assert!(connect_with(h.local_addr(), Some("other.v1")).is_err());
    assert_eq!(h.shutdown().clients_connected, 0);
}

#[test]
fn subscribed_rows_arrive_as_frames_holding_the_rows_values_bit_for_bit() {
    let cfg = HubConfig::default();
    let (stream, mut sink) = FlightStream::start(loopback(), 1e-3, 1, &[], cfg).unwrap();
    let mut ws = connect(stream.local_addr());
    let channels = hello(&mut ws);
    let subs: Vec<(u32, u32)> = (0..channels.len() as u32)
        .map(|i| (100 + i, i + 1))
        .collect();
    subscribe(&mut ws, &subs);
    eventually("the subscription", || stream.has_subscribers());
    let rows: Vec<FlightRow> = (0..50).map(row).collect();
    for r in &rows {
        sink.row(r);
    }
    drop(sink);
    let mut got = vec![Vec::new(); channels.len()];
    while got.iter().map(Vec::len).sum::<usize>() < rows.len() * channels.len() {
        let (sub, t, v) = frame(&ws.read().unwrap());
        got[(sub - 100) as usize].push((t, v));
    }
    for (c, msgs) in CHANNELS.iter().zip(&got) {
        // the trace's channels: the row's trace columns
        assert_eq!(msgs.len(), rows.len(), "{}", c.topic);
        for ((t, v), r) in msgs.iter().zip(&rows) {
            assert_eq!(*t, (r.sample.t * 1e9).round() as u64);
            let cols = r.sample.columns();
            assert_eq!(v["t"].as_f64().unwrap().to_bits(), cols[0].to_bits());
            for (name, _) in c.fields {
                let i = helictl_control::trace::TRACE_HEADER
                    .iter()
                    .chain(helictl_control::trace::DIAGNOSTIC_HEADER.iter())
                    .position(|h| h == name)
                    .unwrap();
                let x = v[name].as_f64().unwrap();
                assert_eq!(x.to_bits(), cols[i].to_bits(), "{}.{name}", c.topic);
            }
        }
    }
    // the flight's own channels: the row's information
    for (c, msgs) in FLIGHT_CHANNELS.iter().zip(&got[CHANNELS.len()..]) {
        assert_eq!(msgs.len(), rows.len(), "{}", c.topic);
        for ((_, v), r) in msgs.iter().zip(&rows) {
            let info = r.info_columns();
            assert_eq!(v["t"].as_f64().unwrap().to_bits(), r.sample.t.to_bits());
            for (name, _) in c.fields {
                let i = helictl_rig::runtime::INFO_HEADER
                    .iter()
                    .position(|h| h == name)
                    .unwrap();
                assert_eq!(v[name].as_f64(), Some(info[i]), "{}.{name}", c.topic);
            }
        }
    }
    let report = stream.finish();
    assert_eq!(report.rows_streamed, 50);
    assert_eq!(report.rows_dropped, 0);
    assert_eq!(report.hub.messages_sent, 50 * 9);
    assert_eq!(report.hub.messages_dropped, 0);
}

#[test]
fn an_unsubscribed_channel_sends_nothing_and_a_malformed_message_gets_a_status() {
    let h = hub(HubConfig::default());
    let mut ws = connect(h.local_addr());
    hello(&mut ws);
    ws.send(Message::text("{not json")).unwrap();
    let st = text(&mut ws);
    assert_eq!(
        (st["op"].as_str(), st["level"].as_u64()),
        (Some("status"), Some(2))
    );
    ws.send(Message::binary(vec![1u8, 2, 3])).unwrap();
    assert_eq!(text(&mut ws)["op"], "status");
    subscribe(&mut ws, &[(3, 2), (4, 1)]);
    eventually("the subscription", || h.has_subscribers());
    h.publish(2, 42, br#"{"t":1}"#);
    let (sub, t, v) = frame(&ws.read().unwrap());
    assert_eq!((sub, t, v["t"].as_f64()), (3, 42, Some(1.0)));
    let un = serde_json::json!({"op": "unsubscribe", "subscriptionIds": [3, 4]});
    ws.send(Message::text(un.to_string())).unwrap();
    eventually("the unsubscription", || !h.has_subscribers());
    h.publish(2, 43, br#"{"t":2}"#);
    ws.get_ref()
        .set_read_timeout(Some(Duration::from_millis(300)))
        .unwrap();
    match ws.read() {
        Err(tungstenite::Error::Io(e))
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) => {}
        other => panic!("expected nothing after unsubscribing, got {other:?}"),
    }
    assert_eq!(h.shutdown().messages_sent, 1);
}

#[test]
fn a_client_that_vanishes_leaves_the_publisher_running() {
    let h = hub(HubConfig::default());
    let mut ws = connect(h.local_addr());
    hello(&mut ws);
    subscribe(&mut ws, &[(0, 1)]);
    eventually("the subscription", || h.has_subscribers());
    drop(ws); // no close frame: the TCP connection just ends
    let start = Instant::now();
    while h.has_subscribers() {
        h.publish(1, 1, br#"{"t":0}"#);
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the client is never let go"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    // a late viewer is served as the first was
    let mut late = connect(h.local_addr());
    assert_eq!(hello(&mut late).len(), flight_channels().len());
    assert_eq!(h.shutdown().clients_connected, 2);
}

#[test]
fn a_client_that_never_reads_never_blocks_the_publisher() {
    let cfg = HubConfig {
        queue: 64,
        write_timeout: Duration::from_secs(2),
        ..HubConfig::default()
    };
    let h = hub(cfg);
    let mut ws = connect(h.local_addr());
    hello(&mut ws);
    subscribe(&mut ws, &[(0, 1)]);
    eventually("the subscription", || h.has_subscribers());
    // messages of 4 KiB until the socket buffers and the queue are full and a write has
    // waited its timeout: the client is then cut off
    let payload = vec![b' '; 4096];
    let mut slowest = Duration::ZERO;
    let start = Instant::now();
    let mut k = 0u64;
    while h.has_subscribers() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the stalled client is never cut off"
        );
        let t = Instant::now();
        h.publish(1, k, &payload);
        slowest = slowest.max(t.elapsed());
        k += 1;
        if k.is_multiple_of(64) {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    // bounded by the publisher's own work, never by the client (whose writes wait 2 s; the
    // bound leaves room for a loaded machine's preemptions)
    assert!(
        slowest < Duration::from_millis(500),
        "one publish took {slowest:?}"
    );
    assert!(h.stats().messages_dropped > 0, "{:?}", h.stats());
    drop(ws);
    let s = h.shutdown();
    assert!(s.messages_sent + s.messages_dropped <= k, "{s:?}");
}

#[test]
fn connections_beyond_the_limit_are_refused_and_counted() {
    let cfg = HubConfig {
        max_clients: 2,
        ..HubConfig::default()
    };
    let h = hub(cfg);
    let mut a = connect(h.local_addr());
    let mut b = connect(h.local_addr());
    hello(&mut a);
    hello(&mut b);
    assert!(connect_with(h.local_addr(), Some(SUBPROTOCOL)).is_err());
    eventually("the refusal counted", || h.stats().clients_refused == 1);
    drop(a);
    // a place freed is taken again
    let start = Instant::now();
    let mut c = loop {
        if let Ok(ws) = connect_with(h.local_addr(), Some(SUBPROTOCOL)) {
            break ws;
        }
        assert!(start.elapsed() < Duration::from_secs(10), "no place freed");
        std::thread::sleep(Duration::from_millis(20));
    };
    hello(&mut c);
    let s = h.shutdown();
    assert_eq!(s.clients_connected, 3);
}

#[test]
fn shutting_down_closes_the_connections() {
    let h = hub(HubConfig::default());
    let mut ws = connect(h.local_addr());
    hello(&mut ws);
    let start = Instant::now();
    h.shutdown();
    assert!(start.elapsed() < Duration::from_secs(3));
    loop {
        match ws.read() {
            Ok(Message::Close(_)) | Err(_) => break,
            Ok(_) => {}
        }
    }
}

#[test]
fn a_connection_that_never_shakes_hands_gives_its_place_up() {
    let cfg = HubConfig {
        max_clients: 1,
        handshake_timeout: Duration::from_millis(200),
        ..HubConfig::default()
    };
    let h = hub(cfg);
    let _silent = TcpStream::connect(h.local_addr()).unwrap();
    let start = Instant::now();
    let mut ws = loop {
        if let Ok(ws) = connect_with(h.local_addr(), Some(SUBPROTOCOL)) {
            break ws;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the place is never given up"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(hello(&mut ws).len(), flight_channels().len());
    assert_eq!(h.shutdown().clients_connected, 1);
}
