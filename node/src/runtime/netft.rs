//! The `netft` source: an ATI Net F/T sensor's Raw Data Transfer stream
//! over UDP ([`haptic_core::netft`] decodes it).
//!
//! The node asks the sensor to stream (and asks again whenever it has been
//! silent `netft.rerequest_s`: a restarted sensor streams only when
//! asked), drains the socket every tick without blocking, and hands every
//! new record of the tick to the loop, each timed by its RDT sequence at
//! the rate the sensor streams at ([`RdtClock`]: measured, `node.rate_hz`
//! until then). Records that come late (overtaken on the way) or twice are
//! dropped, lost ones counted, from their RDT sequence; a datagram that is
//! not a record is counted and logged. A record whose status word is not 0 is a sensor fault, with its
//! bits named ([`Source::reported`](super::sources::Source::reported)); a
//! silent sensor is the loop's own `no_data_s` fault.

use super::NodeError;
use super::sources::Samples;
use haptic_core::config::NetFtConfig;
use haptic_core::netft::{Arrival, Command, Record, Sequencer, describe_status, request};
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};

/// Most datagrams read in one tick (a 7 kHz sensor sends 7 a millisecond).
const MAX_PER_TICK: usize = 256;
/// Losses and bad datagrams are logged at most this often, s.
const LOG_EVERY_S: f64 = 1.0;

/// What the driver counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub records: u64,
    pub lost: u64,
    pub duplicates: u64,
    pub late: u64,
    pub restarts: u64,
    pub malformed: u64,
    pub requests: u64,
}

#[derive(Debug)]
pub struct NetFt {
    socket: UdpSocket,
    sensor: SocketAddr,
    counts_per_force: f64,
    counts_per_torque: f64,
    rerequest_s: f64,
    seq: Sequencer,
    records: u64,
    malformed: u64,
    requests: u64,
    clock: RdtClock,
    /// The newest record's status, in words, when not 0.
    status: Option<String>,
    heard_t: Option<f64>,
    asked_t: Option<f64>,
    logged: (f64, Counters),
    buf: [u8; 64],
}

