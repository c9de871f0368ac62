//! The byte transport under the bus client: any tokio `AsyncRead + AsyncWrite` stream that can
//! also discard input already received ("flush input before each instruction"). Implemented for
//! the simulator's in-process port and for tokio duplex streams (tests); the serial port is in
//! `serial`. Owns no protocol.

use std::io;
use std::pin::Pin;
use std::task::{Context, Poll, Waker};
use tokio::io::{AsyncRead, AsyncWrite, DuplexStream, ReadBuf};

/// A half-duplex bus as a byte stream.
pub trait Transport: AsyncRead + AsyncWrite + Send + Unpin {
    /// Discards every byte received but not yet read; returns how many were dropped.
    fn clear_input(&mut self) -> io::Result<usize>;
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
}
