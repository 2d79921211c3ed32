//! Server-Sent Events for many clients at once.
//!
//! Each message is formatted once into a [`Frame`] that every client's
//! stream shares (a reference count, no copy); a client's stream hands
//! every frame already waiting to the socket in one write (`Coalesce`);
//! and the keep-alive comment is one broadcast every [`KEEP_ALIVE`] for all
//! clients, not a timer per client reset at every event. With a thousand
//! clients these were the stream's largest costs.

use axum::body::{Body, Bytes};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use std::convert::Infallible;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::sync::{broadcast, watch};
use tokio_stream::wrappers::{BroadcastStream, WatchStream};
use tokio_stream::{Stream, StreamExt};

/// How often every stream gets a comment line, so that proxies and clients
/// see a quiet connection is still alive.
pub const KEEP_ALIVE: Duration = Duration::from_secs(15);

/// At most this many bytes go to one client's socket in one write.
const WRITE_MAX: usize = 64 * 1024;

/// One Server-Sent-Events message, formatted once.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The `id:` of a stored event; `None` when the message is not stored.
    pub id: Option<i64>,
    /// The robot it is about, for streams that follow one robot.
    pub robot: Option<Arc<str>>,
    /// The whole message, blank line included.
    pub bytes: Bytes,
}

impl Frame {
    /// A message with an `event:` name and one `data:` line. `data` is
    /// compact JSON, which never holds a line break.
    pub fn new(id: Option<i64>, robot: Option<&str>, event: &str, data: &str) -> Frame {
        let mut s = String::with_capacity(data.len() + event.len() + 32);
        if let Some(id) = id {
            s.push_str("id: ");
            s.push_str(&id.to_string());
            s.push('\n');
        }
        s.push_str("event: ");
        s.push_str(event);
        s.push_str("\ndata: ");
        s.push_str(data);
        s.push_str("\n\n");
        Frame {
            id,
            robot: robot.map(Into::into),
            bytes: s.into(),
        }
    }

    /// The keep-alive comment; every stream passes it on.
    pub fn keep_alive() -> Frame {
        Frame {
            id: None,
            robot: None,
            bytes: Bytes::from_static(b": keep-alive\n\n"),
        }
    }

    fn is_keep_alive(&self) -> bool {
        self.id.is_none() && self.robot.is_none()
    }
}

/// Told to a client that fell behind by more than the channel holds.
const LAGGED: &[u8] = b"event: lagged\ndata: {}\n\n";

/// Sends the keep-alive comment on every channel, every [`KEEP_ALIVE`].
pub async fn keep_alive(channels: Vec<broadcast::Sender<Frame>>) {
    let mut tick = tokio::time::interval_at(tokio::time::Instant::now() + KEEP_ALIVE, KEEP_ALIVE);
    loop {
        tick.tick().await;
        for c in &channels {
            let _ = c.send(Frame::keep_alive());
        }
    }
}

/// What ends a client's stream, besides the client going: the gateway
/// closing, and the token it was opened with taken away (a token removed
/// from the tokens file, or replaced: `runtime::tokens`).
#[derive(Debug, Clone)]
pub struct Ends {
    pub closing: watch::Receiver<bool>,
    /// The people now, and the key the stream was opened with (none for a
    /// stream opened without a token).
    pub access: Option<(
        watch::Receiver<Arc<crate::people::People>>,
        crate::people::Key,
    )>,
}

impl Ends {
    /// Resolves when a stream opened now must end: the gateway closing, or
    /// its token taken away (for what is not an event stream: the Foxglove
    /// view's WebSocket, `http::foxglove`).
    pub async fn reached(self) {
        let Ends {
            mut closing,
            access,
        } = self;
        let revoked = async move {
            match access {
                Some((mut people, key)) => {
                    let _ = people.wait_for(|p| !p.holds(&key)).await;
                }
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            _ = closing.wait_for(|c| *c) => {}
            () = revoked => {}
        }
    }
}

/// A client's stream: `first` (a backlog, say), then the channel's frames
/// that `keep` accepts (and every keep-alive), until `ends` says so.
/// A client that lags is told so and goes on with what is still there.
pub fn follow(
    first: Vec<Bytes>,
    rx: broadcast::Receiver<Frame>,
    ends: Ends,
    mut keep: impl FnMut(&Frame) -> bool + Send + 'static,
) -> impl Stream<Item = Bytes> + Send + Unpin + 'static {
    let live = BroadcastStream::new(rx).filter_map(move |r| match r {
        Ok(f) if f.is_keep_alive() || keep(&f) => Some(Some(f.bytes)),
        Ok(_) => None,
        Err(_) => Some(Some(Bytes::from_static(LAGGED))),
    });
    // The stream ends when the gateway closes, so that shutting down does
    // not wait on clients that would listen forever.
    let closing = WatchStream::new(ends.closing).filter(|c| *c).map(|_| None);
    // A revoked token's stream ends at the next change of the people.
    let revoked: Pin<Box<dyn Stream<Item = Option<Bytes>> + Send>> = match ends.access {
        Some((people, key)) => Box::pin(
            WatchStream::new(people)
                .filter(move |p| !p.holds(&key))
                .map(|_| None),
        ),
        None => Box::pin(tokio_stream::pending()),
    };
    let frames = tokio_stream::iter(first.into_iter().map(Some))
        .chain(live)
        .merge(closing)
        .merge(revoked)
        .map_while(|f| f);
    Coalesce {
        inner: Box::pin(frames),
        ended: false,
    }
}

