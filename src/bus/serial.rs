//! The real serial port (USB–RS485/TTL adapter) as a [`Transport`], through `serialport`
//! without blocking the tokio runtime. Owns the threading; the protocol is the client's.
//!
//! Design: `serialport` is blocking, so the port is driven by two dedicated OS threads — a
//! reader that blocks in `read` (short timeout, to notice shutdown) and forwards chunks over
//! an unbounded tokio channel, and a writer that executes write and input-flush commands in
//! order. Writes and flushes share one FIFO, so a flush always happens before the instruction
//! queued after it. Bytes the reader had already pulled off the port are dropped from the
//! channel on flush; a reply still in flight at that instant arrives later and is rejected as
//! stale by the client (ID, length and CRC checks). The threads end when the transport drops.

use super::Transport;
use std::io::{self, Read, Write};
use std::pin::Pin;
use std::sync::mpsc as std_mpsc;
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::sync::mpsc;

/// How long the reader thread blocks per `read` before checking for shutdown.
const READ_POLL: Duration = Duration::from_millis(20);

enum Cmd {
    Write(Vec<u8>),
    ClearInput,
}

/// A serial port opened for the bus.
pub struct SerialTransport {
    rx: mpsc::UnboundedReceiver<io::Result<Vec<u8>>>,
    pending: Vec<u8>,
    cmd: std_mpsc::Sender<Cmd>,
    path: String,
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

impl SerialTransport {
    /// Opens `path` at `baud`, 8N1, raw.
    pub fn open(path: &str, baud: u32) -> io::Result<Self> {
        let mut port =
            serialport::new(path, baud).timeout(READ_POLL).open().map_err(|e| io_err(path, e))?;
        let mut reader = port.try_clone().map_err(|e| io_err(path, e))?;
        let (data_tx, rx) = mpsc::unbounded_channel();
        let (cmd, cmd_rx) = std_mpsc::channel::<Cmd>();
        let errors = data_tx.clone();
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
        std::thread::Builder::new().name("gonio-serial-tx".into()).spawn(move || {
            for c in cmd_rx {
                let r = match c {
                    Cmd::Write(bytes) => port.write_all(&bytes).and_then(|()| port.flush()),
                    Cmd::ClearInput => {
                        port.clear(serialport::ClearBuffer::Input).map_err(io::Error::other)
                    }
                };
                if let Err(e) = r {
                    let _ = errors.send(Err(e));
                    return;
                }
            }
        })?;
        Ok(SerialTransport { rx, pending: Vec::new(), cmd, path: path.to_string() })
    }

    /// The device path this transport opened.
    pub fn path(&self) -> &str {
        &self.path
    }

    fn closed(&self) -> io::Error {
        io::Error::new(io::ErrorKind::BrokenPipe, format!("serial port {} closed", self.path))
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
        match this.cmd.send(Cmd::Write(data.to_vec())) {
            Ok(()) => Poll::Ready(Ok(data.len())),
            Err(_) => Poll::Ready(Err(this.closed())),
        }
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
        self.cmd.send(Cmd::ClearInput).map_err(|_| self.closed())?;
        Ok(n)
    }
}
