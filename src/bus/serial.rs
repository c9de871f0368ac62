//! The real serial port (USB–RS485/TTL adapter) as a [`Transport`], through `serialport`
//! without blocking the tokio runtime: threading, line-rate changes on the open port, and the
//! adapter's latency timer (Linux FTDI, from sysfs). The protocol is the client's.
//!
//! Design: `serialport` is blocking, so the port is driven by two dedicated OS threads — a
//! reader that blocks in `read` (short timeout, to notice shutdown) and forwards chunks over
//! an unbounded tokio channel, and a writer that executes write, input-flush and baud commands
//! in order. They share one FIFO, so a flush always happens before the instruction queued
//! after it. Bytes the reader had already pulled off the port are dropped from the channel on
//! flush; a reply still in flight at that instant arrives later and is rejected as stale by
//! the client (ID, length and CRC checks). Dropping the transport joins both threads, so the
//! port (and its exclusive lock) is released when `drop` returns.

use super::timing::SERIAL_SLACK;
use super::Transport;
use std::io::{self, Read, Write};
use std::path::Path;
use std::pin::Pin;
use std::sync::mpsc as std_mpsc;
use std::task::{Context, Poll};
use std::thread::JoinHandle;
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::sync::mpsc;

/// How long the reader thread blocks per `read` before checking for shutdown.
const READ_POLL: Duration = Duration::from_millis(20);

/// Where Linux lists USB serial adapters (FTDI's `latency_timer` is in each one's folder).
const USB_SERIAL_SYSFS: &str = "/sys/bus/usb-serial/devices";

/// Largest adapter latency that does not slow a bus transaction down noticeably.
pub const MAX_GOOD_LATENCY: Duration = Duration::from_millis(1);

enum Cmd {
    Write(Vec<u8>),
    ClearInput,
    SetBaud(u32, std_mpsc::Sender<io::Result<()>>),
}

/// A serial port opened for the bus.
pub struct SerialTransport {
    rx: mpsc::UnboundedReceiver<io::Result<Vec<u8>>>,
    pending: Vec<u8>,
    cmd: Option<std_mpsc::Sender<Cmd>>,
    threads: Vec<JoinHandle<()>>,
    path: String,
    latency_timer: Option<Duration>,
}

fn io_err(path: &str, e: serialport::Error) -> io::Error {
    let kind = match e.kind() {
        serialport::ErrorKind::NoDevice => io::ErrorKind::NotFound,
        serialport::ErrorKind::InvalidInput => io::ErrorKind::InvalidInput,
        serialport::ErrorKind::Io(k) => k,
        _ => io::ErrorKind::Other,
    };
    io::Error::new(kind, format!("serial port {path}: {e}"))
}

/// The USB serial device name behind `path` (`/dev/ttyUSB0`, or a `/dev/serial/by-id/…`
/// link to one), when it is one.
pub fn usb_serial_name(path: &Path) -> Option<String> {
    let real = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let name = real.file_name()?.to_str()?;
    name.starts_with("ttyUSB").then(|| name.to_string())
}

/// The FTDI latency timer of USB serial device `tty` under `sysfs` (the folder of
/// [`USB_SERIAL_SYSFS`]), when the driver has one. `Err` names the file and what is wrong.
pub fn read_latency_timer(sysfs: &Path, tty: &str) -> Result<Option<Duration>, String> {
    let file = sysfs.join(tty).join("latency_timer");
    let text = match std::fs::read_to_string(&file) {
        Ok(t) => t,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None), // not an FTDI chip
        Err(e) => return Err(format!("{}: {e}", file.display())),
    };
    let ms: u64 = text.trim().parse().map_err(|_| {
        format!("{}: {:?} is not a number of milliseconds", file.display(), text.trim())
    })?;
    Ok(Some(Duration::from_millis(ms)))
}

