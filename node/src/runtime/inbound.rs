//! What the node receives: goals, virtual touches and external sensor
//! samples (subscribers), its gateways' liveliness, and the state, reset
//! and configuration queries. Each payload is decoded once here, into a
//! [`LoopInput`] for the sensing loop or into the answer of a query; what
//! cannot be decoded is refused with the reason (queries) or logged and
//! dropped (puts), and never reaches the loop.

use super::sensing::{LoopInput, Shared};
use haptic_proto::keys::{self, Leaf};
use haptic_proto::msg::{self, Deadline, NodeConfigDoc, Reply};
use haptic_proto::touch::{MAX_TOUCHES_PER_S, TouchRate};
use haptic_runtime::{Throttle, wall_clock_s, warn_throttled};
use std::sync::{Arc, Mutex, mpsc as std_mpsc};
use std::time::Duration;
use tokio::sync::oneshot;
use zenoh::Session;
use zenoh::bytes::Encoding;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::query::{Query, Queryable};
use zenoh::sample::{Sample, SampleKind};

/// The sensing loop's input queue: inputs beyond it are refused (a flood
/// of touches or samples cannot delay a tick).
pub const INPUT_QUEUE: usize = 256;

/// How long a query waits for the sensing loop's answer (the loop answers
/// within a tick; this bounds a stalled one).
const LOOP_ANSWER: Duration = Duration::from_secs(1);

/// The node's subscribers and queryables.
#[derive(Debug)]
pub struct Inputs {
    goal: Subscriber<FifoChannelHandler<Sample>>,
    touch: Subscriber<FifoChannelHandler<Sample>>,
    sensors: Subscriber<FifoChannelHandler<Sample>>,
    gateways: Subscriber<FifoChannelHandler<Sample>>,
    heartbeats: Subscriber<FifoChannelHandler<Sample>>,
    state: Queryable<FifoChannelHandler<Query>>,
    config: Queryable<FifoChannelHandler<Query>>,
    reset: Queryable<FifoChannelHandler<Query>>,
}

impl Inputs {
    /// Declares everything robot `robot` receives.
    pub async fn declare(session: &Session, robot: &str) -> zenoh::Result<Inputs> {
        Ok(Inputs {
            goal: session.declare_subscriber(Leaf::Goal.of(robot)).await?,
            touch: session.declare_subscriber(Leaf::Touch.of(robot)).await?,
            sensors: session.declare_subscriber(Leaf::Sensors.of(robot)).await?,
            gateways: session
                .liveliness()
                .declare_subscriber(keys::all_gateways_alive())
                .history(true)
                .await?,
            heartbeats: session
                .declare_subscriber(keys::all_gateway_heartbeats())
                .await?,
            state: session.declare_queryable(Leaf::State.of(robot)).await?,
            config: session.declare_queryable(Leaf::Config.of(robot)).await?,
            reset: session.declare_queryable(Leaf::Reset.of(robot)).await?,
        })
    }

    /// Forwards inputs to the loop and answers queries, until the session
    /// closes.
    pub async fn serve(
        self,
        robot: String,
        loop_tx: std_mpsc::SyncSender<LoopInput>,
        shared: Arc<Mutex<Shared>>,
    ) {
        // One throttled warning line per kind of input refused.
        let refused: [Throttle; 4] = Default::default();
        let forward =
            |input: Result<LoopInput, msg::DecodeError>, kind: usize, what: &str| match input {
                Ok(i) => match loop_tx.try_send(i) {
                    Ok(()) | Err(std_mpsc::TrySendError::Disconnected(_)) => {}
                    Err(std_mpsc::TrySendError::Full(_)) => warn_throttled!(
                        refused[kind],
                        "{what} refused: the sensing loop's input queue is full ({INPUT_QUEUE})"
                    ),
                },
                Err(e) => warn_throttled!(refused[kind], "{what} refused: {e}"),
            };
        let mut touches = TouchRate::default();
        loop {
            tokio::select! {
                Ok(s) = self.goal.recv_async() => forward(
                    goal(&s.payload().to_bytes()),
                    0,
                    "goal",
                ),
                Ok(s) = self.touch.recv_async() => {
                    let t = if touches.admit(wall_clock_s()) {
                        touch(&s.payload().to_bytes())
                    } else {
                        Err(msg::DecodeError(format!(
                            "more than {MAX_TOUCHES_PER_S} touches in the last second"
                        )))
                    };
                    forward(t, 1, "virtual touch");
                }
                Ok(s) = self.sensors.recv_async() => {
                    match msg::decode::<msg::SensorSample>(&s.payload().to_bytes()) {
                        Ok(t) => forward(
                            Ok(LoopInput::Sensors {
                                readings: t.readings,
                                stamp_s: t.stamp_s,
                            }),
                            2,
                            "sensor sample",
                        ),
                        Err(e) => {
                            // The loop hears of it too: if the sensor then
                            // counts as silent, its stop names this cause.
                            let _ = loop_tx.try_send(LoopInput::SensorsRefused(e.0.clone()));
                            forward(Err(e), 3, "sensor sample");
                        }
                    }
                }
                Ok(s) = self.gateways.recv_async() => {
                    if let Some(id) = keys::gateway_of(s.key_expr().as_str()) {
                        let alive = s.kind() == SampleKind::Put;
                        tracing::info!(gateway = id, alive, "gateway presence");
                        // Presence must not be lost: waits for room (the
                        // loop drains the queue every tick) without blocking
                        // the async worker.
                        let mut input = LoopInput::Gateway { id: id.to_owned(), alive };
                        while let Err(std_mpsc::TrySendError::Full(back)) = loop_tx.try_send(input) {
                            input = back;
                            tokio::time::sleep(Duration::from_millis(1)).await;
                        }
                    }
                }
                Ok(s) = self.heartbeats.recv_async() => {
                    let key = s.key_expr().as_str();
                    if let Some(id) = keys::gateway_of_heartbeat(key)
                        && let Ok(beat) = msg::decode::<msg::Heartbeat>(&s.payload().to_bytes())
                    {
                        // Dropped when the queue is full: the next one
                        // comes 50 ms later, well within the deadman.
                        let _ = loop_tx.try_send(LoopInput::Heartbeat {
                            id: id.to_owned(),
                            epoch: beat.epoch,
                        });
                    }
                }
                Ok(q) = self.state.recv_async() => {
                    let state = shared.lock().map(|s| s.state.clone()).ok();
                    if let Some(state) = state {
                        reply(&q, msg::encode(&state)).await;
                    }
                }
                Ok(q) = self.config.recv_async() => {
                    match q.payload() {
                        None => {
                            let config = shared.lock().map(|s| s.config.sensing()).ok();
                            if let Some(config) = config {
                                let doc = NodeConfigDoc {
                                    header: msg::Header::new(&robot, 0, wall_clock_s()),
                                    config,
                                };
                                reply(&q, msg::encode(&doc)).await;
                            }
                        }
                        Some(p) => {
                            let r = configure(&p.to_bytes(), &loop_tx).await;
                            reply(&q, msg::encode(&r)).await;
                        }
                    }
                }
                Ok(q) = self.reset.recv_async() => {
                    let r = match q.payload() {
                        None => Reply::refused("a reset needs a ResetRequest payload"),
                        Some(p) => reset(&p.to_bytes(), &loop_tx).await,
                    };
                    reply(&q, msg::encode(&r)).await;
                }
                else => break,
            }
        }
    }
}

