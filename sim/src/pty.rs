//! The pseudo-terminal transport: a raw-mode pty pair whose slave path (`/dev/pts/N`) any
//! serial client opens (the ROBOTIS SDK, pyserial, the gonio controller), and whose master side
//! the simulator reads and writes asynchronously. Survives clients opening and closing: while no
//! client holds the slave, reads see EIO and wait; writes are discarded. Owns only the bytes.

use std::ffi::CStr;
use std::future::Future;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::task::{ready, Context, Poll};
use std::time::Duration;

use tokio::io::unix::AsyncFd;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

/// How often a master with no client re-checks for one.
const NO_CLIENT_RETRY: Duration = Duration::from_millis(10);

/// The master side of a pty pair, as an async byte stream.
pub struct PtyMaster {
    fd: AsyncFd<OwnedFd>,
    slave: PathBuf,
    wait: Option<Pin<Box<tokio::time::Sleep>>>,
}

fn last_os_error(what: &str) -> io::Error {
    let e = io::Error::last_os_error();
    io::Error::new(e.kind(), format!("{what}: {e}"))
}

/// Puts the terminal on `fd` in raw mode (no echo, no line editing, no translation, 8N1).
fn make_raw(fd: RawFd) -> io::Result<()> {
    // SAFETY: `t` is a plain C struct that tcgetattr fills completely before it is read; `fd`
    // is an open descriptor owned by the caller for the duration of the calls.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(fd, &mut t) != 0 {
            return Err(last_os_error("tcgetattr"));
        }
        libc::cfmakeraw(&mut t);
        t.c_cflag |= libc::CLOCAL | libc::CREAD;
        t.c_cc[libc::VMIN] = 1;
        t.c_cc[libc::VTIME] = 0;
        if libc::tcsetattr(fd, libc::TCSANOW, &t) != 0 {
            return Err(last_os_error("tcsetattr"));
        }
    }
    Ok(())
}

impl PtyMaster {
    /// Opens a new pty pair in raw mode. Must be called inside a tokio runtime.
    pub fn open() -> io::Result<Self> {
        // SAFETY: plain libc calls; every returned descriptor is checked and owned exactly once
        // (the master by `OwnedFd`, the temporary slave closed below); `ptsname_r` writes at
        // most `buf.len()` bytes including the terminating NUL.
        let (master, slave) = unsafe {
            let fd = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_NONBLOCK);
            if fd < 0 {
                return Err(last_os_error("posix_openpt"));
            }
            let master = OwnedFd::from_raw_fd(fd);
            if libc::grantpt(fd) != 0 {
                return Err(last_os_error("grantpt"));
            }
            if libc::unlockpt(fd) != 0 {
                return Err(last_os_error("unlockpt"));
            }
            let mut buf = [0 as libc::c_char; 128];
            if libc::ptsname_r(fd, buf.as_mut_ptr(), buf.len()) != 0 {
                return Err(last_os_error("ptsname_r"));
            }
            let slave = CStr::from_ptr(buf.as_ptr()).to_string_lossy().into_owned();
            (master, PathBuf::from(slave))
        };
        // Raw mode lives on the slave side's termios; open it once to set it (it persists
        // while the master is open), then close it so clients come and go freely.
        let c = std::ffi::CString::new(slave.as_os_str().as_encoded_bytes())
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "pty path has a NUL"))?;
        // SAFETY: `c` is a valid NUL-terminated path; the descriptor is owned by `OwnedFd`.
        let sfd = unsafe { libc::open(c.as_ptr(), libc::O_RDWR | libc::O_NOCTTY) };
        if sfd < 0 {
            return Err(last_os_error("open pty slave"));
        }
        // SAFETY: `sfd` was just returned by open and is owned only here.
        let sfd = unsafe { OwnedFd::from_raw_fd(sfd) };
        make_raw(sfd.as_raw_fd())?;
        drop(sfd);
        // SAFETY: `master` is an open descriptor that the `AsyncFd` owns from here on; it is
        // neither closed nor replaced while registered (OwnedFd's raw fd never changes).
        let fd = unsafe { AsyncFd::register(master) }?;
        Ok(PtyMaster { fd, slave, wait: None })
    }

    /// The slave path clients open (e.g. `/dev/pts/3`).
    pub fn slave_path(&self) -> &Path {
        &self.slave
    }

    /// True while no client holds the slave open (the master polls as hung up).
    fn no_client(&self) -> bool {
        let mut p = libc::pollfd { fd: self.fd.get_ref().as_raw_fd(), events: 0, revents: 0 };
        // SAFETY: one valid pollfd, zero timeout.
        let n = unsafe { libc::poll(&mut p, 1, 0) };
        n > 0 && p.revents & libc::POLLHUP != 0
    }

    fn wait_for_client(&mut self, cx: &mut Context<'_>) -> Poll<()> {
        let sleep = self.wait.get_or_insert_with(|| Box::pin(tokio::time::sleep(NO_CLIENT_RETRY)));
        ready!(sleep.as_mut().poll(cx));
        self.wait = None;
        Poll::Ready(())
    }
}