/// The warning for an adapter latency timer above [`MAX_GOOD_LATENCY`], with the one-line fix.
pub fn latency_warning(tty: &str, timer: Duration) -> Option<String> {
    (timer > MAX_GOOD_LATENCY).then(|| {
        format!(
            "{tty}: the USB adapter's latency timer is {} ms, which adds up to that much to every \
             bus transaction; set it to 1 ms: echo 1 | sudo tee {USB_SERIAL_SYSFS}/{tty}/latency_timer \
             (and bus.adapter_latency_ms = 1)",
            timer.as_millis()
        )
    })
}

impl SerialTransport {
    /// Opens `path` at `baud`, 8N1, raw. On Linux, for a `ttyUSB*` port, reads the FTDI
    /// latency timer and warns (tracing) when it is above 1 ms: see [`SerialTransport::warnings`].
    pub fn open(path: &str, baud: u32) -> io::Result<Self> {
        let mut port =
            serialport::new(path, baud).timeout(READ_POLL).open().map_err(|e| io_err(path, e))?;
        let mut reader = port.try_clone().map_err(|e| io_err(path, e))?;
        let (data_tx, rx) = mpsc::unbounded_channel();
        let (cmd, cmd_rx) = std_mpsc::channel::<Cmd>();
        let errors = data_tx.clone();
        let rx_thread =
            std::thread::Builder::new().name("gonio-serial-rx".into()).spawn(move || {
                let mut buf = [0u8; 512];
                loop {
                    match reader.read(&mut buf) {
                        Ok(0) => {}
                        Ok(n) => {
                            if data_tx.send(Ok(buf[..n].to_vec())).is_err() {
                                return;
                            }
                        }
                        Err(e) if e.kind() == io::ErrorKind::TimedOut => {}
                        Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                        Err(e) => {
                            let _ = data_tx.send(Err(e));
                            return;
                        }
                    }
                    if data_tx.is_closed() {
                        return;
                    }
                }
            })?;
        let tx_thread =
            std::thread::Builder::new().name("gonio-serial-tx".into()).spawn(move || {
                for c in cmd_rx {
                    let r = match c {
                        Cmd::Write(bytes) => port.write_all(&bytes).and_then(|()| port.flush()),
                        Cmd::ClearInput => {
                            port.clear(serialport::ClearBuffer::Input).map_err(io::Error::other)
                        }
                        Cmd::SetBaud(baud, done) => {
                            let r = port.set_baud_rate(baud).map_err(io::Error::other);
                            let _ = done.send(r);
                            Ok(())
                        }
                    };
                    if let Err(e) = r {
                        let _ = errors.send(Err(e));
                        return;
                    }
                }
            })?;
        let latency_timer = match usb_serial_name(Path::new(path)) {
            Some(tty) => match read_latency_timer(Path::new(USB_SERIAL_SYSFS), &tty) {
                Ok(t) => t,
                Err(e) => {
                    tracing::warn!("cannot read the USB adapter's latency timer: {e}");
                    None
                }
            },
            None => None,
        };
        let t = SerialTransport {
            rx,
            pending: Vec::new(),
            cmd: Some(cmd),
            threads: vec![rx_thread, tx_thread],
            path: path.to_string(),
            latency_timer,
        };
        for w in t.warnings() {
            tracing::warn!("{w}");
        }
        Ok(t)
    }

    /// The device path this transport opened.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The adapter's latency timer read at open (Linux FTDI `ttyUSB*` ports only).
    pub fn latency_timer(&self) -> Option<Duration> {
        self.latency_timer
    }

    /// What the CLI should tell the user about this port (the latency timer above 1 ms, with
    /// the fix). Also logged with `tracing::warn!` at open.
    pub fn warnings(&self) -> Vec<String> {
        let tty = usb_serial_name(Path::new(&self.path));
        match (tty, self.latency_timer) {
            (Some(tty), Some(t)) => latency_warning(&tty, t).into_iter().collect(),
            _ => Vec::new(),
        }
    }

    fn closed(&self) -> io::Error {
        io::Error::new(io::ErrorKind::BrokenPipe, format!("serial port {} closed", self.path))
    }

