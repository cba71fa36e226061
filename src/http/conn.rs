//! The server loop behind [`super::serve`]: hyper HTTP/1.1 connections with
//! a header-read timeout, an idle timeout, a connection limit and a bounded
//! graceful drain (`axum::serve` has none of these knobs).
//!
//! Each connection has a watchdog that knows, from the socket's reads and the
//! requests in flight, which of three states it is in:
//! - **waiting for a head**: from the opening of the connection, or from the
//!   first byte of a later request, until the head is parsed and the request
//!   reaches the router; closed after `header_read_timeout_s` (slowloris);
//! - **busy**: at least one request between the router and the end of its
//!   response body; no connection timeout (the request timeout of
//!   [`super::app`] bounds handlers);
//! - **idle**: between requests on a keep-alive connection, no byte since the
//!   last response; closed after `idle_timeout_s`.
//!
//! Closing drops the hyper connection, which closes the socket; nothing is
//! lost, since no request is in flight in the two states that time out.

use std::future::Future;
use std::io;
use std::pin::{pin, Pin};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::Body;
use axum::Router;
use hyper::body::{Body as HttpBody, Frame, Incoming, SizeHint};
use hyper_util::rt::TokioIo;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{watch, Notify, Semaphore};
use tokio::task::JoinSet;
use tokio::time::Instant;
use tower::ServiceExt;

use crate::config::ServerConfig;

/// "No such instant" in the millisecond fields of [`ConnState`].
const NEVER: u64 = u64::MAX;

/// Timeouts of one connection.
#[derive(Debug, Clone, Copy)]
struct Timeouts {
    header_read: Duration,
    idle: Duration,
}

/// What the watchdog of one connection knows.
struct ConnState {
    opened: Instant,
    /// Requests between the router and the end of their response bodies.
    active: AtomicUsize,
    /// Milliseconds after `opened` at which the wait for the current request
    /// head began (the opening, or a later request's first byte); [`NEVER`]
    /// while no head is awaited.
    head_since: AtomicU64,
    /// Milliseconds after `opened` at which the last response ended.
    idle_since: AtomicU64,
    /// Wakes the watchdog when `active` changes.
    changed: Notify,
}

impl ConnState {
    fn new() -> ConnState {
        ConnState {
            opened: Instant::now(),
            active: AtomicUsize::new(0),
            head_since: AtomicU64::new(0),
            idle_since: AtomicU64::new(0),
            changed: Notify::new(),
        }
    }

    fn now_ms(&self) -> u64 {
        self.opened.elapsed().as_millis().min(u128::from(NEVER - 1)) as u64
    }

    fn at(&self, ms: u64) -> Instant {
        self.opened + Duration::from_millis(ms)
    }

    /// Bytes came in: between requests, they start the wait for a head.
    fn on_read(&self) {
        if self.active.load(Ordering::SeqCst) == 0 {
            let now = self.now_ms();
            let _ =
                self.head_since
                    .compare_exchange(NEVER, now, Ordering::SeqCst, Ordering::SeqCst);
        }
    }

    /// When the connection is to be closed, or `None` while busy.
    fn deadline(&self, t: Timeouts) -> Option<Instant> {
        if self.active.load(Ordering::SeqCst) > 0 {
            return None;
        }
        match self.head_since.load(Ordering::SeqCst) {
            NEVER => Some(self.at(self.idle_since.load(Ordering::SeqCst)) + t.idle),
            since => Some(self.at(since) + t.header_read),
        }
    }

    /// Resolves when the connection has timed out.
    async fn expired(&self, t: Timeouts) {
        loop {
            let changed = self.changed.notified();
            match self.deadline(t) {
                None => changed.await,
                Some(d) if d <= Instant::now() => return,
                Some(d) => {
                    tokio::select! {
                        _ = tokio::time::sleep_until(d) => {}
                        _ = changed => {}
                    }
                }
            }
        }
    }
}

/// A request in flight, from the router until its response body is done or
/// dropped.
struct Active(Arc<ConnState>);

impl Active {
    fn enter(state: &Arc<ConnState>) -> Active {
        state.active.fetch_add(1, Ordering::SeqCst);
        state.head_since.store(NEVER, Ordering::SeqCst);
        state.changed.notify_one();
        Active(state.clone())
    }
}

impl Drop for Active {
    fn drop(&mut self) {
        let s = &self.0;
        s.idle_since.store(s.now_ms(), Ordering::SeqCst);
        if s.active.fetch_sub(1, Ordering::SeqCst) == 1 {
            s.changed.notify_one();
        }
    }
}

/// A response body that keeps its request [`Active`] until it ends.
struct TrackedBody {
    inner: Body,
    _active: Active,
}