impl AsyncRead for PtyMaster {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        loop {
            if this.wait.is_some() {
                ready!(this.wait_for_client(cx));
            }
            let mut guard = ready!(this.fd.poll_read_ready(cx))?;
            let unfilled = buf.initialize_unfilled();
            let res = guard.try_io(|fd| {
                // SAFETY: reads at most `unfilled.len()` bytes into a valid, initialized buffer.
                let n = unsafe {
                    libc::read(fd.as_raw_fd(), unfilled.as_mut_ptr().cast(), unfilled.len())
                };
                if n < 0 {
                    Err(io::Error::last_os_error())
                } else {
                    Ok(n as usize)
                }
            });
            match res {
                Ok(Ok(n)) if n > 0 => {
                    buf.advance(n);
                    return Poll::Ready(Ok(()));
                }
                // 0 bytes or EIO: no client holds the slave. Wait, then look again.
                Ok(Ok(_)) => guard.clear_ready(),
                Ok(Err(e)) if e.raw_os_error() == Some(libc::EIO) => guard.clear_ready(),
                Ok(Err(e)) if e.kind() == io::ErrorKind::Interrupted => continue,
                Ok(Err(e)) => return Poll::Ready(Err(e)),
                Err(_would_block) => continue,
            }
            this.wait = Some(Box::pin(tokio::time::sleep(NO_CLIENT_RETRY)));
        }
    }
}

impl AsyncWrite for PtyMaster {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        data: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        if this.no_client() {
            // Bytes sent with nobody listening are lost, as on a bus with no host attached
            // (the kernel would otherwise hand them to the next client).
            return Poll::Ready(Ok(data.len()));
        }
        loop {
            let mut guard = ready!(this.fd.poll_write_ready(cx))?;
            let res = guard.try_io(|fd| {
                // SAFETY: writes at most `data.len()` bytes from a valid buffer.
                let n = unsafe { libc::write(fd.as_raw_fd(), data.as_ptr().cast(), data.len()) };
                if n < 0 {
                    Err(io::Error::last_os_error())
                } else {
                    Ok(n as usize)
                }
            });
            match res {
                Ok(Ok(n)) => return Poll::Ready(Ok(n)),
                // No client: the bytes go nowhere, as on a bus with no host attached.
                Ok(Err(e)) if e.raw_os_error() == Some(libc::EIO) => {
                    return Poll::Ready(Ok(data.len()))
                }
                Ok(Err(e)) if e.kind() == io::ErrorKind::Interrupted => continue,
                Ok(Err(e)) => return Poll::Ready(Err(e)),
                Err(_would_block) => continue,
            }
        }
    }

    fn poll_flush(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }

    fn poll_shutdown(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    fn open_client(p: &Path) -> std::fs::File {
        std::fs::OpenOptions::new().read(true).write(true).open(p).unwrap()
    }

    #[tokio::test]
    async fn bytes_pass_raw_both_ways_and_clients_come_and_go() {
        let mut m = PtyMaster::open().unwrap();
        let path = m.slave_path().to_path_buf();
        // Bytes a cooked tty would translate or swallow: CR, ^C, ^D, 0xFF, NUL.
        let bytes = [0x0D, 0x03, 0x04, 0xFF, 0x00, 0x0A, 0x7F, 0x11, 0x13];
        for round in 0..3 {
            let mut c = open_client(&path);
            c.write_all(&bytes).unwrap();
            let mut got = vec![0u8; bytes.len()];
            tokio::time::timeout(Duration::from_secs(5), m.read_exact(&mut got))
                .await
                .unwrap()
                .unwrap();
            assert_eq!(got, bytes, "round {round}");
            m.write_all(&bytes).await.unwrap();
            let mut back = vec![0u8; bytes.len()];
            let c2 = c.try_clone().unwrap();
            let back = tokio::task::spawn_blocking(move || {
                let mut c2 = c2;
                c2.read_exact(&mut back).map(|_| back)
            })
            .await
            .unwrap()
            .unwrap();
            assert_eq!(back, bytes, "no echo, no translation (round {round})");
            drop(c);
            // No client now: writes vanish and a read just waits.
            m.write_all(b"nobody").await.unwrap();
            let mut one = [0u8; 1];
            let r = tokio::time::timeout(Duration::from_millis(50), m.read(&mut one)).await;
            assert!(r.is_err(), "read with no client should wait, got {r:?}");
        }
    }
}
