//! The haptic side of a cell's access control: its keys under
//! `haptic/v1`, each party allowed what the key table
//! ([`haptic_proto::keys`]) says it puts, serves, receives or queries.

use super::Flow::{Egress, Ingress};
use super::Message::*;
use super::{AccessControl, Cell, Subject, any_robot, robot_keys, rule, sensor_user};
use haptic_proto::keys::{self, PREFIX, Party};

/// The haptic rules of `cell` (its keys under `haptic/v1`), its subjects
/// and their policies.
pub(super) fn rules(cell: &Cell, acl: &mut AccessControl) {
    let all = format!("{PREFIX}/**");
    let gateway_alive = keys::all_gateways_alive();
    let gateway_heartbeats = keys::all_gateway_heartbeats();
    let mut rules = vec![
        // Gateways.
        rule(
            "gateway_in_subscribe",
            Ingress,
            &[DeclareSubscriber],
            vec![format!("{PREFIX}/robot/*/**")],
        ),
        rule(
            "gateway_in_presence",
            Ingress,
            &[DeclareLivelinessSubscriber, LivelinessQuery],
            any_robot(&Party::Gateway.watches()),
        ),
        rule(
            "gateway_in_command",
            Ingress,
            &[Put],
            any_robot(&Party::Gateway.puts()),
        ),
        rule(
            "gateway_in_ask",
            Ingress,
            &[Query],
            any_robot(&Party::Node.serves()),
        ),
        rule(
            "gateway_out_data",
            Egress,
            &[Put],
            vec![format!("{PREFIX}/robot/*/**")],
        ),
        rule(
            "gateway_out_answers",
            Egress,
            &[Reply, DeclareQueryable],
            any_robot(&Party::Node.serves()),
        ),
        rule(
            "gateway_out_presence",
            Egress,
            &[LivelinessToken],
            any_robot(&Party::Gateway.watches()),
        ),
        // Anyone who publishes with a declared publisher learns of the
        // subscribers it may send to (keys of haptic/v1 only).
        rule(
            "publisher_out_subscribers",
            Egress,
            &[DeclareSubscriber],
            vec![all.clone()],
        ),
        // Robots, shared: the gateways' presence, and the queries the router
        // forwards to a robot's own queryables (a query keeps its sender's
        // key, `robot/*/state` say; a robot's queryables are pinned to its
        // own keys on ingress).
        rule(
            "robot_in_gateways",
            Ingress,
            &[DeclareLivelinessSubscriber, LivelinessQuery],
            vec![gateway_alive.clone()],
        ),
        rule(
            "robot_out_gateways",
            Egress,
            &[LivelinessToken],
            vec![gateway_alive],
        ),
        rule(
            "robot_in_heartbeats",
            Ingress,
            &[DeclareSubscriber],
            vec![gateway_heartbeats.clone()],
        ),
        rule(
            "robot_out_heartbeats",
            Egress,
            &[Put],
            vec![gateway_heartbeats],
        ),
        rule(
            "robot_out_queries",
            Egress,
            &[Query],
            any_robot(&Party::Node.serves()),
        ),
        // Workstations: read-only.
        rule(
            "workstation_in_read",
            Ingress,
            &[
                DeclareSubscriber,
                DeclareLivelinessSubscriber,
                LivelinessQuery,
            ],
            vec![all.clone()],
        ),
        rule(
            "workstation_in_state",
            Ingress,
            &[Query],
            any_robot(&Party::Workstation.queries()),
        ),
        rule(
            "workstation_out_read",
            Egress,
            &[Put, LivelinessToken],
            vec![all],
        ),
        rule(
            "workstation_out_state",
            Egress,
            &[Reply, DeclareQueryable],
            any_robot(&Party::Workstation.queries()),
        ),
    ];
    let mut subjects = vec![
        Subject::new("gateways", &cell.gateways),
        Subject::new("robots", &cell.robots),
    ];
    let mut policies = vec![
        policy!(
            "gateways",
            ["gateways"],
            [
                "gateway_in_subscribe",
                "gateway_in_presence",
                "gateway_in_command",
                "gateway_in_ask",
                "gateway_out_data",
                "gateway_out_answers",
                "gateway_out_presence",
                "publisher_out_subscribers"
            ]
        ),
        policy!(
            "robots",
            ["robots"],
            [
                "robot_in_gateways",
                "robot_out_gateways",
                "robot_in_heartbeats",
                "robot_out_heartbeats",
                "robot_out_queries",
                "publisher_out_subscribers"
            ]
        ),
    ];
    if !cell.workstations.is_empty() {
        subjects.push(Subject::new("workstations", &cell.workstations));
        policies.push(policy!(
            "workstations",
            ["workstations"],
            [
                "workstation_in_read",
                "workstation_in_state",
                "workstation_out_read",
                "workstation_out_state"
            ]
        ));
    }
    // Each gateway declares its token and its heartbeat under its own id.
    for g in &cell.gateways {
        let id = format!("gateway_{g}");
        rules.push(rule(
            &format!("{id}_in_token"),
            Ingress,
            &[LivelinessToken],
            vec![keys::gateway_alive(g)],
        ));
        rules.push(rule(
            &format!("{id}_in_heartbeat"),
            Ingress,
            &[Put],
            vec![keys::gateway_heartbeat(g)],
        ));
        subjects.push(Subject::new(&id, std::slice::from_ref(g)));
        policies.push(policy!(
            id,
            [id],
            [format!("{id}_in_token"), format!("{id}_in_heartbeat")]
        ));
    }
    for r in &cell.robots {
        let own = |suffix: &str| format!("robot_{r}_{suffix}");
        rules.push(rule(
            &own("in_publish"),
            Ingress,
            &[Put],
            robot_keys(r, &Party::Node.puts()),
        ));
        rules.push(rule(
            &own("in_answer"),
            Ingress,
            &[DeclareQueryable, Reply],
            robot_keys(r, &Party::Node.serves()),
        ));
        rules.push(rule(
            &own("in_token"),
            Ingress,
            &[LivelinessToken],
            robot_keys(r, &Party::Node.holds()),
        ));
        rules.push(rule(
            &own("in_subscribe"),
            Ingress,
            &[DeclareSubscriber],
            robot_keys(r, &Party::Node.receives()),
        ));
        rules.push(rule(
            &own("out_receive"),
            Egress,
            &[Put],
            robot_keys(r, &Party::Node.receives()),
        ));
        let subject = format!("robot_{r}");
        subjects.push(Subject::new(&subject, std::slice::from_ref(r)));
        policies.push(policy!(
            subject,
            [subject],
            [
                own("in_publish"),
                own("in_answer"),
                own("in_token"),
                own("in_subscribe"),
                own("out_receive")
            ]
        ));
    }
    for r in &cell.sensor_drivers {
        let id = format!("sensor_{r}");
        rules.push(rule(
            &format!("{id}_in_put"),
            Ingress,
            &[Put],
            robot_keys(r, &Party::SensorDriver.puts()),
        ));
        subjects.push(Subject::new(&id, &[sensor_user(r)]));
        policies.push(policy!(
            id,
            [id],
            [format!("{id}_in_put"), "publisher_out_subscribers"]
        ));
    }
    acl.rules.extend(rules);
    acl.subjects.extend(subjects);
    acl.policies.extend(policies);
}
