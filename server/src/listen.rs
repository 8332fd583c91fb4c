//! The accept loop: HTTP/1.1 (with websocket upgrades) over plain TCP or TLS, with a read
//! timeout on request headers (hyper's `header_read_timeout`) so a client that opens a
//! connection and sends nothing, or half a header, is closed. Body reads are bounded by the
//! extractors (crate::error::JsonBody) and by [`MAX_CONNECTIONS`].

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::net::TcpListener;
use tokio::sync::watch;

/// Open connections beyond this are closed as soon as they are accepted (a flood of idle
/// sockets must not exhaust file descriptors; the dashboard needs a handful).
pub const MAX_CONNECTIONS: usize = 512;

/// How to serve: the read timeout and, for TLS, the acceptor.
#[derive(Clone)]
pub struct ListenOptions {
    pub request_read_timeout: Duration,
    pub tls: Option<crate::tls::Acceptor>,
}

/// Serves `app` on `listener` until `shutdown` turns true; then stops accepting, lets open
/// requests finish (websockets are closed by the caller's timeout).
pub async fn serve(
    listener: TcpListener,
    app: Router,
    options: ListenOptions,
    mut shutdown: watch::Receiver<bool>,
) -> std::io::Result<()> {
    let open = Arc::new(AtomicUsize::new(0));
    loop {
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = shutdown.changed() => return Ok(()),
        };
        let (tcp, peer) = match accepted {
            Ok(a) => a,
            Err(e) => {
                // EMFILE and friends: wait a little instead of spinning.
                tracing::warn!(error = %e, "accept failed");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        if open.load(Ordering::Relaxed) >= MAX_CONNECTIONS {
            drop(tcp);
            continue;
        }
        // TCP_NODELAY: with Nagle's algorithm a small websocket message that follows another
        // unacknowledged one waits for the client's delayed ACK (~40 ms).
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::warn!(error = %e, "could not set TCP_NODELAY on a connection");
        }
        let guard = ConnGuard::new(&open);
        let app = app.clone();
        let options = options.clone();
        let shutdown = shutdown.clone();
        tokio::spawn(async move {
            let _guard = guard;
            match options.tls.clone() {
                None => serve_conn(tcp, app, &options, shutdown).await,
                Some(acceptor) => {
                    let handshake =
                        tokio::time::timeout(options.request_read_timeout, acceptor.accept(tcp))
                            .await;
                    match handshake {
                        Ok(Ok(tls)) => serve_conn(tls, app, &options, shutdown).await,
                        Ok(Err(e)) => tracing::debug!(%peer, error = %e, "TLS handshake failed"),
                        Err(_) => tracing::debug!(%peer, "TLS handshake timed out"),
                    }
                }
            }
        });
    }
}

struct ConnGuard(Arc<AtomicUsize>);

impl ConnGuard {
    fn new(open: &Arc<AtomicUsize>) -> Self {
        open.fetch_add(1, Ordering::Relaxed);
        Self(Arc::clone(open))
    }
}

impl Drop for ConnGuard {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

async fn serve_conn<S>(
    stream: S,
    app: Router,
    options: &ListenOptions,
    mut shutdown: watch::Receiver<bool>,
) where
    S: AsyncRead + AsyncWrite + Unpin + Send + 'static,
{
    let service = TowerToHyperService::new(app);
    let conn = http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(options.request_read_timeout)
        .serve_connection(TokioIo::new(stream), service)
        .with_upgrades();
    tokio::pin!(conn);
    tokio::select! {
        result = conn.as_mut() => {
            if let Err(e) = result {
                tracing::debug!(error = %e, "connection ended with an error");
            }
        }
        _ = shutdown.changed() => {
            conn.as_mut().graceful_shutdown();
            let _ended = conn.await;
        }
    }
}
