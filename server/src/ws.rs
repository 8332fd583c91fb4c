//! `GET /ws`: the live stream (docs/websocket.md).
//!
//! Per client: `hello` first, then `frames` batches from the client's hub queue (decimated
//! to its `subscribe` rate), and the low-rate `health`, `train`, `recording` and `error`
//! messages. A send that does not complete within [`SEND_TIMEOUT`] (a client that stopped
//! reading) ends the connection; until then the client's queue keeps dropping its oldest
//! frames, so nobody else notices.

use std::sync::Arc;
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::response::Response;
use gaitcast_wire::{ClientMsg, Frame, ServerMsg, WIRE_VERSION};
use tokio::sync::broadcast::error::RecvError;

use crate::hub::{ClientQueue, Decimator};
use crate::state::AppState;

/// A client that has not taken a message for this long is disconnected.
pub const SEND_TIMEOUT: Duration = Duration::from_secs(5);

/// How long a closing client gets to receive our close reply.
const CLOSE_DRAIN: Duration = Duration::from_secs(1);

pub async fn handler(State(state): State<AppState>, upgrade: WebSocketUpgrade) -> Response {
    upgrade.on_upgrade(move |socket| async move {
        if let Err(reason) = client_loop(socket, state).await {
            tracing::debug!(%reason, "websocket client ended");
        }
    })
}

/// The `hello` message for a new client.
pub fn hello(state: &AppState) -> ServerMsg {
    let model = state.models.active();
    ServerMsg::Hello {
        v: WIRE_VERSION,
        server_version: env!("CARGO_PKG_VERSION").to_string(),
        frame_rate_hz: gaitcast_wire::FRAME_RATE_HZ,
        active_model_id: model.as_ref().map(|m| m.id().to_string()),
        force_channels: model
            .map(|m| m.controlled_names().to_vec())
            .unwrap_or_default(),
    }
}

async fn send(socket: &mut WebSocket, msg: &ServerMsg) -> Result<(), String> {
    let text =
        serde_json::to_string(msg).map_err(|e| format!("could not serialise {msg:?}: {e}"))?;
    match tokio::time::timeout(SEND_TIMEOUT, socket.send(Message::Text(text.into()))).await {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => Err(format!("send failed: {e}")),
        Err(_) => Err(format!("client took no message for {SEND_TIMEOUT:?}")),
    }
}

async fn client_loop(mut socket: WebSocket, state: AppState) -> Result<(), String> {
    let (queue, mut events) = state.hub.subscribe();
    send(&mut socket, &hello(&state)).await?;
    let batch = Duration::from_millis(state.config.batch_ms);
    let mut decimator = Decimator::new(gaitcast_wire::FRAME_RATE_HZ);
    loop {
        tokio::select! {
            () = queue.wait() => {
                if !batch.is_zero() {
                    tokio::time::sleep(batch).await;
                }
                if let Some(msg) = frames_message(&queue, &mut decimator) {
                    send(&mut socket, &msg).await?;
                }
            }
            event = events.recv() => match event {
                Ok(msg) => send(&mut socket, &msg).await?,
                Err(RecvError::Lagged(_)) => {}
                Err(RecvError::Closed) => return Err("server shutting down".into()),
            },
            incoming = socket.recv() => match incoming {
                None => return Err("client closed".into()),
                Some(Err(e)) => return Err(format!("receive failed: {e}")),
                Some(Ok(Message::Text(text))) => {
                    if let Some(reply) = on_client_text(&text, &mut decimator) {
                        send(&mut socket, &reply).await?;
                    }
                }
                Some(Ok(Message::Close(_))) => {
                    // tungstenite queued the close reply when it read the client's Close; keep
                    // polling the socket (bounded) so the reply is flushed and the stream ends,
                    // instead of dropping the TCP connection under the client.
                    let _drained = tokio::time::timeout(CLOSE_DRAIN, async {
                        while let Some(Ok(_)) = socket.recv().await {}
                    })
                    .await;
                    return Err("client closed".into());
                }
                Some(Ok(_)) => {}
            },
        }
    }
}

/// Drains the client's queue into one `frames` message (None when there is nothing to say).
fn frames_message(queue: &Arc<ClientQueue>, decimator: &mut Decimator) -> Option<ServerMsg> {
    let (frames, dropped) = queue.drain();
    let sent_ms = gaitcast_wire::now_ms();
    let frames: Vec<Frame> = frames
        .iter()
        .filter(|f| decimator.keep(f.t_ms))
        .map(|f| Frame {
            sent_ms,
            ..Frame::clone(f)
        })
        .collect();
    (!frames.is_empty() || dropped > 0).then_some(ServerMsg::Frames {
        v: WIRE_VERSION,
        frames,
        dropped,
    })
}

/// Handles a client message; returns an `error` message for the client when it was bad.
fn on_client_text(text: &str, decimator: &mut Decimator) -> Option<ServerMsg> {
    match serde_json::from_str::<ClientMsg>(text) {
        Ok(ClientMsg::Subscribe { v, .. }) | Ok(ClientMsg::Ping { v, .. }) if v != WIRE_VERSION => {
            Some(ServerMsg::Error {
                v: WIRE_VERSION,
                message: format!("message has wire version {v}; this server speaks {WIRE_VERSION}"),
            })
        }
        Ok(ClientMsg::Subscribe { max_rate_hz, .. }) => {
            decimator.set_rate(max_rate_hz);
            None
        }
        Ok(ClientMsg::Ping { .. }) => None,
        Err(e) => Some(ServerMsg::Error {
            v: WIRE_VERSION,
            message: format!(
                "could not read client message at line {}, column {}: {e}",
                e.line(),
                e.column()
            ),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_client_messages_get_an_error_and_subscribe_sets_the_rate() {
        let mut d = Decimator::new(100.0);
        assert!(matches!(
            on_client_text("{\"type\":\"nope\"}", &mut d),
            Some(ServerMsg::Error { .. })
        ));
        assert!(matches!(
            on_client_text(
                "{\"type\":\"subscribe\",\"v\":99,\"max_rate_hz\":10}",
                &mut d
            ),
            Some(ServerMsg::Error { .. })
        ));
        assert!(on_client_text(
            "{\"type\":\"subscribe\",\"v\":1,\"max_rate_hz\":10}",
            &mut d
        )
        .is_none());
        let kept = (0..100).filter(|i| d.keep(f64::from(*i) * 10.0)).count();
        assert_eq!(kept, 10);
    }
}