impl NetFt {
    /// A socket for the sensor at `netft.address`:`netft.port`.
    /// The sensor of `c`, streaming at about `rate_hz` (the prior of its
    /// measured rate).
    pub fn open(c: &NetFtConfig, rate_hz: f64) -> Result<NetFt, NodeError> {
        let port = u16::try_from(c.port)
            .map_err(|_| NodeError::Setup(format!("netft.port {} is not a port", c.port)))?;
        let sensor = (c.address.as_str(), port)
            .to_socket_addrs()
            .map_err(|e| NodeError::Setup(format!("netft.address `{}`: {e}", c.address)))?
            .next()
            .ok_or_else(|| {
                NodeError::Setup(format!("netft.address `{}` has no address", c.address))
            })?;
        let any: SocketAddr = if sensor.is_ipv4() {
            ([0, 0, 0, 0], 0).into()
        } else {
            (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
        };
        let io = |what: &str, source| NodeError::Io {
            what: format!("{what} for the Net F/T at {sensor}"),
            source,
        };
        let socket = UdpSocket::bind(any).map_err(|e| io("binding a UDP socket", e))?;
        // Connected: only the sensor's datagrams are received.
        socket
            .connect(sensor)
            .map_err(|e| io("connecting the UDP socket", e))?;
        socket
            .set_nonblocking(true)
            .map_err(|e| io("making the UDP socket non-blocking", e))?;
        let (counts_per_force, counts_per_torque) = if c.counts_from_sensor {
            let counts = read_counts(&c.address, c.http_port)?;
            tracing::info!(%sensor, cpf = counts.0, cpt = counts.1, "Net F/T counts read from the sensor");
            counts
        } else {
            (c.counts_per_force, c.counts_per_torque)
        };
        tracing::info!(%sensor, "Net F/T source: streaming requested on the first tick");
        Ok(NetFt {
            socket,
            sensor,
            counts_per_force,
            counts_per_torque,
            rerequest_s: c.rerequest_s,
            seq: Sequencer::default(),
            records: 0,
            malformed: 0,
            requests: 0,
            clock: RdtClock::new(rate_hz),
            status: None,
            heard_t: None,
            asked_t: None,
            logged: (f64::NEG_INFINITY, Counters::default()),
            buf: [0; 64],
        })
    }

    pub fn counters(&self) -> Counters {
        Counters {
            records: self.records,
            lost: self.seq.lost,
            duplicates: self.seq.duplicates,
            late: self.seq.late,
            restarts: self.seq.restarts,
            malformed: self.malformed,
            requests: self.requests,
        }
    }

    /// The newest record's status in words, when it reports a problem.
    pub fn reported(&self) -> Option<&str> {
        self.status.as_deref()
    }

    /// Every new record that came since the last tick, in order, as Fx Fy
    /// Fz Tx Ty Tz in N and N m, each at its time by its sequence number
    /// (see [`RdtClock`]), into `out`.
    pub fn read(&mut self, t: f64, out: &mut Samples) {
        let mut any = false;
        // Every record's status counts, late or repeated ones too: a
        // one-record error is not lost.
        let mut status = 0u32;
        for _ in 0..MAX_PER_TICK {
            match self.socket.recv(&mut self.buf) {
                Ok(n) => match Record::decode(&self.buf[..n]) {
                    Ok(r) => {
                        status |= r.status;
                        if let Arrival::New { lost } = self.seq.accept(r.rdt_sequence) {
                            self.records += 1;
                            any = true;
                            let at = self.clock.time(t, u64::from(lost) + 1);
                            out.next(at, 6).copy_from_slice(
                                &r.wrench(self.counts_per_force, self.counts_per_torque),
                            );
                        }
                    }
                    Err(_) => self.malformed += 1,
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => {
                    // An ICMP "port unreachable" from a sensor that is not
                    // there yet: silence, told by the loop's no-data fault.
                    tracing::debug!(sensor = %self.sensor, "Net F/T: {e}");
                    break;
                }
            }
        }
        self.log(t);
        if !any {
            // Drained first: silence is decided on an empty socket, so a
            // stalled loop's backlog is not mistaken for a new stream.
            let silent = self.heard_t.is_none_or(|h| t - h >= self.rerequest_s);
            if silent && self.asked_t.is_none_or(|a| t - a >= self.rerequest_s) {
                self.ask(t);
            }
            return;
        }
        self.heard_t = Some(t);
        self.status = describe_status(status);
    }

    fn ask(&mut self, t: f64) {
        self.asked_t = Some(t);
        self.requests += 1;
        // The sensor numbers its records from 1 again for each request.
        self.seq.restart();
        self.clock.restart();
        if let Err(e) = self.socket.send(&request(Command::Start, 0)) {
            tracing::debug!(sensor = %self.sensor, "Net F/T: asking to stream: {e}");
        }
    }

    /// Logs what was lost, repeated, late or malformed since the last log.
    fn log(&mut self, t: f64) {
        if t - self.logged.0 < LOG_EVERY_S {
            return;
        }
        let now = self.counters();
        let was = self.logged.1;
        // Anything but the records and the requests changed.
        let quiet = |c: Counters| Counters {
            records: 0,
            requests: 0,
            ..c
        };
        if quiet(now) != quiet(was) {
            tracing::warn!(
                sensor = %self.sensor,
                lost = now.lost - was.lost,
                duplicates = now.duplicates - was.duplicates,
                late = now.late - was.late,
                malformed = now.malformed - was.malformed,
                restarts = now.restarts - was.restarts,
                records = now.records,
                "Net F/T records since the last report"
            );
        }
        self.logged = (t, now);
    }
}

/// Times a Net F/T's records by their RDT sequence numbers: each record
/// is `1 / rate` after the one before it (a lost one's share too), the
/// rate the sensor streams at as measured against the loop's clock since
/// the stream started (`node.rate_hz` until 20 records over 50 ms were
/// seen). The sensing core runs on these times (the loop's faults on
/// its own clock), so the spacing is the sensor's, not the network's.
#[derive(Debug, Clone)]
pub struct RdtClock {
    prior_hz: f64,
    /// The stream's first record: its arrival and its count.
    origin: Option<(f64, u64)>,
    /// Records counted since, lost ones included, and the last one's time.
    count: u64,
    last_t: f64,
}

impl RdtClock {
    pub fn new(prior_hz: f64) -> RdtClock {
        RdtClock {
            prior_hz,
            origin: None,
            count: 0,
            last_t: 0.0,
        }
    }

    /// The stream starts over (its numbering too).
    pub fn restart(&mut self) {
        self.origin = None;
    }

    /// The rate measured so far, Hz (the prior until enough of it).
    pub fn rate_hz(&self, t: f64) -> f64 {
        match self.origin {
            Some((t0, n0)) if t - t0 >= 0.05 && self.count - n0 >= 20 => {
                (self.count - n0) as f64 / (t - t0)
            }
            _ => self.prior_hz,
        }
    }

    /// The time of a record arriving at loop time `t`, `steps` sequence
    /// numbers after the previous one (1, or more after lost ones).
    pub fn time(&mut self, t: f64, steps: u64) -> f64 {
        let Some(_) = self.origin else {
            // A new stream: at its arrival, never before the last record.
            let at = if self.count == 0 {
                t
            } else {
                t.max(self.last_t + 1.0 / self.prior_hz)
            };
            self.origin = Some((t, self.count));
            self.last_t = at;
            return at;
        };
        self.count += steps;
        let at = self.last_t + steps as f64 / self.rate_hz(t);
        self.last_t = at;
        at
    }
}

/// The sensor's counts per force and torque, from its configuration page
/// over HTTP (`GET /netftapi2.xml`, 2 s at most).
fn read_counts(address: &str, port: u32) -> Result<(f64, f64), NodeError> {
    use std::io::{Read, Write};
    use std::time::Duration;
    let what = format!("http://{address}:{port}/netftapi2.xml");
    let failed = |e: std::io::Error| NodeError::Io {
        what: format!("reading the Net F/T's counts from {what}"),
        source: e,
    };
    let port = u16::try_from(port)
        .map_err(|_| NodeError::Setup(format!("netft.http_port {port} is not a port")))?;
    let at = (address, port)
        .to_socket_addrs()
        .map_err(failed)?
        .next()
        .ok_or_else(|| NodeError::Setup(format!("netft.address `{address}` has no address")))?;
    let limit = Duration::from_secs(2);
    let mut stream = std::net::TcpStream::connect_timeout(&at, limit).map_err(failed)?;
    stream.set_read_timeout(Some(limit)).map_err(failed)?;
    stream.set_write_timeout(Some(limit)).map_err(failed)?;
    // One write: a request in pieces can reach a small server in pieces.
    let request =
        format!("GET /netftapi2.xml HTTP/1.0\r\nHost: {address}\r\nConnection: close\r\n\r\n");
    stream.write_all(request.as_bytes()).map_err(failed)?;
    let mut reply = Vec::new();
    stream
        .take(1 << 20)
        .read_to_end(&mut reply)
        .map_err(failed)?;
    let reply = String::from_utf8_lossy(&reply);
    let (head, body) = reply.split_once("\r\n\r\n").unwrap_or((&reply, ""));
    let status = head.lines().next().unwrap_or("");
    if status.split_whitespace().nth(1) != Some("200") {
        return Err(NodeError::Setup(format!("{what} answered `{status}`")));
    }
    haptic_core::netft::counts_from_xml(body).map_err(|e| NodeError::Setup(format!("{what}: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A driver and the "sensor" socket it talks to, on loopback.
    fn pair() -> (NetFt, UdpSocket) {
        let sensor = UdpSocket::bind("127.0.0.1:0").unwrap();
        let c = NetFtConfig {
            address: "127.0.0.1".into(),
            port: u32::from(sensor.local_addr().unwrap().port()),
            counts_per_force: 1000.0,
            counts_per_torque: 10_000.0,
            ..NetFtConfig::default()
        };
        sensor
            .set_read_timeout(Some(std::time::Duration::from_secs(5)))
            .unwrap();
        (NetFt::open(&c, 1000.0).unwrap(), sensor)
    }

    fn record(seq: u32, status: u32, fx: i32) -> [u8; 36] {
        Record {
            rdt_sequence: seq,
            ft_sequence: seq * 4,
            status,
            counts: [fx, 0, -2000, 0, 0, 5000],
        }
        .encode()
    }

    /// Reads until a tick brings a record (datagrams on loopback take a
    /// moment; bounded).
    fn read_some(d: &mut NetFt, t: &mut f64, out: &mut Samples) -> bool {
        for _ in 0..2000 {
            *t += 1e-3;
            out.clear();
            d.read(*t, out);
            if !out.is_empty() {
                return true;
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
        false
    }

    #[test]
    fn records_are_ordered_counted_converted_and_their_status_named() {
        let (mut d, sensor) = pair();
        let mut out = Samples::default();
        let last = |out: &Samples| out.iter().last().map(|(_, r)| r.to_vec()).unwrap();
        let mut t = 0.0;
        d.read(t, &mut out);
        assert!(out.is_empty(), "nothing before the sensor streams");
        // The first tick asked the sensor to stream.
        let mut buf = [0u8; 16];
        let (n, driver) = sensor.recv_from(&mut buf).unwrap();
        assert_eq!(&buf[..n], &request(Command::Start, 0));
        // 1, 2, then 5 (3 and 4 lost), 5 again, 4 late, a short datagram.
        let mut times = Vec::new();
        for seq in [1, 2, 5] {
            sensor
                .send_to(&record(seq, 0, 1000 * seq as i32), driver)
                .unwrap();
            assert!(read_some(&mut d, &mut t, &mut out), "record {seq}");
            times.push(out.iter().last().unwrap().0);
        }
        assert_eq!(last(&out), vec![5.0, 0.0, -2.0, 0.0, 0.0, 0.5]);
        // Timed by their numbers at 1 kHz (the prior, before enough came to
        // measure), the two lost ones' share included.
        assert!((times[1] - times[0] - 1e-3).abs() < 1e-12, "{times:?}");
        assert!((times[2] - times[1] - 3e-3).abs() < 1e-12, "{times:?}");
        sensor.send_to(&record(5, 0, 0), driver).unwrap();
        sensor.send_to(&record(4, 0, 0), driver).unwrap();
        sensor.send_to(&[0u8; 12], driver).unwrap();
        sensor
            .send_to(&record(6, 0x8002_0000, 6000), driver)
            .unwrap();
        assert!(read_some(&mut d, &mut t, &mut out));
        assert_eq!(out.len(), 1, "the late and repeated ones are dropped");
        assert_eq!(last(&out)[0], 6.0);
        let c = d.counters();
        assert_eq!(
            (c.records, c.lost, c.duplicates, c.late, c.malformed),
            (4, 2, 1, 1, 1),
            "{c:?}"
        );
        assert_eq!(
            d.reported(),
            Some("0x80020000: error, transducer saturated or A/D error")
        );
        sensor.send_to(&record(7, 0, 7000), driver).unwrap();
        assert!(read_some(&mut d, &mut t, &mut out));
        assert_eq!(d.reported(), None);
        // Silent for `rerequest_s`: asked again, and a stream from 1 again
        // is accepted.
        t += 0.2;
        out.clear();
        d.read(t, &mut out);
        let (n, _) = sensor.recv_from(&mut buf).unwrap();
        assert_eq!(&buf[..n], &request(Command::Start, 0));
        sensor.send_to(&record(1, 0, 1000), driver).unwrap();
        assert!(read_some(&mut d, &mut t, &mut out));
        assert_eq!(last(&out)[0], 1.0);
        assert_eq!(d.counters().requests, 2);
    }

    #[test]
    fn records_are_timed_by_their_numbers_at_the_measured_rate() {
        // A 7 kHz sensor told to a 1 kHz node: after 50 ms the rate is
        // measured; records come in bursts of 7 a millisecond, one lost
        // in 100.
        let mut clock = RdtClock::new(1000.0);
        let mut times = Vec::new();
        let mut seq = 0u64;
        for tick in 1..=1000u64 {
            let t = tick as f64 * 1e-3;
            for _ in 0..7 {
                seq += 1;
                if seq.is_multiple_of(100) {
                    continue;
                }
                let steps = if seq % 100 == 1 && seq > 1 { 2 } else { 1 };
                times.push((seq, clock.time(t, steps)));
            }
        }
        let r = clock.rate_hz(1.0);
        assert!((r / 7000.0 - 1.0).abs() < 0.01, "{r}");
        // Past the first tenth of a second, spaced by their numbers.
        let late: Vec<_> = times.iter().filter(|(s, _)| *s > 1000).collect();
        for w in late.windows(2) {
            let (ds, dt) = ((w[1].0 - w[0].0) as f64, w[1].1 - w[0].1);
            assert!((dt * 7000.0 / ds - 1.0).abs() < 0.05, "{w:?}");
        }
        clock.restart();
        assert_eq!(
            clock.time(5.0, 1),
            5.0,
            "a new stream is timed from its arrival"
        );
    }

    #[test]
    fn the_counts_are_read_from_the_sensors_page_when_asked() {
        use std::io::{Read, Write};
        let server = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let http_port = u32::from(server.local_addr().unwrap().port());
        let serve = std::thread::spawn(move || {
            for body in [
                "<netft><scfgfu>N</scfgfu><scfgtu>Nm</scfgtu><cfgcpf>2000</cfgcpf><cfgcpt>40000</cfgcpt></netft>",
                "<netft><scfgfu>lbf</scfgfu><scfgtu>Nm</scfgtu><cfgcpf>2000</cfgcpf><cfgcpt>40000</cfgcpt></netft>",
            ] {
                let (mut s, _) = server.accept().unwrap();
                let mut req = Vec::new();
                let mut byte = [0u8; 1];
                while !req.ends_with(b"\r\n\r\n") && s.read(&mut byte).unwrap() == 1 {
                    req.push(byte[0]);
                }
                assert!(String::from_utf8_lossy(&req).starts_with("GET /netftapi2.xml "));
                write!(s, "HTTP/1.0 200 OK\r\nContent-Type: text/xml\r\n\r\n{body}").unwrap();
            }
        });
        let sensor = UdpSocket::bind("127.0.0.1:0").unwrap();
        let c = NetFtConfig {
            address: "127.0.0.1".into(),
            port: u32::from(sensor.local_addr().unwrap().port()),
            counts_from_sensor: true,
            http_port,
            ..NetFtConfig::default()
        };
        let d = NetFt::open(&c, 1000.0).unwrap();
        assert_eq!((d.counts_per_force, d.counts_per_torque), (2000.0, 40000.0));
        let e = NetFt::open(&c, 1000.0).unwrap_err().to_string();
        assert!(e.contains("`lbf`") && e.contains("netftapi2.xml"), "{e}");
        serve.join().unwrap();
    }

    #[test]
    fn a_bad_address_is_refused_naming_it() {
        let c = NetFtConfig {
            address: "no such host .invalid".into(),
            ..NetFtConfig::default()
        };
        let e = NetFt::open(&c, 1000.0).unwrap_err().to_string();
        assert!(e.contains("netft.address"), "{e}");
    }
}
