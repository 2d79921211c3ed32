//! rmw_zenoh's wire conventions (the same in ROS 2 Jazzy, Kilted and
//! Rolling; rmw_zenoh `docs/design.md`, `liveliness_utils.cpp`,
//! `attachment_helpers.cpp`, `qos.cpp`): the data key of a topic, the
//! liveliness tokens that make a node and its publishers part of the ROS
//! graph, the QoS string in them, and the attachment every sample carries
//! (ROS subscribers drop samples without it).

/// Why a ROS name is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{name}` is not a ROS {what}: {why}")]
pub struct NameError {
    pub name: String,
    pub what: &'static str,
    pub why: &'static str,
}

/// Checks a fully qualified ROS name (a topic or a namespace): it starts
/// with `/`, its tokens are `[A-Za-z_][A-Za-z0-9_]*` separated by single
/// `/`, it does not end with `/` (the root namespace `/` excepted when
/// `root_ok`), at most 255 characters.
pub fn check_name(name: &str, what: &'static str, root_ok: bool) -> Result<(), NameError> {
    let bad = |why| NameError {
        name: name.to_owned(),
        what,
        why,
    };
    if name.len() > 255 {
        return Err(bad("longer than 255 characters"));
    }
    let Some(rest) = name.strip_prefix('/') else {
        return Err(bad("it must start with `/`"));
    };
    if rest.is_empty() {
        return if root_ok {
            Ok(())
        } else {
            Err(bad("it is empty"))
        };
    }
    for token in rest.split('/') {
        let mut chars = token.chars();
        match chars.next() {
            None => return Err(bad("empty tokens (`//`, or a `/` at the end)")),
            Some(c) if !(c.is_ascii_alphabetic() || c == '_') => {
                return Err(bad("each token starts with a letter or `_`"));
            }
            _ => {}
        }
        if !chars.all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(bad("only letters, digits, `_` and `/` are allowed"));
        }
    }
    Ok(())
}

/// `geometry_msgs/msg/WrenchStamped` -> `geometry_msgs::msg::dds_::WrenchStamped_`.
pub fn dds_type(type_name: &str) -> String {
    match type_name.rsplit_once('/') {
        Some((pkg_msg, ty)) => format!("{}::dds_::{ty}_", pkg_msg.replace('/', "::")),
        None => format!("{type_name}_"),
    }
}

/// The key samples of `topic` are put on:
/// `<domain>/<topic without its leading and trailing '/'>/<dds type>/<hash>`.
pub fn data_key(domain_id: u32, topic: &str, type_name: &str, type_hash: &str) -> String {
    format!(
        "{domain_id}/{}/{}/{type_hash}",
        topic.trim_matches('/'),
        dds_type(type_name)
    )
}

/// A name inside a liveliness token: every `/` becomes `%`, and an empty
/// one is `%`.
pub fn mangle(name: &str) -> String {
    if name.is_empty() {
        "%".into()
    } else {
        name.replace('/', "%")
    }
}

/// A topic's quality of service, as rmw_zenoh writes it in a token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub reliable: bool,
    pub transient_local: bool,
    /// KEEP_LAST depth.
    pub depth: u32,
}

impl Qos {
    /// `<rel>:<dur>:<hist>,<depth>:<deadline>:<lifespan>:<liveliness>`, a
    /// field left empty when it is rmw_zenoh's default (reliable,
    /// volatile, keep-last, infinite durations, automatic liveliness).
    pub fn token(&self) -> String {
        format!(
            "{}:{}:,{}:,:,:,,",
            if self.reliable { "" } else { "2" },
            if self.transient_local { "1" } else { "" },
            self.depth
        )
    }
}

/// The node's liveliness token: `ros2 node list` shows it.
pub fn node_token(domain_id: u32, zid: &str, node_id: u32, namespace: &str, node: &str) -> String {
    format!(
        "@ros2_lv/{domain_id}/{zid}/{node_id}/{node_id}/NN/%/{}/{node}",
        mangle(namespace)
    )
}

/// What a topic endpoint is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    Publisher,
    Subscription,
}

