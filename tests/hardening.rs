//! The server as a hostile web page, a careless client and a full disk would meet it: real
//! sockets, real files. Browser-side trust (Host, Origin, content type, body shape and size,
//! read timeouts, token cookie, TLS).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use gaitcast_tests::*;
use gaitcast_wire::ServerMsg;
use tokio_tungstenite::tungstenite::{self, client::IntoClientRequest};

/// A request with the given Host, extra headers and body (Content-Length set).
fn request(method: &str, path: &str, host: &str, headers: &[(&str, &str)], body: &str) -> Vec<u8> {
    let mut r = format!(
        "{method} {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        r.push_str(&format!("{k}: {v}\r\n"));
    }
    r.push_str("\r\n");
    r.push_str(body);
    r.into_bytes()
}

fn send(addr: SocketAddr, req: &[u8]) -> HttpResponse {
    raw_http(addr, req).unwrap_or_else(|e| panic!("request failed: {e}"))
}

/// Opens `/ws` with extra handshake headers; the HTTP status of a refused handshake.
fn ws_with(addr: SocketAddr, headers: &[(&str, &str)]) -> Result<Ws, u16> {
    let stream = TcpStream::connect(addr).expect("connect");
    stream
        .set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    let mut req = format!("ws://{addr}/ws")
        .into_client_request()
        .expect("request");
    for (k, v) in headers {
        req.headers_mut().insert(
            tungstenite::http::HeaderName::from_bytes(k.as_bytes()).expect("name"),
            v.parse().expect("value"),
        );
    }
    match tungstenite::client(req, stream) {
        Ok((ws, _)) => Ok(ws),
        Err(tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r))) => {
            Err(r.status().as_u16())
        }
        Err(e) => panic!("websocket handshake failed without an HTTP answer: {e}"),
    }
}

fn recording_id(addr: SocketAddr) -> serde_json::Value {
    get(addr, "/api/status").json()["recording_session_id"].clone()
}