    fn command(&self, c: Cmd) -> io::Result<()> {
        match &self.cmd {
            Some(tx) => tx.send(c).map_err(|_| self.closed()),
            None => Err(self.closed()),
        }
    }
}

impl Drop for SerialTransport {
    /// Stops both threads and waits for them, so the port is closed when this returns.
    fn drop(&mut self) {
        self.cmd = None;
        self.rx.close();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl AsyncRead for SerialTransport {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        if this.pending.is_empty() {
            match this.rx.poll_recv(cx) {
                Poll::Pending => return Poll::Pending,
                Poll::Ready(None) => return Poll::Ready(Ok(())), // EOF: threads ended
                Poll::Ready(Some(Err(e))) => return Poll::Ready(Err(e)),
                Poll::Ready(Some(Ok(v))) => this.pending = v,
            }
        }
        let n = this.pending.len().min(buf.remaining());
        buf.put_slice(&this.pending[..n]);
        this.pending.drain(..n);
        Poll::Ready(Ok(()))
    }
}

impl AsyncWrite for SerialTransport {
    fn poll_write(
        self: Pin<&mut Self>,
        _: &mut Context<'_>,
        data: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        Poll::Ready(this.command(Cmd::Write(data.to_vec())).map(|()| data.len()))
    }
    fn poll_flush(self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }
    fn poll_shutdown(self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }
}

impl Transport for SerialTransport {
    fn clear_input(&mut self) -> io::Result<usize> {
        let mut n = std::mem::take(&mut self.pending).len();
        loop {
            match self.rx.try_recv() {
                Ok(Ok(v)) => n += v.len(),
                Ok(Err(e)) => return Err(e),
                Err(_) => break,
            }
        }
        self.command(Cmd::ClearInput)?;
        Ok(n)
    }

    fn timeout_slack(&self) -> Duration {
        SERIAL_SLACK
    }

    fn adapter_latency(&self) -> Option<Duration> {
        self.latency_timer
    }

    /// Changes the rate of the open port (after the writes queued before), waiting for it.
    fn set_baud(&mut self, baud: u32) -> io::Result<()> {
        let (done, wait) = std_mpsc::channel();
        self.command(Cmd::SetBaud(baud, done))?;
        let r = wait.recv().map_err(|_| self.closed())?;
        r.map_err(|e| {
            io::Error::new(e.kind(), format!("serial port {}: set {baud} baud: {e}", self.path))
        })?;
        // Whatever arrived at the old rate is noise at the new one.
        self.clear_input().map(drop)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_timer_from_sysfs_and_its_warning() {
        let dir = tempfile::tempdir().unwrap();
        let dev = dir.path().join("ttyUSB0");
        std::fs::create_dir(&dev).unwrap();
        assert_eq!(read_latency_timer(dir.path(), "ttyUSB0"), Ok(None), "no file: not FTDI");
        std::fs::write(dev.join("latency_timer"), "16\n").unwrap();
        let t = read_latency_timer(dir.path(), "ttyUSB0").unwrap().unwrap();
        assert_eq!(t, Duration::from_millis(16));
        let w = latency_warning("ttyUSB0", t).unwrap();
        assert!(w.contains("16 ms"), "{w}");
        assert!(
            w.contains("echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSB0/latency_timer"),
            "{w}"
        );
        assert_eq!(latency_warning("ttyUSB0", Duration::from_millis(1)), None);
        std::fs::write(dev.join("latency_timer"), "fast").unwrap();
        let e = read_latency_timer(dir.path(), "ttyUSB0").unwrap_err();
        assert!(e.contains("latency_timer") && e.contains("fast"), "{e}");
    }

    #[test]
    fn only_usb_serial_ports_have_a_latency_timer() {
        assert_eq!(usb_serial_name(Path::new("/dev/ttyUSB3")).as_deref(), Some("ttyUSB3"));
        assert_eq!(usb_serial_name(Path::new("/dev/pts/4")), None);
        assert_eq!(usb_serial_name(Path::new("/dev/ttyACM0")), None);
    }
}