/// A publisher's or subscription's liveliness token: `ros2 topic list`
/// and `ros2 topic info` see it.
#[allow(clippy::too_many_arguments)]
pub fn endpoint_token(
    kind: Endpoint,
    domain_id: u32,
    zid: &str,
    node_id: u32,
    entity_id: u32,
    namespace: &str,
    node: &str,
    topic: &str,
    type_name: &str,
    type_hash: &str,
    qos: Qos,
) -> String {
    format!(
        "@ros2_lv/{domain_id}/{zid}/{node_id}/{entity_id}/{}/%/{}/{node}/{}/{}/{type_hash}/{}",
        match kind {
            Endpoint::Publisher => "MP",
            Endpoint::Subscription => "MS",
        },
        mangle(namespace),
        mangle(topic),
        dds_type(type_name),
        qos.token()
    )
}

/// The 33-byte attachment of every sample: the sequence number (from 1),
/// the source time in nanoseconds, and the publisher's 16-byte GID (as
/// zenoh-ext serializes the tuple: little-endian, the GID's length first).
pub fn attachment(seq: i64, source_time_ns: i64, gid: &[u8; 16]) -> [u8; 33] {
    let mut a = [0u8; 33];
    a[..8].copy_from_slice(&seq.to_le_bytes());
    a[8..16].copy_from_slice(&source_time_ns.to_le_bytes());
    a[16] = 16;
    a[17..].copy_from_slice(gid);
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    const WRENCH_HASH: &str =
        "RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77";

    #[test]
    fn keys_and_tokens_are_rmw_zenohs() {
        assert_eq!(
            data_key(
                0,
                "/haptic/robot_1/wrench",
                "geometry_msgs/msg/WrenchStamped",
                WRENCH_HASH
            ),
            format!(
                "0/haptic/robot_1/wrench/geometry_msgs::msg::dds_::WrenchStamped_/{WRENCH_HASH}"
            )
        );
        assert_eq!(
            node_token(0, "abc", 0, "", "haptic_bridge"),
            "@ros2_lv/0/abc/0/0/NN/%/%/haptic_bridge"
        );
        let qos = Qos {
            reliable: true,
            transient_local: false,
            depth: 10,
        };
        assert_eq!(
            endpoint_token(
                Endpoint::Publisher,
                0,
                "abc",
                0,
                1,
                "",
                "haptic_bridge",
                "/haptic/robot_1/wrench",
                "geometry_msgs/msg/WrenchStamped",
                WRENCH_HASH,
                qos
            ),
            format!(
                "@ros2_lv/0/abc/0/1/MP/%/%/haptic_bridge/%haptic%robot_1%wrench/geometry_msgs::msg::dds_::WrenchStamped_/{WRENCH_HASH}/::,10:,:,:,,"
            )
        );
        // The notes' examples: reliable depth 10, best effort depth 5.
        assert_eq!(qos.token(), "::,10:,:,:,,");
        let be = Qos {
            reliable: false,
            transient_local: false,
            depth: 5,
        };
        assert_eq!(be.token(), "2::,5:,:,:,,");
        let latched = Qos {
            reliable: true,
            transient_local: true,
            depth: 1,
        };
        assert_eq!(latched.token(), ":1:,1:,:,:,,");
    }

    #[test]
    fn the_attachment_is_33_bytes_in_order() {
        let a = attachment(1, 2, &[7; 16]);
        assert_eq!(a[..8], 1i64.to_le_bytes());
        assert_eq!(a[8..16], 2i64.to_le_bytes());
        assert_eq!(a[16], 16);
        assert_eq!(a[17..], [7; 16]);
    }

    #[test]
    fn ros_names_are_checked() {
        check_name("/haptic/robot_1", "namespace", false).unwrap();
        check_name("/", "namespace", true).unwrap();
        for (n, why) in [
            ("haptic", "start with `/`"),
            ("/haptic/robot-1", "only letters"),
            ("/haptic//x", "empty tokens"),
            ("/haptic/", "empty tokens"),
            ("/1abc", "starts with a letter"),
            ("/", "empty"),
        ] {
            let e = check_name(n, "topic", false).unwrap_err();
            assert!(e.to_string().contains(why), "{n}: {e}");
        }
    }
}
