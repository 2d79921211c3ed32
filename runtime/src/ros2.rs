//! A ROS 2 node on a Zenoh session, in rmw_zenoh's wire format (the names
//! are `haptic_proto::ros2::rmw`'s): the node's liveliness token, and
//! publishers that declare their own token and put every sample with its
//! attachment. The node and the gateway both speak through it.

use haptic_proto::ros2::{self, rmw};
use std::sync::atomic::{AtomicI64, AtomicU32, Ordering};
use zenoh::Session;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Publisher;
use zenoh_ext::{AdvancedPublisher, AdvancedPublisherBuilderExt, CacheConfig};

/// A ROS 2 node: its name, namespace and domain, and its token.
pub struct RosNode {
    session: Session,
    domain_id: u32,
    zid: String,
    namespace: String,
    name: String,
    next_entity: AtomicU32,
    _token: LivelinessToken,
}

impl std::fmt::Debug for RosNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosNode")
            .field("namespace", &self.namespace)
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

/// A session with timestamping on, as an advanced (transient-local)
/// publisher needs: set before the session opens.
pub fn enable_timestamping(config: &mut zenoh::Config) -> zenoh::Result<()> {
    config.insert_json5("timestamping/enabled", "true")
}

/// A publisher's GID: any 16 bytes unique to it (rmw_zenoh hashes its
/// token too).
fn gid(token: &str) -> [u8; 16] {
    use sha2::Digest;
    let d = sha2::Sha256::digest(token.as_bytes());
    let mut g = [0u8; 16];
    g.copy_from_slice(&d[..16]);
    g
}

impl RosNode {
    pub async fn declare(
        session: &Session,
        domain_id: u32,
        namespace: &str,
        name: &str,
    ) -> zenoh::Result<RosNode> {
        let zid = session.zid().to_string();
        let token = session
            .liveliness()
            .declare_token(rmw::node_token(domain_id, &zid, 0, namespace, name))
            .await?;
        Ok(RosNode {
            session: session.clone(),
            domain_id,
            zid,
            namespace: namespace.to_owned(),
            name: name.to_owned(),
            next_entity: AtomicU32::new(1),
            _token: token,
        })
    }

    fn endpoint_token(
        &self,
        kind: rmw::Endpoint,
        topic: &str,
        type_name: &str,
        qos: rmw::Qos,
    ) -> String {
        rmw::endpoint_token(
            kind,
            self.domain_id,
            &self.zid,
            0,
            self.next_entity.fetch_add(1, Ordering::Relaxed),
            &self.namespace,
            &self.name,
            topic,
            type_name,
            &ros2::type_hash(type_name),
            qos,
        )
    }

    /// A publisher on `topic` (a fully qualified ROS name) of `type_name`,
    /// with rmw_zenoh's own Zenoh settings for a reliable keep-last topic:
    /// default priority, not express, dropped rather than blocking when
    /// the link is congested -- a slow ROS link never holds up haptic's
    /// own messages, and never competes with them for the real-time lane
    /// (the node's emergency goes out there, on its own key, first).
    /// Transient local keeps the last `qos.depth` samples for late
    /// subscribers (an advanced publisher: the session needs
    /// [`enable_timestamping`]).
    pub async fn publisher(
        &self,
        topic: &str,
        type_name: &str,
        qos: rmw::Qos,
    ) -> zenoh::Result<RosPublisher> {
        let key = rmw::data_key(
            self.domain_id,
            topic,
            type_name,
            &ros2::type_hash(type_name),
        );
        let congestion = zenoh::qos::CongestionControl::Drop;
        let put = if qos.transient_local {
            Put::Latched(
                self.session
                    .declare_publisher(key)
                    .congestion_control(congestion)
                    .cache(CacheConfig::default().max_samples(qos.depth as usize))
                    .publisher_detection()
                    .await?,
            )
        } else {
            Put::Plain(
                self.session
                    .declare_publisher(key)
                    .congestion_control(congestion)
                    .await?,
            )
        };
        let token = self.endpoint_token(rmw::Endpoint::Publisher, topic, type_name, qos);
        let liveliness = self
            .session
            .liveliness()
            .declare_token(token.clone())
            .await?;
        Ok(RosPublisher {
            put,
            gid: gid(&token),
            seq: AtomicI64::new(0),
            topic: topic.to_owned(),
            _token: liveliness,
        })
    }

    /// A subscription's token (the subscriber itself is the caller's, on
    /// [`RosNode::data_key`]): the ROS graph lists it.
    pub async fn subscription_token(
        &self,
        topic: &str,
        type_name: &str,
        qos: rmw::Qos,
    ) -> zenoh::Result<LivelinessToken> {
        let token = self.endpoint_token(rmw::Endpoint::Subscription, topic, type_name, qos);
        self.session.liveliness().declare_token(token).await
    }

    /// The key the samples of `topic` are on.
    pub fn data_key(&self, topic: &str, type_name: &str) -> String {
        rmw::data_key(
            self.domain_id,
            topic,
            type_name,
            &ros2::type_hash(type_name),
        )
    }
}

enum Put {
    Plain(Publisher<'static>),
    Latched(AdvancedPublisher<'static>),
}

/// One topic's publisher.
pub struct RosPublisher {
    put: Put,
    gid: [u8; 16],
    seq: AtomicI64,
    topic: String,
    _token: LivelinessToken,
}

impl std::fmt::Debug for RosPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosPublisher")
            .field("topic", &self.topic)
            .finish_non_exhaustive()
    }
}

impl RosPublisher {
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Puts one CDR message, with its attachment (sequence number from 1,
    /// the wall clock, the GID).
    pub async fn put(&self, cdr: Vec<u8>) -> zenoh::Result<()> {
        let seq = self.seq.fetch_add(1, Ordering::Relaxed) + 1;
        let now_ns = (crate::wall_clock_s() * 1e9) as i64;
        let attachment = rmw::attachment(seq, now_ns, &self.gid).to_vec();
        match &self.put {
            Put::Plain(p) => p.put(cdr).attachment(attachment).await,
            Put::Latched(p) => p.put(cdr).attachment(attachment).await,
        }
    }
}