/// A goal, decoded, with its expiry on this node's clock.
fn goal(bytes: &[u8]) -> Result<LoopInput, msg::DecodeError> {
    let goal = msg::decode::<msg::Goal>(bytes)?;
    let expires_s = expiry(goal.deadline);
    Ok(LoopInput::Goal { goal, expires_s })
}

/// A virtual touch, decoded and checked against its documented ranges.
fn touch(bytes: &[u8]) -> Result<LoopInput, msg::DecodeError> {
    Ok(LoopInput::Touch(msg::decode::<msg::TouchRequest>(bytes)?))
}

async fn reply(q: &Query, bytes: Result<Vec<u8>, msg::EncodeError>) {
    match bytes {
        Ok(b) => {
            if let Err(e) = q
                .reply(q.key_expr().clone(), b)
                .encoding(Encoding::APPLICATION_JSON)
                .await
            {
                tracing::warn!("answering a query on {}: {e}", q.key_expr());
            }
        }
        Err(e) => tracing::error!("{e}"),
    }
}

/// When a request expires on this node's clock (its deadline's range was
/// checked by `decode`).
fn expiry(deadline: Option<Deadline>) -> Option<f64> {
    deadline.map(|d| d.expires_s(wall_clock_s()))
}

/// Asks the loop and waits for its answer.
async fn ask(
    loop_tx: &std_mpsc::SyncSender<LoopInput>,
    make: impl FnOnce(oneshot::Sender<Reply>) -> LoopInput,
) -> Reply {
    let (tx, rx) = oneshot::channel();
    match loop_tx.try_send(make(tx)) {
        Ok(()) => {}
        Err(std_mpsc::TrySendError::Full(_)) => {
            return Reply::refused(format!(
                "the node is busy: the sensing loop's input queue is full ({INPUT_QUEUE}); try again"
            ));
        }
        Err(std_mpsc::TrySendError::Disconnected(_)) => {
            return Reply::refused("the sensing loop has stopped");
        }
    }
    match tokio::time::timeout(LOOP_ANSWER, rx).await {
        Ok(Ok(r)) => r,
        _ => Reply::refused("the sensing loop did not answer"),
    }
}

/// A reset request, decoded and handed to the loop.
async fn reset(bytes: &[u8], loop_tx: &std_mpsc::SyncSender<LoopInput>) -> Reply {
    let request = match msg::decode::<msg::ResetRequest>(bytes) {
        Ok(r) => r,
        Err(e) => return Reply::refused(e.to_string()),
    };
    let expires_s = expiry(request.deadline);
    let by = request.by.clone();
    let r = ask(loop_tx, |reply| LoopInput::Reset {
        request,
        expires_s,
        reply,
    })
    .await;
    tracing::info!(by = %by, accepted = r.accepted, reason = ?r.reason, "reset request");
    r
}

/// A configuration update, decoded and handed to the loop.
async fn configure(bytes: &[u8], loop_tx: &std_mpsc::SyncSender<LoopInput>) -> Reply {
    let update = match msg::decode::<msg::ConfigUpdate>(bytes) {
        Ok(u) => u,
        Err(e) => return Reply::refused(e.to_string()),
    };
    let expires_s = expiry(update.deadline);
    let by = update.by;
    let r = ask(loop_tx, |reply| LoopInput::Config {
        fence: update.fence,
        sensing: Box::new(update.config),
        version: update.version,
        expires_s,
        reply,
    })
    .await;
    tracing::info!(by = %by, accepted = r.accepted, reason = ?r.reason, "configuration update");
    r
}
