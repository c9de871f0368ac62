//! The byte transport under the bus client: any tokio `AsyncRead + AsyncWrite` stream that can
//! also discard input already received ("flush input before each instruction"), and says how
//! much scheduling slack its replies need. Implemented for the simulator's in-process port and
//! for tokio duplex streams (tests); the serial port is in `serial`. Owns no protocol.

use super::timing::TIMEOUT_SLACK;
use std::io;
use std::pin::Pin;
use std::task::{Context, Poll, Waker};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, DuplexStream, ReadBuf};

/// A half-duplex bus as a byte stream.
pub trait Transport: AsyncRead + AsyncWrite + Send + Unpin {
    /// Discards every byte received but not yet read; returns how many were dropped.
    fn clear_input(&mut self) -> io::Result<usize>;

    /// Slack added to every timeout for the time the OS and runtime take to hand a reply
    /// over (in-process: tokio's 1 ms timer, [`TIMEOUT_SLACK`]).
    fn timeout_slack(&self) -> Duration {
        TIMEOUT_SLACK
    }

    /// The adapter latency the transport measured (a USB adapter's latency timer), if any.
    fn adapter_latency(&self) -> Option<Duration> {
        None
    }

    /// Changes the line rate on the open port (for `gonio scan`); unsupported by default.
    fn set_baud(&mut self, baud: u32) -> io::Result<()> {
        Err(io::Error::new(
            io::ErrorKind::Unsupported,
            format!("this bus transport cannot change its rate (to {baud} baud)"),
        ))
    }
}

impl Transport for gonio_sim::SimPort {
    fn clear_input(&mut self) -> io::Result<usize> {
        Ok(gonio_sim::SimPort::clear_input(self))
    }
}

/// Drains whatever a stream has ready now, without waiting.
fn drain_ready<R: AsyncRead + Unpin>(r: &mut R) -> io::Result<usize> {
    let mut cx = Context::from_waker(Waker::noop());
    let mut scratch = [0u8; 512];
    let mut n = 0;
    loop {
        let mut rb = ReadBuf::new(&mut scratch);
        match Pin::new(&mut *r).poll_read(&mut cx, &mut rb) {
            Poll::Ready(Ok(())) if !rb.filled().is_empty() => n += rb.filled().len(),
            Poll::Ready(Err(e)) => return Err(e),
            _ => return Ok(n),
        }
    }
}

impl Transport for DuplexStream {
    fn clear_input(&mut self) -> io::Result<usize> {
        drain_ready(self)
    }
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn clear_input(&mut self) -> io::Result<usize> {
        (**self).clear_input()
    }
    fn timeout_slack(&self) -> Duration {
        (**self).timeout_slack()
    }
    fn adapter_latency(&self) -> Option<Duration> {
        (**self).adapter_latency()
    }
    fn set_baud(&mut self, baud: u32) -> io::Result<()> {
        (**self).set_baud(baud)
    }
}
