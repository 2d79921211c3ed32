//! The ROS 2 side of a cell's access control: rmw_zenoh's keys of one
//! domain.

use super::Flow::{Egress, Ingress};
use super::Message::*;
use super::{AccessControl, Cell, Policy, RosCell, Subject, deny, rule};

/// The ROS 2 rules (rmw_zenoh's keys: data under `<domain>/`, the graph's
/// tokens under `@ros2_lv/<domain>/`, a transient-local publisher's cache
/// and liveliness under `<data key>/@adv/`, a verbatim chunk no `**`
/// crosses).
///
/// Zenoh's ACL applies a rule, allow or deny, only to keys it *includes*:
/// a deny rule stops a concrete key under `/haptic`, but not a wildcard
/// put such as `0/**`, which an allow rule of `0/**` includes. So the ROS
/// users' writes are bounded by [`RosCell::user_topics`] when it is given
/// (nothing they put can then reach a key outside it); the deny rule keeps
/// haptic's names out of it.
pub(super) fn rules(cell: &Cell, ros: &RosCell, acl: &mut AccessControl) {
    let AccessControl {
        rules,
        subjects,
        policies,
        ..
    } = acl;
    use haptic_proto::ros2::{default_namespace, rmw::mangle};
    let d = ros.domain_id;
    let domain = format!("{d}/**");
    let adv = format!("{d}/**/@adv/**");
    let graph = format!("@ros2_lv/{d}/**");
    // A name's data keys, and its graph tokens (node, publishers,
    // subscriptions: the node's namespace in the 8th chunk, a topic in the
    // 10th).
    let data = |name: &str| format!("{d}/{}/**", name.trim_matches('/'));
    let tokens = |ns: &str| format!("@ros2_lv/{d}/*/*/*/*/*/{}/**", mangle(ns));
    let haptic = "/haptic";
    let under_haptic = mangle("/haptic/");
    // What the ROS users may write: their topics (and services) when
    // listed, else the whole domain.
    let mut user_writes: Vec<String> = match ros.user_topics.is_empty() {
        true => vec![domain.clone(), adv.clone()],
        false => ros
            .user_topics
            .iter()
            .flat_map(|t| [data(t), format!("{}/@adv/**", data(t))])
            .collect(),
    };
    user_writes.push(graph.clone());
    rules.extend([
        // Readers: workstations, ROS users; robots read their arm's pose.
        rule(
            "ros2_in_subscribe",
            Ingress,
            &[DeclareSubscriber],
            vec![domain.clone(), adv.clone()],
        ),
        rule(
            "ros2_in_graph",
            Ingress,
            &[DeclareLivelinessSubscriber, LivelinessQuery],
            vec![graph.clone(), adv.clone()],
        ),
        rule("ros2_in_history", Ingress, &[Query], vec![adv.clone()]),
        rule(
            "ros2_out_read",
            Egress,
            &[Put, LivelinessToken],
            vec![domain.clone(), adv.clone(), graph.clone()],
        ),
        // (A cache's replies carry the samples' own keys.)
        rule(
            "ros2_out_history",
            Egress,
            &[Reply, DeclareQueryable],
            vec![domain.clone(), adv.clone()],
        ),
        // Publishers learn of their subscribers.
        rule(
            "ros2_out_subscribers",
            Egress,
            &[DeclareSubscriber],
            vec![domain.clone(), adv.clone()],
        ),
        // A cache hears the queries for its history.
        rule(
            "ros2_out_history_queries",
            Egress,
            &[Query],
            vec![adv.clone()],
        ),
        // The ROS stack's machines: their topics and services, their
        // nodes in the graph...
        rule(
            "ros2_user_in",
            Ingress,
            &[Put, Query, Reply, DeclareQueryable, LivelinessToken],
            user_writes,
        ),
        rule(
            "ros2_user_out",
            Egress,
            &[Query, Reply, DeclareQueryable, DeclareLivelinessSubscriber],
            vec![domain.clone(), adv.clone(), graph.clone()],
        ),
        // ...but nothing under haptic's names: data, caches, nodes in its
        // namespace, publishers of its topics or servers of its services
        // (subscribing to them is reading).
        deny(
            "ros2_user_not_haptic",
            Ingress,
            &[Put, Reply, DeclareQueryable, LivelinessToken],
            vec![
                data(haptic),
                format!("{d}/haptic/**/@adv/pub/**"),
                tokens(haptic),
                format!("@ros2_lv/{d}/*/*/*/*/*/{under_haptic}$*/**"),
                format!("@ros2_lv/{d}/*/*/*/MP/*/*/*/{under_haptic}$*/**"),
                format!("@ros2_lv/{d}/*/*/*/SS/*/*/*/{under_haptic}$*/**"),
            ],
        ),
        // Gateways: goal poses, from their ROS node (namespace /haptic).
        rule(
            "ros2_gateway_in",
            Ingress,
            &[Put],
            vec![format!("{d}/haptic/*/goal_pose/**")],
        ),
        rule(
            "ros2_gateway_in_token",
            Ingress,
            &[LivelinessToken],
            vec![tokens(haptic)],
        ),
    ]);
    let readers = [
        "ros2_in_subscribe",
        "ros2_in_graph",
        "ros2_in_history",
        "ros2_out_read",
        "ros2_out_history",
    ];
    policies.push(policy!(
        "ros2_gateways",
        ["gateways"],
        [
            "ros2_gateway_in",
            "ros2_gateway_in_token",
            "ros2_out_subscribers"
        ]
    ));
    policies.push(policy!(
        "ros2_robots",
        ["robots"],
        [
            "ros2_in_subscribe",
            "ros2_out_read",
            "ros2_out_subscribers",
            "ros2_out_history_queries"
        ]
    ));
    if !cell.workstations.is_empty() {
        policies.push(Policy {
            id: "ros2_workstations".into(),
            subjects: vec!["workstations".into()],
            rules: readers.iter().map(|r| r.to_string()).collect(),
        });
    }
    if !ros.users.is_empty() {
        subjects.push(Subject::new("ros2_users", &ros.users));
        policies.push(Policy {
            id: "ros2_users".into(),
            subjects: vec!["ros2_users".into()],
            rules: readers
                .iter()
                .chain(&[
                    "ros2_out_subscribers",
                    "ros2_out_history_queries",
                    "ros2_user_in",
                    "ros2_user_out",
                    "ros2_user_not_haptic",
                ])
                .map(|r| r.to_string())
                .collect(),
        });
    }
    // Each robot: its namespace (but not its own goal pose, the gateway's),
    // the servo topic and ROS's shared `/diagnostics` (every robot's
    // statuses there are named by its id; ROS has no per-publisher topic
    // for them).
    for r in &cell.robots {
        let ns = default_namespace(r);
        let id = format!("ros2_robot_{r}");
        rules.push(rule(
            &format!("{id}_in_publish"),
            Ingress,
            &[Put],
            vec![data(&ns), data(&ros.servo_topic), data("/diagnostics")],
        ));
        rules.push(deny(
            &format!("{id}_not_goal"),
            Ingress,
            &[Put],
            vec![data(&format!("{ns}/goal_pose"))],
        ));
        rules.push(rule(
            &format!("{id}_in_token"),
            Ingress,
            &[LivelinessToken],
            vec![tokens(&ns), format!("{}/@adv/pub/**", data(&ns))],
        ));
        rules.push(rule(
            &format!("{id}_in_cache"),
            Ingress,
            &[DeclareQueryable],
            vec![format!("{}/@adv/**", data(&ns))],
        ));
        rules.push(rule(
            &format!("{id}_in_reply"),
            Ingress,
            &[Reply],
            vec![data(&ns), format!("{}/@adv/**", data(&ns))],
        ));
        policies.push(policy!(
            id,
            [format!("robot_{r}")],
            [
                format!("{id}_in_publish"),
                format!("{id}_not_goal"),
                format!("{id}_in_token"),
                format!("{id}_in_cache"),
                format!("{id}_in_reply")
            ]
        ));
    }
}
