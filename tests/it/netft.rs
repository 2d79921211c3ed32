//! The `netft` source against a simulated ATI Net F/T: a UDP server on
//! loopback that answers the RDT start request by streaming 36-byte records
//! at 1 kHz, its forces from the armor simulator (one six-axis sensor under
//! the default shell), with lost, reordered and duplicated datagrams, a
//! status error, and a restart (it stops, and streams again only when
//! asked).

use crate::support::netft::{LossyLink, net_ft_node, six_axis};
use crate::support::node::{Harness, next};
use haptic_core::pipeline::Motion;
use haptic_core::rng::Rng;
use haptic_core::sim::scenario::Touch;
use haptic_core::sim::{SensorErrors, SimArmor};
use haptic_proto::msg::{CommandEvent, EmergencyEvent, EmergencyState};
use haptic_proto::touch::VirtualTouch;
use haptic_proto::{Command, EmergencyCause, keys};
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// What the simulated sensor is told to do, by the test.
#[derive(Default)]
struct Controls {
    /// The status word its records carry.
    status: AtomicU32,
    /// Pressing on the shell's right face (3 N, inward).
    pushed: AtomicBool,
    /// Stop streaming until asked again (a restart).
    restart: AtomicBool,
    /// Start requests received.
    requests: AtomicU32,
    stop: AtomicBool,
}

/// The simulated sensor: waits for a start request, then streams, with
/// every 97th record lost, every 89th sent twice and every 61st pair swapped.
fn sensor(socket: UdpSocket, controls: Arc<Controls>) {
    let setup = six_axis().validate().unwrap();
    let shell = setup.shell.clone();
    let errors = SensorErrors {
        noise_n: 0.02,
        bias_n: 0.3,
        ..SensorErrors::default()
    };
    let mut armor = SimArmor::new(setup.solver.layout().clone(), setup.mass, errors, 3);
    let push = Touch::resolve(
        &VirtualTouch::Press(haptic_proto::touch::Press {
            point_m: [0.1, 0.0, 0.05],
            direction: None,
            force_n: 3.0,
            ramp_s: 0.1,
            hold_s: 30.0,
            palm_radius_m: 0.0,
            palm_points: haptic_proto::schema::Count(0),
        }),
        &shell,
        &mut Rng::seed(5),
    )
    .unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(1)))
        .unwrap();
    let start = Instant::now();
    let (mut client, mut seq) = (None, 0u32);
    let mut pushed_at = None;
    let mut link = LossyLink::default();
    let mut readings = vec![0.0; 6];
    let mut contacts = Vec::new();
    let mut buf = [0u8; 64];
    let mut k = 0u64;
    while !controls.stop.load(Ordering::Relaxed) {
        // Requests: 0x1234, 0x0002 starts (numbering from 1 again).
        if let Ok((n, from)) = socket.recv_from(&mut buf)
            && n == 8
            && buf[..4] == [0x12, 0x34, 0x00, 0x02]
        {
            controls.requests.fetch_add(1, Ordering::Relaxed);
            client = Some(from);
            seq = 0;
        }
        if controls.restart.swap(false, Ordering::Relaxed) {
            client = None;
        }
        // 1 kHz, paced by the sensor's own clock.
        k += 1;
        let t = k as f64 * 1e-3;
        let due = start + Duration::from_secs_f64(t);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let Some(to) = client else {
            continue;
        };
        contacts.clear();
        if controls.pushed.load(Ordering::Relaxed) {
            let t0 = *pushed_at.get_or_insert(t);
            push.contacts(t - t0, &shell, &mut contacts);
        } else {
            pushed_at = None;
        }
        armor.readings(t, &contacts, &Motion::at_rest(), &mut readings);
        seq = seq.wrapping_add(1);
        let status = controls.status.load(Ordering::Relaxed);
        link.send(&socket, to, seq, status, &readings);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_net_ft_sensor_streams_to_the_node_faults_are_named_and_a_restart_is_asked_again() {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = socket.local_addr().unwrap().port();
    let controls = Arc::new(Controls::default());
    let sim = {
        let c = controls.clone();
        std::thread::spawn(move || sensor(socket, c))
    };
    let h = Harness::start("arm-ft", |c| net_ft_node(c, port)).await;
    h.tared().await;
    assert!(controls.requests.load(Ordering::Relaxed) >= 1);
    let commands = h.subscribe(keys::command(&h.robot)).await;
    let emergencies = h.subscribe(keys::emergency(&h.robot)).await;

    // A push on the right face, through lost, late and repeated records:
    // followed, and never taken for an impact.
    controls.pushed.store(true, Ordering::Relaxed);
    let c: CommandEvent = next(&commands, |_| true).await;
    assert_eq!(c.recognized.command, Command::FollowLeft, "{c:?}");
    controls.pushed.store(false, Ordering::Relaxed);

    // The sensor reports saturation: an emergency naming it; no reset while
    // it lasts.
    controls.status.store(0x8002_0000, Ordering::Relaxed);
    let e: EmergencyEvent = next(&emergencies, |e: &EmergencyEvent| {
        e.state == EmergencyState::Raised
    })
    .await;
    assert_eq!(e.cause, EmergencyCause::SensorFault);
    assert!(
        e.detail.contains("transducer saturated or A/D error") && e.detail.contains("0x80020000"),
        "{}",
        e.detail
    );
    // Every tick counts, the ones without a record too.
    for _ in 0..10 {
        let refused = h.reset().await;
        assert!(
            !refused.accepted,
            "a reset while the sensor reports a fault"
        );
    }
    controls.status.store(0, Ordering::Relaxed);
    let accepted = tokio::time::timeout(crate::support::node::WAIT, async {
        loop {
            let r = h.reset().await;
            if r.accepted {
                return r;
            }
            let _: haptic_proto::msg::RobotState =
                next(&h.subscribe(keys::state(&h.robot)).await, |_| true).await;
        }
    })
    .await
    .expect("the reset is accepted once the sensor is healthy");
    assert!(accepted.accepted);

    // The sensor restarts: it streams again only when asked, and the node
    // asks (its silence is a no-data fault meanwhile).
    let asked = controls.requests.load(Ordering::Relaxed);
    controls.restart.store(true, Ordering::Relaxed);
    let silent: EmergencyEvent = next(&emergencies, |e: &EmergencyEvent| {
        e.state == EmergencyState::Raised
    })
    .await;
    assert!(
        silent.detail.contains("no sensor data"),
        "{}",
        silent.detail
    );
    let state = h.subscribe(keys::state(&h.robot)).await;
    let _: haptic_proto::msg::RobotState = next(&state, |_| {
        controls.requests.load(Ordering::Relaxed) > asked
    })
    .await;
    tokio::time::timeout(crate::support::node::WAIT, async {
        loop {
            if h.reset().await.accepted {
                return;
            }
            let _: haptic_proto::msg::RobotState = next(&state, |_| true).await;
        }
    })
    .await
    .expect("streaming again, the node can be reset");
    controls.stop.store(true, Ordering::Relaxed);
    sim.join().unwrap();
    h.stop().await;
}
