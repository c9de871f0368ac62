//! The pseudo-terminal transport in real time: a client opening the slave (through the
//! symlink) gets byte-exact replies, the rig survives clients opening and closing, replies
//! never arrive before the physical timeline, only a client at the devices' baud is heard, and
//! a client holding the port in silence costs the simulator no CPU. The round-trip study
//! (`round_trip_study`, ignored by default) prints the figures of sim/README.md.

use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use gonio_protocol::length::{byte_time_s, ping_len, status_len};
use gonio_protocol::{encode, StatusError};
use gonio_sim::{RigSpec, SimRig};

/// Sends `req` and reads until `want` bytes came (or 2 s passed), like a serial client.
fn exchange(path: &Path, req: &[u8], want: usize) -> Vec<u8> {
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .unwrap();
    f.write_all(req).unwrap();
    let mut got = Vec::new();
    let t0 = Instant::now();
    let mut b = [0u8; 256];
    while got.len() < want && t0.elapsed() < Duration::from_secs(2) {
        match f.read(&mut b) {
            Ok(n) => got.extend_from_slice(&b[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(1))
            }
            Err(e) => panic!("read: {e}"),
        }
    }
    got
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_come_and_go_and_get_byte_exact_replies() {
    let sim = SimRig::start(RigSpec::default_rig()).unwrap();
    let link = std::env::temp_dir().join(format!("gonio-sim-pty-test-{}", std::process::id()));
    let server = sim.serve_pty(Some(&link)).unwrap();
    assert_eq!(std::fs::read_link(&link).unwrap(), server.path);
    let mut ping = [0u8; 16];
    let n = encode::ping(&mut ping, 1).unwrap();
    let mut want = [0u8; 32];
    let m = encode::status(&mut want, 1, StatusError::OK, &[0xFC, 0x03, 38]).unwrap();
    for round in 0..4 {
        let (l, req, w) = (link.clone(), ping[..n].to_vec(), m);
        let got = tokio::task::spawn_blocking(move || exchange(&l, &req, w)).await.unwrap();
        assert_eq!(got, &want[..m], "round {round}");
        // Nobody holds the slave between rounds; the server must wait, not fail.
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    assert!(sim.stats().instructions >= 4);
    drop(server);
    assert!(std::fs::symlink_metadata(&link).is_err(), "the link goes with the server");
}

/// A simulated rig served on a pty from its own thread (a current-thread runtime), so the
/// CPU time of that thread is the simulator's and nobody else's.
struct PtySim {
    path: PathBuf,
    cpu: tokio::sync::mpsc::UnboundedSender<(Duration, std::sync::mpsc::Sender<Duration>)>,
    spec: RigSpec,
}

impl PtySim {
    fn start(spec: RigSpec) -> PtySim {
        let (tx, rx) = std::sync::mpsc::channel();
        let (cpu, mut cpu_rx) = tokio::sync::mpsc::unbounded_channel::<(Duration, _)>();
        let s = spec.clone();
        std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
            rt.block_on(async move {
                let sim = SimRig::start(s).unwrap();
                let pty = sim.serve_pty(None).expect("open a pseudo-terminal");
                tx.send(pty.path.clone()).unwrap();
                // Each request: measure this thread's CPU time over a span of wall time.
                while let Some((span, reply)) = cpu_rx.recv().await {
                    let reply: std::sync::mpsc::Sender<Duration> = reply;
                    let c0 = thread_cpu();
                    tokio::time::sleep(span).await;
                    let _ = reply.send(thread_cpu() - c0);
                }
                drop(pty);
            });
        });
        let path = rx.recv_timeout(Duration::from_secs(60)).expect("the pty sim starts");
        PtySim { path, cpu, spec }
    }

    /// CPU time the simulator's thread used during `span` of wall time.
    fn cpu_during(&self, span: Duration) -> Duration {
        let (tx, rx) = std::sync::mpsc::channel();
        self.cpu.send((span, tx)).unwrap();
        rx.recv_timeout(span + Duration::from_secs(60)).unwrap()
    }
}

fn thread_cpu() -> Duration {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: fills a plain C struct.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// A serial client on the pty: raw, at `baud`, blocking reads with a poll timeout.
struct Client {
    f: std::fs::File,
}

impl Client {
    fn open(path: &Path, baud: u32) -> Client {
        let f = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY)
            .open(path)
            .expect("open the pty slave");
        set_baud(f.as_raw_fd(), baud);
        Client { f }
    }

    fn flush_input(&self) {
        // SAFETY: tcflush on an open terminal descriptor.
        unsafe { libc::tcflush(self.f.as_raw_fd(), libc::TCIFLUSH) };
    }

    /// Reads until `want` bytes came or `timeout` passed; returns them.
    fn read_n(&mut self, want: usize, timeout: Duration) -> Vec<u8> {
        let t0 = Instant::now();
        let mut got = Vec::new();
        let mut b = [0u8; 256];
        while got.len() < want {
            let left = timeout.saturating_sub(t0.elapsed());
            if left.is_zero() {
                break;
            }
            let mut p = libc::pollfd { fd: self.f.as_raw_fd(), events: libc::POLLIN, revents: 0 };
            // SAFETY: one valid pollfd.
            let n = unsafe { libc::poll(&mut p, 1, left.as_millis().max(1) as i32) };
            if n <= 0 {
                continue;
            }
            let k = self.f.read(&mut b[..(want - got.len()).min(256)]).expect("read the pty");
            got.extend_from_slice(&b[..k]);
        }
        got
    }
}