#[test]
fn a_foreign_page_cannot_drive_the_server_or_read_the_stream() {
    let t = start_synthetic(false, |_| {});
    let addr = t.addr();
    let own = addr.to_string();
    // What an HTML form or a no-cors fetch from another site sends.
    let evil = [
        ("Origin", "http://evil.example"),
        ("Content-Type", "text/plain"),
    ];
    for (method, path, body) in [
        ("POST", "/api/sessions", "{}"),
        ("POST", "/api/calibration/tare", "{}"),
        ("POST", "/api/calibration/mount", r#"{"subject":"s01"}"#),
        ("POST", "/api/emulator", r#"{"faults":{"unplug":true}}"#),
        ("POST", "/api/models", r#"{"sessions":["x"]}"#),
        ("DELETE", "/api/sessions/x", ""),
    ] {
        let r = send(addr, &request(method, path, &own, &evil, body));
        assert_eq!(
            r.status,
            403,
            "{method} {path} from evil.example: {}",
            r.text()
        );
        assert!(r.text().contains("evil.example"), "{}", r.text());
    }
    let null = send(
        addr,
        &request(
            "POST",
            "/api/sessions",
            &own,
            &[("Origin", "null"), ("Content-Type", "application/json")],
            "{}",
        ),
    );
    assert_eq!(null.status, 403, "Origin: null: {}", null.text());
    assert_eq!(
        recording_id(addr),
        serde_json::Value::Null,
        "a refused request recorded"
    );
    assert!(
        !t.recordings().exists() || std::fs::read_dir(t.recordings()).expect("dir").count() == 0,
        "a refused request left files"
    );
    // The websocket: foreign and opaque origins refused, the server's own accepted.
    assert_eq!(
        ws_with(addr, &[("Origin", "http://evil.example")]).err(),
        Some(403)
    );
    assert_eq!(ws_with(addr, &[("Origin", "null")]).err(), Some(403));
    let own_origin = format!("http://{addr}");
    let mut ws = ws_with(addr, &[("Origin", &own_origin)]).expect("same-origin websocket");
    assert!(matches!(ws_next(&mut ws), Ok(ServerMsg::Hello { .. })));
    // The dashboard's own requests still work.
    let ok = send(
        addr,
        &request(
            "POST",
            "/api/sessions",
            &own,
            &[
                ("Origin", &own_origin),
                ("Content-Type", "application/json"),
            ],
            r#"{"subject":"s01"}"#,
        ),
    );
    assert_eq!(ok.status, 201, "{}", ok.text());
}

#[test]
fn foreign_host_names_are_refused_everywhere() {
    let t = start_synthetic(false, |c| c.allow_hosts = vec!["lab-pc".into()]);
    let addr = t.addr();
    // DNS rebinding: evil.example re-pointed at 127.0.0.1, so the browser sends its name.
    for path in ["/", "/index.html", "/api/status", "/api/sessions", "/ws"] {
        let r = send(addr, &request("GET", path, "evil.example:8080", &[], ""));
        assert_eq!(
            r.status,
            421,
            "GET {path} with Host evil.example: {}",
            r.text()
        );
    }
    for host in [
        "localhost".to_string(),
        format!("localhost:{}", addr.port()),
        format!("127.0.0.1:{}", addr.port()),
        format!("[::1]:{}", addr.port()),
        "LAB-PC:8080".to_string(),
    ] {
        let r = send(addr, &request("GET", "/api/status", &host, &[], ""));
        assert_eq!(r.status, 200, "Host {host}: {}", r.text());
    }
    let r = send(addr, &request("GET", "/api/status", "10.1.2.3", &[], ""));
    assert_eq!(
        r.status,
        421,
        "an address this server is not bound to: {}",
        r.text()
    );
    assert_eq!(
        ws_with(addr, &[("Host", "evil.example")]).err(),
        Some(421),
        "websocket under a foreign name"
    );
}

#[test]
fn bodies_must_be_json_objects_of_known_fields_and_small() {
    let t = start_synthetic(false, |_| {});
    let addr = t.addr();
    let own = addr.to_string();
    let json = [("Content-Type", "application/json")];
    for ct in [
        "text/plain",
        "application/x-www-form-urlencoded",
        "multipart/form-data; boundary=x",
        "application/jsonx",
        "text/json",
    ] {
        let r = send(
            addr,
            &request("POST", "/api/sessions", &own, &[("Content-Type", ct)], "{}"),
        );
        assert_eq!(r.status, 415, "Content-Type {ct}: {}", r.text());
    }
    let none = send(addr, &request("POST", "/api/sessions", &own, &[], "{}"));
    assert_eq!(none.status, 415, "no Content-Type: {}", none.text());
    let with_charset = [("Content-Type", "application/json; charset=utf-8")];
    type Case<'a> = (&'a str, &'a str, &'a [(&'a str, &'a str)], u16, &'a str);
    let cases: &[Case<'_>] = &[
        ("/api/sessions", "[]", &json, 400, "an array"),
        ("/api/sessions", "\"s01\"", &json, 400, "a string"),
        (
            "/api/sessions",
            r#"{"subjekt":"s01"}"#,
            &json,
            400,
            "`subjekt`",
        ),
        (
            "/api/calibration/tare",
            r#"{"leg":"left","force":1}"#,
            &json,
            400,
            "`force`",
        ),
        (
            "/api/emulator",
            r#"{"faults":{"garbage":true,"fire":true}}"#,
            &with_charset,
            400,
            "`faults.fire`",
        ),
        (
            "/api/models",
            r#"{"sessions":["a"],"epochs":3}"#,
            &json,
            400,
            "`epochs`",
        ),
    ];
    for (path, body, headers, status, needle) in cases {
        let r = send(addr, &request("POST", path, &own, headers, body));
        assert_eq!(r.status, *status, "POST {path} {body}: {}", r.text());
        assert!(
            r.text().contains(needle),
            "POST {path} {body}: {}",
            r.text()
        );
    }
    assert_eq!(
        recording_id(addr),
        serde_json::Value::Null,
        "`[]` started a recording"
    );
    let big = format!(r#"{{"subject":"s01","notes":"{}"}}"#, "x".repeat(100_000));
    let r = send(addr, &request("POST", "/api/sessions", &own, &json, &big));
    assert_eq!(r.status, 413, "100 kB body: {}", r.text());
    // Chunked, so the size is only known while reading.
    let mut chunked = format!(
        "POST /api/sessions HTTP/1.1\r\nHost: {own}\r\nConnection: close\r\n\
         Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n"
    );
    for _ in 0..20 {
        chunked.push_str(&format!("1000\r\n{}\r\n", " ".repeat(4096)));
    }
    chunked.push_str("0\r\n\r\n");
    let r = send(addr, chunked.as_bytes());
    assert_eq!(r.status, 413, "80 kB chunked body: {}", r.text());
    assert_eq!(recording_id(addr), serde_json::Value::Null);
}

/// Reads from `stream` until the server closes it; how long that took.
fn time_to_close(stream: &mut TcpStream, limit: Duration) -> (Duration, Vec<u8>) {
    stream.set_read_timeout(Some(limit)).expect("timeout");
    let start = Instant::now();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match stream.read(&mut buf) {
            Ok(0) => return (start.elapsed(), got),
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e) => panic!(
                "server still holds the connection after {:?} ({e}); got {:?}",
                start.elapsed(),
                String::from_utf8_lossy(&got)
            ),
        }
    }
}

#[test]
fn slow_and_lying_clients_are_cut_off() {
    let t = start_synthetic(false, |c| c.request_read_timeout = Duration::from_secs(1));
    let addr = t.addr();
    let own = addr.to_string();
    // Announces 10 GB, sends one byte: refused at once, the connection closed.
    let mut s = TcpStream::connect(addr).expect("connect");
    s.write_all(
        format!(
            "POST /api/sessions HTTP/1.1\r\nHost: {own}\r\nContent-Type: application/json\r\n\
             Content-Length: 10000000000\r\n\r\n{{"
        )
        .as_bytes(),
    )
    .expect("write");
    let (took, answer) = time_to_close(&mut s, Duration::from_secs(5));
    let answer = String::from_utf8_lossy(&answer).to_string();
    assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
    assert!(took < Duration::from_secs(3), "closed after {took:?}");
    // Announces 100 bytes (allowed), sends one: 408 after the read timeout.
    let mut s = TcpStream::connect(addr).expect("connect");
    s.write_all(
        format!(
            "POST /api/sessions HTTP/1.1\r\nHost: {own}\r\nContent-Type: application/json\r\n\
             Content-Length: 100\r\n\r\n{{"
        )
        .as_bytes(),
    )
    .expect("write");
    let (took, answer) = time_to_close(&mut s, Duration::from_secs(5));
    let answer = String::from_utf8_lossy(&answer).to_string();
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    assert!(took < Duration::from_secs(3), "closed after {took:?}");
    // Half a header, then nothing; and a connection that sends nothing at all.
    let mut half = TcpStream::connect(addr).expect("connect");
    half.write_all(b"GET /api/status HTTP/1.1\r\nHost: ")
        .expect("write");
    let mut silent = TcpStream::connect(addr).expect("connect");
    let (took, _) = time_to_close(&mut half, Duration::from_secs(5));
    assert!(took < Duration::from_secs(3), "half header held {took:?}");
    let (took, _) = time_to_close(&mut silent, Duration::from_secs(5));
    assert!(
        took < Duration::from_secs(3),
        "silent connection held {took:?}"
    );
    // A GET that announces a body it never sends does not hold the connection either.
    let mut s = TcpStream::connect(addr).expect("connect");
    s.write_all(
        format!("GET /api/status HTTP/1.1\r\nHost: {own}\r\nContent-Length: 5000\r\n\r\n")
            .as_bytes(),
    )
    .expect("write");
    let (took, _) = time_to_close(&mut s, Duration::from_secs(5));
    assert!(
        took < Duration::from_secs(3),
        "GET with a missing body held {took:?}"
    );
    // Many idle sockets at once do not stop the server answering.
    let idle: Vec<TcpStream> = (0..200)
        .map(|_| TcpStream::connect(addr).expect("connect idle"))
        .collect();
    assert_eq!(get(addr, "/api/status").status, 200);
    drop(idle);
}

#[test]
fn the_token_travels_in_a_url_once_then_in_a_cookie() {
    let t = start_synthetic(false, |c| c.token = Some("lab-secret".into()));
    let addr = t.addr();
    let own = addr.to_string();
    let login = send(
        addr,
        &request("GET", "/?token=lab-secret&view=live", &own, &[], ""),
    );
    assert_eq!(login.status, 303, "{}", login.text());
    assert_eq!(login.header("location"), Some("/?view=live"));
    let cookie = login.header("set-cookie").expect("a cookie").to_string();
    assert!(cookie.contains("HttpOnly"), "{cookie}");
    assert!(cookie.contains("SameSite=Strict"), "{cookie}");
    assert!(!cookie.contains("Secure"), "plain HTTP: {cookie}");
    let pair = cookie.split(';').next().expect("name=value").to_string();
    assert_eq!(pair, format!("gaitcast_token_{}=lab-secret", addr.port()));
    let wrong = send(addr, &request("GET", "/?token=nope", &own, &[], ""));
    assert_eq!(wrong.status, 401);
    assert!(wrong.header("set-cookie").is_none());
    // The cookie opens the API and the websocket, as the dashboard's same-origin fetches do.
    let with_cookie = [("Cookie", pair.as_str())];
    let r = send(addr, &request("GET", "/api/status", &own, &with_cookie, ""));
    assert_eq!(r.status, 200, "{}", r.text());
    let own_origin = format!("http://{addr}");
    let r = send(
        addr,
        &request(
            "POST",
            "/api/sessions",
            &own,
            &[
                ("Cookie", pair.as_str()),
                ("Origin", &own_origin),
                ("Content-Type", "application/json"),
            ],
            "{}",
        ),
    );
    assert_eq!(r.status, 201, "{}", r.text());
    let mut ws = ws_with(addr, &[("Cookie", &pair), ("Origin", &own_origin)]).expect("ws");
    assert!(matches!(ws_next(&mut ws), Ok(ServerMsg::Hello { .. })));
    assert_eq!(ws_with(addr, &[]).err(), Some(401));
    let bad_cookie = format!("gaitcast_token_{}=guess", addr.port());
    assert_eq!(ws_with(addr, &[("Cookie", &bad_cookie)]).err(), Some(401));
    // Scripts: a Bearer header.
    let r = send(
        addr,
        &request(
            "GET",
            "/api/sessions",
            &own,
            &[("Authorization", "Bearer lab-secret")],
            "",
        ),
    );
    assert_eq!(r.status, 200, "{}", r.text());
}

mod tls {
    use super::*;
    use std::sync::Arc;

    /// A self-signed certificate for `localhost`, written as PEM files in `dir`.
    fn self_signed(dir: &std::path::Path) -> (gaitcast::config::TlsFiles, Vec<u8>) {
        let cert = rcgen::generate_simple_self_signed(vec!["localhost".to_string()])
            .expect("self-signed certificate");
        let files = gaitcast::config::TlsFiles {
            cert_chain: dir.join("cert.pem"),
            private_key: dir.join("key.pem"),
        };
        std::fs::write(&files.cert_chain, cert.cert.pem()).expect("write cert");
        std::fs::write(&files.private_key, cert.key_pair.serialize_pem()).expect("write key");
        (files, cert.cert.der().to_vec())
    }

    fn tls_get(addr: SocketAddr, der: &[u8], path: &str, headers: &str) -> String {
        let mut roots = rustls::RootCertStore::empty();
        roots
            .add(rustls::pki_types::CertificateDer::from(der.to_vec()))
            .expect("root");
        #[allow(deprecated, reason = "ring, as the server (server/src/tls.rs)")]
        let provider = Arc::new(rustls::crypto::ring::default_provider());
        let config = rustls::ClientConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .expect("versions")
            .with_root_certificates(roots)
            .with_no_client_auth();
        let name = rustls::pki_types::ServerName::try_from("localhost").expect("name");
        let conn = rustls::ClientConnection::new(Arc::new(config), name).expect("client");
        let tcp = TcpStream::connect(addr).expect("connect");
        tcp.set_read_timeout(Some(Duration::from_secs(10)))
            .expect("timeout");
        let mut tls = rustls::StreamOwned::new(conn, tcp);
        write!(
            tls,
            "GET {path} HTTP/1.1\r\nHost: localhost:{}\r\nConnection: close\r\n{headers}\r\n",
            addr.port()
        )
        .expect("write");
        let mut out = Vec::new();
        match tls.read_to_end(&mut out) {
            Ok(_) => {}
            // The server may close without close_notify after Connection: close.
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {}
            Err(e) => panic!("TLS read: {e}"),
        }
        String::from_utf8_lossy(&out).into_owned()
    }

    #[test]
    fn tls_serves_the_api_and_marks_the_cookie_secure() {
        let certs = tempfile::tempdir().expect("tempdir");
        let (files, der) = self_signed(certs.path());
        let t = start_synthetic(false, |c| {
            c.tls = Some(files);
            c.token = Some("lab-secret".into());
        });
        let addr = t.addr();
        let answer = tls_get(
            addr,
            &der,
            "/api/status",
            "Authorization: Bearer lab-secret\r\n",
        );
        assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
        assert!(answer.contains("\"wire_version\""), "{answer}");
        let login = tls_get(addr, &der, "/?token=lab-secret", "");
        assert!(login.starts_with("HTTP/1.1 303"), "{login}");
        assert!(
            login.contains("; Secure"),
            "cookie over TLS must be Secure: {login}"
        );
        // Plain HTTP on the TLS port gets no answer.
        let plain = raw_http(addr, &request("GET", "/api/status", "localhost", &[], ""));
        assert!(
            plain.as_ref().map_or(true, |r| r.status != 200),
            "plain HTTP answered on the TLS port"
        );
    }

    #[test]
    fn a_key_that_does_not_fit_is_a_clear_error() {
        let certs = tempfile::tempdir().expect("tempdir");
        let (mut files, _) = self_signed(certs.path());
        let other = tempfile::tempdir().expect("tempdir");
        let (other_files, _) = self_signed(other.path());
        files.private_key = other_files.private_key;
        let dir = tempfile::tempdir().expect("tempdir");
        let mut config = test_config(&dir, gaitcast::SourceSpec::Emulated { seed: 1 });
        config.tls = Some(files);
        let err = gaitcast::RunningServer::start(config)
            .err()
            .expect("must refuse a key of another certificate");
        assert!(format!("{err:#}").contains("does not fit"), "{err:#}");
        let mut config = test_config(&dir, gaitcast::SourceSpec::Emulated { seed: 1 });
        config.tls = Some(gaitcast::config::TlsFiles {
            cert_chain: dir.path().join("missing.pem"),
            private_key: dir.path().join("missing-key.pem"),
        });
        let err = gaitcast::RunningServer::start(config)
            .err()
            .expect("must refuse missing files");
        assert!(format!("{err:#}").contains("missing.pem"), "{err:#}");
    }
}

// ---------------------------------------------------------------- files

/// A small tmpfs mounted for one test, unmounted (lazily, files may still be open) on drop.
/// Needs root (CI and the development machines run as root); a failure to mount fails the
/// test with the reason.
struct SmallDisk {
    dir: tempfile::TempDir,
}

impl SmallDisk {
    fn mount(size: &str) -> Self {
        let dir = tempfile::tempdir().expect("tempdir");
        let out = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .output()
            .expect("run mount");
        assert!(
            out.status.success(),
            "could not mount a {size} tmpfs at {} (this test needs root): {}",
            dir.path().display(),
            String::from_utf8_lossy(&out.stderr)
        );
        Self { dir }
    }
    fn path(&self) -> &std::path::Path {
        self.dir.path()
    }
    /// Fills the disk with `filler` until a write fails with "no space".
    fn fill(&self) -> std::path::PathBuf {
        let path = self.path().join("filler");
        let mut f = std::fs::File::create(&path).expect("filler");
        let block = vec![0u8; 16 * 1024];
        loop {
            match f.write_all(&block) {
                Ok(()) => {}
                Err(e) if e.raw_os_error() == Some(28) => break,
                Err(e) => panic!("filling the disk: {e}"),
            }
        }
        // Small writes may still fit in the last partial block: take those too.
        while f.write_all(&[0u8; 512]).is_ok() {}
        path
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _unmounted = std::process::Command::new("umount")
            .arg("-l")
            .arg(self.dir.path())
            .status();
    }
}

fn folders(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("read dir")
        .filter_map(Result::ok)
        .filter(|e| e.path().is_dir())
        .filter_map(|e| e.file_name().into_string().ok())
        .collect();
    v.sort();
    v
}

#[test]
fn a_full_disk_fails_the_session_at_once_and_keeps_its_rows() {
    let disk = SmallDisk::mount("3m");
    let recordings = disk.path().join("recordings");
    let t = start_synthetic(false, |c| c.recordings_dir = recordings.clone());
    let addr = t.addr();
    let mut ws = ws_connect(addr, "").expect("ws");
    let start = post(addr, "/api/sessions", r#"{"subject":"full"}"#);
    assert_eq!(start.status, 201, "{}", start.text());
    let id = start.json()["id"].as_str().expect("id").to_string();
    std::thread::sleep(Duration::from_millis(1500));
    let filler = disk.fill();
    let full_at = Instant::now();
    let failed = wait_until(Duration::from_secs(5), || {
        get(addr, "/api/status").json()["recording_status"] == "failed"
    });
    let to_failed = full_at.elapsed();
    eprintln!(
        "disk full -> status failed in {:.0} ms",
        to_failed.as_secs_f64() * 1000.0
    );
    let status = get(addr, "/api/status").json();
    assert!(failed, "status never said failed: {status}");
    assert!(
        to_failed < Duration::from_secs(1),
        "failed only after {to_failed:?}"
    );
    let error = status["recording_error"].as_str().unwrap_or("").to_string();
    assert!(error.contains("disk is full"), "{status}");
    // The websocket says so.
    let got = collect_for(&mut ws, Duration::from_millis(1500));
    let said = got.others.iter().any(|m| {
        matches!(m, ServerMsg::Error { message, .. } if message.contains(&id) && message.contains("failed"))
    });
    assert!(said, "no websocket error about {id}: {:?}", got.others);
    // The rows written before the failure are kept and download (no disk space needed).
    let csv = get(addr, &format!("/api/sessions/{id}/download?format=csv"));
    assert_eq!(csv.status, 200, "{}", csv.text());
    let rows = csv.text().lines().count() - 1;
    assert!(rows >= 100, "only {rows} rows kept from ~1.5 s");
    let listed = get(addr, "/api/sessions").json();
    let entry = listed
        .as_array()
        .and_then(|a| a.iter().find(|s| s["id"] == id.as_str()))
        .cloned()
        .expect("listed");
    assert_eq!(entry["status"], "failed", "{entry}");
    assert!(
        entry["error"].as_str().unwrap_or("").contains("full"),
        "{entry}"
    );
    // A new session on the full disk: 507, nothing left behind.
    let before = folders(&recordings);
    let again = post(addr, "/api/sessions", r#"{"subject":"again"}"#);
    assert_eq!(again.status, 507, "{}", again.text());
    assert!(again.text().contains("no space"), "{}", again.text());
    assert_eq!(
        folders(&recordings),
        before,
        "a refused start left a folder"
    );
    // Stop answers with the failed session, not a 500.
    let stop = post(addr, &format!("/api/sessions/{id}/stop"), "");
    assert_eq!(stop.status, 200, "{}", stop.text());
    assert_eq!(stop.json()["status"], "failed", "{}", stop.text());
    // Space again: recording works again.
    std::fs::remove_file(filler).expect("free the disk");
    let fresh = post(addr, "/api/sessions", r#"{"subject":"after"}"#);
    assert_eq!(fresh.status, 201, "{}", fresh.text());
    let status = get(addr, "/api/status").json();
    assert_eq!(status["recording_status"], "recording", "{status}");
}

#[test]
fn calibration_reaches_the_session_and_survives_a_restart() {
    let dir = tempfile::tempdir().expect("tempdir");
    let recordings = dir.path().join("recordings");
    let tare_ms = {
        let t = start_synthetic(false, |c| c.recordings_dir = recordings.clone());
        let addr = t.addr();
        let id = post(addr, "/api/sessions", "{}").json()["id"]
            .as_str()
            .expect("id")
            .to_string();
        std::thread::sleep(Duration::from_millis(700));
        let started = Instant::now();
        // The synthetic subject walks: the tare needs the logged override.
        let tare = post(
            addr,
            "/api/calibration/tare",
            r#"{"leg":"left","override_off_ground":true}"#,
        );
        assert_eq!(tare.status, 200, "{}", tare.text());
        assert!(
            started.elapsed() < Duration::from_secs(1),
            "tare took {:?}",
            started.elapsed()
        );
        let tare_ms = tare.json()["left"]["tare_taken_ms"]
            .as_f64()
            .expect("taken");
        let meta_path = recordings.join(&id).join("session.json");
        let in_session = wait_until(Duration::from_secs(2), || {
            std::fs::read_to_string(&meta_path)
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                .is_some_and(|m| {
                    m["calibration"]["left"]["tare_taken_ms"].as_f64() == Some(tare_ms)
                })
        });
        assert!(in_session, "the tare never reached {}", meta_path.display());
        tare_ms
    };
    // A new server on the same folder: the tare is back, and it says so.
    let t = start_synthetic(false, |c| c.recordings_dir = recordings.clone());
    let cal = get(t.addr(), "/api/calibration").json();
    assert_eq!(
        cal["left"]["tare_taken_ms"].as_f64(),
        Some(tare_ms),
        "{cal}"
    );
    assert!(
        cal["notice"].as_str().unwrap_or("").contains("restored"),
        "{cal}"
    );
    drop(t);
    // A damaged saved calibration: told plainly it was lost.
    std::fs::write(recordings.join("calibration.json"), "{ trunc").expect("damage");
    let t = start_synthetic(false, |c| c.recordings_dir = recordings.clone());
    let cal = get(t.addr(), "/api/calibration").json();
    assert_eq!(
        cal["left"]["tare_taken_ms"],
        serde_json::Value::Null,
        "{cal}"
    );
    assert!(
        cal["notice"]
            .as_str()
            .unwrap_or("")
            .contains("tare the shoes"),
        "{cal}"
    );
}

/// Records `secs` seconds and stops; returns the id.
fn record(addr: SocketAddr, secs: f64) -> String {
    let start = post(addr, "/api/sessions", "{}");
    assert_eq!(start.status, 201, "{}", start.text());
    let id = start.json()["id"].as_str().expect("id").to_string();
    std::thread::sleep(Duration::from_secs_f64(secs));
    let stop = post(addr, &format!("/api/sessions/{id}/stop"), "");
    assert_eq!(stop.status, 200, "{}", stop.text());
    id
}

fn mcap_messages(
    bytes: &[u8],
) -> (
    usize,
    std::collections::BTreeMap<String, usize>,
    Vec<String>,
) {
    let mut per_topic = std::collections::BTreeMap::new();
    let mut n = 0;
    for m in mcap::MessageStream::new(bytes).expect("mcap stream") {
        let m = m.expect("message");
        *per_topic.entry(m.channel.topic.clone()).or_insert(0) += 1;
        n += 1;
    }
    let mut metadata = Vec::new();
    for rec in mcap::read::LinearReader::new(bytes).expect("linear") {
        if let Ok(mcap::records::Record::Metadata(md)) = rec {
            metadata.push(md.name.clone());
        }
    }
    (n, per_topic, metadata)
}

#[test]
fn damaged_sessions_download_every_readable_row_and_say_how_many() {
    let t = start_synthetic(false, |_| {});
    let addr = t.addr();
    let id = record(addr, 1.5);
    let samples = t.recordings().join(&id).join("samples.csv");
    let text = std::fs::read_to_string(&samples).expect("samples");
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let total_rows = lines.len() - 1;
    // Line 20: a number column that is not a number; line 40: half a row; the last line cut.
    lines[19] = lines[19].replacen(',', ",x#,", 1);
    lines[39] = lines[39][..lines[39].len() / 2].to_string();
    let last = lines.len() - 1;
    lines[last] = lines[last][..10].to_string();
    std::fs::write(&samples, lines.join("\n")).expect("damage");
    let readable = total_rows - 3;
    for format in ["csv", "mcap", "zip"] {
        let r = get(
            addr,
            &format!("/api/sessions/{id}/download?format={format}"),
        );
        assert_eq!(r.status, 200, "{format}: {}", r.text());
        assert_eq!(r.header("x-gaitcast-damaged-rows"), Some("3"), "{format}");
        assert_eq!(
            r.header("x-gaitcast-rows"),
            Some(readable.to_string().as_str()),
            "{format}"
        );
        match format {
            "csv" => {
                let body = r.text();
                assert_eq!(body.lines().count() - 1, readable, "csv rows");
                assert!(!body.contains("x#"), "a damaged row was exported");
            }
            "mcap" => {
                let (_, per_topic, metadata) = mcap_messages(&r.body);
                assert_eq!(
                    per_topic.get("/left/force"),
                    Some(&readable),
                    "{per_topic:?}"
                );
                assert!(
                    metadata.iter().any(|m| m == "gaitcast.damage"),
                    "{metadata:?}"
                );
            }
            _ => {
                let mut zip =
                    zip::ZipArchive::new(std::io::Cursor::new(r.body.clone())).expect("zip");
                let mut note = String::new();
                zip.by_name(&format!("{id}/DAMAGED.txt"))
                    .expect("note")
                    .read_to_string(&mut note)
                    .expect("read note");
                assert!(note.contains("3 damaged rows"), "{note}");
                assert!(note.contains("line 20"), "{note}");
                let mut m = Vec::new();
                zip.by_name(&format!("{id}/{id}.mcap"))
                    .expect("mcap in zip")
                    .read_to_end(&mut m)
                    .expect("read");
                let (_, per_topic, _) = mcap_messages(&m);
                assert_eq!(per_topic.get("/right/imu"), Some(&readable));
            }
        }
    }
    let listed = get(addr, "/api/sessions").json();
    assert!(
        listed
            .as_array()
            .is_some_and(|a| a.iter().any(|s| s["id"] == id.as_str())),
        "{listed}"
    );
}

#[test]
fn unreadable_sessions_and_models_are_listed_with_their_error_never_a_500() {
    let t = start_synthetic(false, |_| {});
    let addr = t.addr();
    let good = record(addr, 0.5);
    let root = t.recordings();
    let copy = |name: &str| {
        let dir = root.join(name);
        std::fs::create_dir_all(&dir).expect("dir");
        for f in ["session.json", "samples.csv"] {
            std::fs::copy(root.join(&good).join(f), dir.join(f)).expect("copy");
        }
        dir
    };
    let bad_json = copy("bad-json");
    std::fs::write(
        bad_json.join("session.json"),
        "{\"id\": \"bad-json\", trunc",
    )
    .expect("w");
    let no_csv = copy("no-csv");
    let meta = std::fs::read_to_string(no_csv.join("session.json")).expect("meta");
    std::fs::write(no_csv.join("session.json"), meta.replace(&good, "no-csv")).expect("w");
    std::fs::remove_file(no_csv.join("samples.csv")).expect("rm");
    let escape = copy("escape");
    std::fs::write(
        escape.join("session.json"),
        meta.replace(&good, "../../etc"),
    )
    .expect("w");
    let other = copy("other-id");
    // A session.json naming another, valid id.
    std::fs::write(
        other.join("session.json"),
        meta.replace(&good, "someone-else"),
    )
    .expect("w");
    let listed = get(addr, "/api/sessions");
    assert_eq!(listed.status, 200, "{}", listed.text());
    let listed = listed.json();
    let find = |id: &str| {
        listed
            .as_array()
            .and_then(|a| a.iter().find(|s| s["id"] == id))
            .cloned()
    };
    assert!(
        find("../../etc").is_none(),
        "listed under an escaping id: {listed}"
    );
    assert!(
        find("someone-else").is_none(),
        "listed under the id of its session.json: {listed}"
    );
    for (id, needle) in [
        ("bad-json", "invalid session metadata"),
        ("escape", "invalid recording id"),
        ("other-id", "the folder is"),
    ] {
        let entry = find(id).unwrap_or_else(|| panic!("{id} not listed: {listed}"));
        assert_eq!(entry["status"], "unreadable", "{entry}");
        assert!(
            entry["error"].as_str().unwrap_or("").contains(needle),
            "{id}: {entry}"
        );
        for format in ["csv", "mcap", "zip"] {
            let r = get(
                addr,
                &format!("/api/sessions/{id}/download?format={format}"),
            );
            assert_eq!(r.status, 422, "{id} {format}: {}", r.text());
        }
    }
    let no_csv_entry = find("no-csv").expect("no-csv listed");
    assert_eq!(no_csv_entry["status"], "complete", "{no_csv_entry}");
    let r = get(addr, "/api/sessions/no-csv/download?format=mcap");
    assert_eq!(r.status, 422, "{}", r.text());
    assert!(r.text().contains("samples.csv"), "{}", r.text());
    // Models: a truncated and a garbage file are listed with their error; activating is 422.
    let models = root.join("models");
    std::fs::create_dir_all(&models).expect("models dir");
    std::fs::write(
        models.join("cut.json"),
        "{\"kind\": \"cip\", \"legs\": [1, 2",
    )
    .expect("w");
    std::fs::write(models.join("junk.json"), [0xffu8, 0x00, 0x13, 0x37]).expect("w");
    let list = get(addr, "/api/models");
    assert_eq!(list.status, 200, "{}", list.text());
    let list = list.json();
    for id in ["cut", "junk"] {
        let m = list
            .as_array()
            .and_then(|a| a.iter().find(|m| m["id"] == id))
            .unwrap_or_else(|| panic!("model {id} not listed: {list}"));
        assert!(
            m["error"].as_str().unwrap_or("").contains("cannot be used"),
            "{m}"
        );
        let r = post(addr, &format!("/api/models/{id}/activate"), "");
        assert_eq!(r.status, 422, "activate {id}: {}", r.text());
    }
}

#[test]
fn kill_9_while_recording_loses_at_most_half_a_second() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_gaitcast-test-server"))
        .arg(dir.path())
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("spawn the server process");
    let mut line = String::new();
    {
        use std::io::BufRead;
        let stdout = child.stdout.take().expect("stdout");
        std::io::BufReader::new(stdout)
            .read_line(&mut line)
            .expect("read the address");
    }
    let addr: SocketAddr = line
        .trim()
        .strip_prefix("listening ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .parse()
        .expect("address");
    let start = post(addr, "/api/sessions", "{}");
    assert_eq!(start.status, 201, "{}", start.text());
    let id = start.json()["id"].as_str().expect("id").to_string();
    let mut lost_secs = Vec::new();
    std::thread::sleep(Duration::from_millis(2300));
    child.kill().expect("kill -9"); // SIGKILL
    let killed_ms = gaitcast_wire::now_ms();
    let _exit_status_of_a_killed_child = child.wait();
    let rec = gaitcast_recording::Recording::open(&dir.path().join(&id)).expect("readable");
    assert_eq!(
        rec.meta.status,
        gaitcast_recording::SessionStatus::Interrupted
    );
    let last_t = rec
        .numeric("t_s")
        .and_then(|t| t.last().copied())
        .expect("rows");
    let lost = (killed_ms - rec.meta.started_ms) / 1000.0 - last_t;
    lost_secs.push(lost);
    eprintln!(
        "kill -9 after 2.3 s of recording: {lost:.3} s of data lost ({} rows kept)",
        rec.len()
    );
    assert!(
        lost <= 0.6,
        "lost {lost:.3} s (goal 0.5 s, 0.1 s slack for the kill itself)"
    );
    assert!(lost >= 0.0, "rows after the kill? {lost}");
}