impl HttpBody for TrackedBody {
    type Data = axum::body::Bytes;
    type Error = axum::Error;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Self::Data>, Self::Error>>> {
        Pin::new(&mut self.get_mut().inner).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

/// The socket, telling [`ConnState`] when bytes come in.
struct WatchedIo {
    inner: TcpStream,
    state: Arc<ConnState>,
}

impl AsyncRead for WatchedIo {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let before = buf.filled().len();
        let r = Pin::new(&mut this.inner).poll_read(cx, buf);
        if matches!(r, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            this.state.on_read();
        }
        r
    }
}

impl AsyncWrite for WatchedIo {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().inner).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().inner).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

/// Accepts connections on `listener` and serves `app` on each until
/// `signal`, then stops accepting, lets open requests finish for at most
/// [`super::SHUTDOWN_GRACE`] and closes what is left.
pub(super) async fn serve_connections(
    app: Router,
    cfg: &ServerConfig,
    listener: TcpListener,
    signal: impl Future<Output = ()> + Send,
) {
    let timeouts = Timeouts {
        header_read: Duration::from_secs(cfg.header_read_timeout_s),
        idle: Duration::from_secs(cfg.idle_timeout_s),
    };
    let slots = Arc::new(Semaphore::new(cfg.max_connections.max(1)));
    let (stop_tx, stop_rx) = watch::channel(false);
    let mut conns = JoinSet::new();
    let mut signal = pin!(signal);
    loop {
        while conns.try_join_next().is_some() {}
        let slot = tokio::select! {
            _ = &mut signal => break,
            s = slots.clone().acquire_owned() => s.expect("the connection semaphore is never closed"),
        };
        let tcp = tokio::select! {
            _ = &mut signal => break,
            r = listener.accept() => match r {
                Ok((tcp, _)) => tcp,
                Err(e) if is_connection_error(&e) => continue,
                Err(e) => {
                    // e.g. too many open files: wait instead of spinning.
                    tracing::error!(error = %e, "accepting a connection failed");
                    tokio::time::sleep(Duration::from_secs(1)).await;
                    continue;
                }
            },
        };
        let _ = tcp.set_nodelay(true);
        let app = app.clone();
        let stop = stop_rx.clone();
        conns.spawn(async move {
            serve_connection(tcp, app, timeouts, stop).await;
            drop(slot);
        });
    }
    tracing::info!(
        connections = conns.len(),
        "no longer accepting connections; draining open requests"
    );
    drop(listener);
    let _ = stop_tx.send(true);
    let drained = tokio::time::timeout(super::SHUTDOWN_GRACE, async {
        while conns.join_next().await.is_some() {}
    })
    .await;
    if drained.is_err() {
        tracing::warn!(
            connections = conns.len(),
            grace_s = super::SHUTDOWN_GRACE.as_secs(),
            "requests still open after the grace period: closing their connections"
        );
        conns.shutdown().await;
    }
}

fn is_connection_error(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused
            | io::ErrorKind::ConnectionAborted
            | io::ErrorKind::ConnectionReset
    )
}

async fn serve_connection(
    tcp: TcpStream,
    app: Router,
    timeouts: Timeouts,
    mut stop: watch::Receiver<bool>,
) {
    let state = Arc::new(ConnState::new());
    let io = TokioIo::new(WatchedIo {
        inner: tcp,
        state: state.clone(),
    });
    let svc_state = state.clone();
    let svc = hyper::service::service_fn(move |req: hyper::Request<Incoming>| {
        let active = Active::enter(&svc_state);
        let app = app.clone();
        async move {
            let res = app.oneshot(req.map(Body::new)).await;
            res.map(|r| {
                r.map(|inner| TrackedBody {
                    inner,
                    _active: active,
                })
            })
        }
    });
    let mut builder = hyper::server::conn::http1::Builder::new();
    // The watchdog times heads out; hyper's own timer would also close idle
    // keep-alive connections after the header timeout.
    builder.keep_alive(true).header_read_timeout(None);
    let mut conn = pin!(builder.serve_connection(io, svc));
    let mut expired = pin!(state.expired(timeouts));
    let mut draining = false;
    loop {
        tokio::select! {
            r = conn.as_mut() => {
                if let Err(e) = r {
                    tracing::debug!(error = %e, "connection ended with an error");
                }
                return;
            }
            _ = &mut expired => {
                tracing::debug!("closing a connection that timed out (header read or idle)");
                return;
            }
            _ = stop.wait_for(|s| *s), if !draining => {
                draining = true;
                conn.as_mut().graceful_shutdown();
                if state.active.load(Ordering::SeqCst) == 0 {
                    // Idle or part of a head only: nothing to finish.
                    return;
                }
            }
        }
    }
}