/// For a client further behind than one backlog: `first`, then `lagged`,
/// and the end (it resumes with `Last-Event-ID` from the last id it got),
/// so that nothing between the backlog and the live stream is skipped.
pub fn behind(first: Vec<Bytes>) -> impl Stream<Item = Bytes> + Send + Unpin + 'static {
    let frames = tokio_stream::iter(
        first
            .into_iter()
            .chain(std::iter::once(Bytes::from_static(LAGGED)))
            .map(Some),
    )
    .map_while(|f| f);
    Coalesce {
        inner: Box::pin(frames),
        ended: false,
    }
}

/// The `text/event-stream` response of a stream of messages.
pub fn response(frames: impl Stream<Item = Bytes> + Send + 'static) -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/event-stream"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        Body::from_stream(frames.map(Ok::<_, Infallible>)),
    )
        .into_response()
}

/// Every message the inner stream has ready, as one chunk: one socket write
/// for a burst instead of one per message.
struct Coalesce<S> {
    inner: Pin<Box<S>>,
    /// The inner stream ended: it is not polled again.
    ended: bool,
}

impl<S: Stream<Item = Bytes>> Stream for Coalesce<S> {
    type Item = Bytes;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Bytes>> {
        let mut parts: Vec<Bytes> = Vec::new();
        let mut len = 0;
        while len < WRITE_MAX && !self.ended {
            match self.inner.as_mut().poll_next(cx) {
                Poll::Ready(Some(b)) => {
                    len += b.len();
                    parts.push(b);
                }
                Poll::Ready(None) => self.ended = true,
                Poll::Pending => break,
            }
        }
        match parts.len() {
            0 if self.ended => Poll::Ready(None),
            0 => Poll::Pending,
            1 => Poll::Ready(parts.pop()),
            _ => Poll::Ready(Some(Bytes::from(parts.concat()))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn next(s: &mut (impl Stream<Item = Bytes> + Unpin)) -> Option<Bytes> {
        tokio::time::timeout(Duration::from_secs(5), s.next())
            .await
            .expect("a frame in time")
    }

    fn text(b: &Bytes) -> String {
        String::from_utf8_lossy(b).into_owned()
    }

    #[test]
    fn a_frame_is_one_well_formed_message() {
        let f = Frame::new(Some(7), Some("arm-a"), "command", r#"{"a":1}"#);
        assert_eq!(text(&f.bytes), "id: 7\nevent: command\ndata: {\"a\":1}\n\n");
        let f = Frame::new(None, Some("arm-a"), "sample", "{}");
        assert_eq!(text(&f.bytes), "event: sample\ndata: {}\n\n");
        assert!(!f.is_keep_alive());
        assert!(Frame::keep_alive().is_keep_alive());
    }

    #[tokio::test]
    async fn waiting_frames_go_out_in_one_chunk_in_order_and_lag_is_told() {
        let (tx, rx) = broadcast::channel(4);
        let (close_tx, close_rx) = watch::channel(false);
        let mut s = follow(
            vec![Bytes::from_static(b"backlog\n\n")],
            rx,
            Ends {
                closing: close_rx,
                access: None,
            },
            |f: &Frame| f.robot.as_deref() == Some("a"),
        );
        for (i, robot) in ["a", "b", "a"].into_iter().enumerate() {
            tx.send(Frame::new(Some(i as i64), Some(robot), "e", "{}"))
                .unwrap();
        }
        let chunk = next(&mut s).await.unwrap();
        assert_eq!(
            text(&chunk),
            "backlog\n\nid: 0\nevent: e\ndata: {}\n\nid: 2\nevent: e\ndata: {}\n\n"
        );
        // Six frames into a channel of four: the client is told it lagged,
        // then gets the four still there (a keep-alive among them).
        for i in 3..8 {
            tx.send(Frame::new(Some(i), Some("a"), "e", "{}")).unwrap();
        }
        tx.send(Frame::keep_alive()).unwrap();
        let chunk = text(&next(&mut s).await.unwrap());
        assert!(chunk.starts_with("event: lagged\n"), "{chunk}");
        assert_eq!(chunk.matches("event: e\n").count(), 3, "{chunk}");
        assert!(chunk.ends_with(": keep-alive\n\n"), "{chunk}");
        close_tx.send(true).unwrap();
        assert_eq!(next(&mut s).await, None);
    }

    #[tokio::test]
    async fn a_stream_ends_when_the_token_it_was_opened_with_is_taken_away() {
        use crate::people::{Key, People};
        use haptic_proto::api::Role;
        let (tx, rx) = broadcast::channel(4);
        let (_close_tx, close_rx) = watch::channel(false);
        let both = People::none()
            .with_token("alice-token", "alice", Role::Operator)
            .with_token("bob-token", "bob", Role::Viewer);
        let (people_tx, people_rx) = watch::channel(Arc::new(both.clone()));
        let ends = |token| Ends {
            closing: close_rx.clone(),
            access: Some((people_rx.clone(), Key::of(token))),
        };
        let mut alice = follow(Vec::new(), tx.subscribe(), ends("alice-token"), |_| true);
        let mut bob = follow(Vec::new(), rx, ends("bob-token"), |_| true);
        tx.send(Frame::new(Some(1), None, "e", "{}")).unwrap();
        assert!(next(&mut alice).await.is_some());
        assert!(next(&mut bob).await.is_some());
        // Alice's token is taken away: her stream ends, bob's goes on.
        people_tx.send_replace(Arc::new(People::none().with_token(
            "bob-token",
            "bob",
            Role::Viewer,
        )));
        assert_eq!(next(&mut alice).await, None);
        tx.send(Frame::new(Some(2), None, "e", "{}")).unwrap();
        assert!(next(&mut bob).await.is_some());
    }
}