fn set_baud(fd: i32, baud: u32) {
    // SAFETY: TCGETS2 fills the struct before TCSETS2 writes it back; `fd` is open.
    unsafe {
        let mut t: libc::termios2 = std::mem::zeroed();
        assert_eq!(libc::ioctl(fd, libc::TCGETS2, &mut t), 0, "TCGETS2");
        t.c_cflag &= !libc::CBAUD;
        t.c_cflag |= libc::BOTHER;
        t.c_ispeed = baud;
        t.c_ospeed = baud;
        assert_eq!(libc::ioctl(fd, libc::TCSETS2, &t), 0, "TCSETS2");
    }
}

/// `n` Pings of ID 1, one at a time; each round trip's lateness against the physical
/// timeline (instruction + Return Delay Time + status on the wire), seconds (< 0: early).
fn ping_lateness(c: &mut Client, spec: &RigSpec, n: usize) -> Vec<f64> {
    let mut ping = [0u8; 16];
    let len = encode::ping(&mut ping, 1).unwrap();
    assert_eq!(len, ping_len());
    let physical =
        (ping_len() + status_len(3)) as f64 * byte_time_s(spec.baud) + spec.return_delay_us * 1e-6;
    let mut late = Vec::with_capacity(n);
    for k in 0..n {
        c.flush_input();
        let t0 = Instant::now();
        c.f.write_all(&ping[..len]).unwrap();
        let got = c.read_n(status_len(3), Duration::from_secs(10));
        let rt = t0.elapsed().as_secs_f64();
        assert_eq!(got.len(), status_len(3), "ping {k}: reply lost ({got:02X?})");
        late.push(rt - physical);
    }
    late
}

fn spec_at(baud: u32) -> RigSpec {
    RigSpec { baud, ..RigSpec::default_rig() }
}

/// Load can only make replies later: none may come before the physical timeline.
#[test]
fn replies_never_beat_the_wire_and_an_idle_client_costs_nothing() {
    for baud in [1_000_000, 57_600] {
        let sim = PtySim::start(spec_at(baud));
        let mut c = Client::open(&sim.path, baud);
        let late = ping_lateness(&mut c, &sim.spec, 100);
        let earliest = late.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(earliest >= 0.0, "{baud} baud: a reply came {:.1} µs early", -earliest * 1e6);
        // Held open in silence: the simulator sleeps (it used a whole core here once).
        let cpu = sim.cpu_during(Duration::from_secs(2));
        assert!(cpu < Duration::from_millis(200), "{baud} baud: {cpu:?} of CPU in 2 s idle");
    }
}

/// Devices hear only a host at their own baud; the bus follows the rate the client sets.
#[test]
fn only_a_client_at_the_devices_baud_is_heard() {
    let sim = PtySim::start(spec_at(57_600));
    let mut ping = [0u8; 16];
    let n = encode::ping(&mut ping, 1).unwrap();
    let mut c = Client::open(&sim.path, 1_000_000);
    c.f.write_all(&ping[..n]).unwrap();
    // Generous: at 57 600 baud the reply would take under 5 ms.
    let heard = c.read_n(1, Duration::from_millis(300));
    assert!(heard.is_empty(), "heard at the wrong baud: {heard:02X?}");
    set_baud(c.f.as_raw_fd(), 57_600);
    c.flush_input();
    c.f.write_all(&ping[..n]).unwrap();
    assert_eq!(c.read_n(status_len(3), Duration::from_secs(10)).len(), status_len(3));
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let k = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[k]
}

/// The round-trip study of sim/README.md:
/// `cargo test -p gonio-sim --test it pty::round_trip_study -- --ignored --nocapture`
#[test]
#[ignore = "a measurement, not a check: prints the figures of sim/README.md"]
fn round_trip_study() {
    let n: usize =
        std::env::var("GONIO_STUDY_PINGS").ok().and_then(|v| v.parse().ok()).unwrap_or(2000);
    for baud in [1_000_000, 57_600] {
        let sim = PtySim::start(spec_at(baud));
        let mut c = Client::open(&sim.path, baud);
        let mut late = ping_lateness(&mut c, &sim.spec, n);
        late.sort_by(f64::total_cmp);
        let us = |v: f64| v * 1e6;
        println!(
            "{baud} baud, {n} pings, lateness vs the physical timeline: min {:.0} µs, p50 {:.0} µs, \
             p90 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
            us(late[0]),
            us(percentile(&late, 0.5)),
            us(percentile(&late, 0.9)),
            us(percentile(&late, 0.99)),
            us(late[n - 1]),
        );
        let span = Duration::from_secs(10);
        let cpu = sim.cpu_during(span);
        println!(
            "{baud} baud, client holding the port silent: {:.1} ms of CPU in {} s ({:.3} % of a core)",
            cpu.as_secs_f64() * 1e3,
            span.as_secs(),
            100.0 * cpu.as_secs_f64() / span.as_secs_f64()
        );
    }
}
