//! The pseudo-terminal transport: a raw-mode pty pair whose slave path (`/dev/pts/N`) any
//! serial client opens (the ROBOTIS SDK, pyserial, the gonio controller), and whose master side
//! the simulator reads and writes asynchronously, waking only when bytes or a client arrive
//! (inotify on the slave: no polling, no busy loop). Writes with no client are discarded. It
//! also reports the line rate the client set. Owns only the bytes, not their timing (`link`).

use std::ffi::{CStr, CString};
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::task::{ready, Context, Poll};

use tokio::io::unix::AsyncFd;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

/// The master side of a pty pair, as an async byte stream.
pub struct PtyMaster {
    /// Registered with the reactor while a client holds the slave; `None` after a hang-up
    /// (tokio keeps a hang-up's "closed" readiness for the life of a registration, so a
    /// registration that saw one would report readable forever: it is dropped and renewed).
    fd: Option<AsyncFd<OwnedFd>>,
    /// The master descriptor while unregistered.
    idle: Option<OwnedFd>,
    /// inotify on the slave path: wakes the master when a client opens it.
    opens: AsyncFd<OwnedFd>,
    slave: PathBuf,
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

/// Sets the line rate stored in the terminal on `fd` (a pty ignores it; clients read it).
#[cfg(target_os = "linux")]
fn set_speed(fd: RawFd, baud: u32) -> io::Result<()> {
    // SAFETY: `t` is filled by TCGETS2 before it is changed and written back with TCSETS2.
    unsafe {
        let mut t: libc::termios2 = std::mem::zeroed();
        if libc::ioctl(fd, libc::TCGETS2, &mut t) != 0 {
            return Err(last_os_error("TCGETS2"));
        }
        t.c_cflag &= !libc::CBAUD;
        t.c_cflag |= libc::BOTHER;
        t.c_ispeed = baud;
        t.c_ospeed = baud;
        if libc::ioctl(fd, libc::TCSETS2, &t) != 0 {
            return Err(last_os_error("TCSETS2"));
        }
    }
    Ok(())
}

#[cfg(not(target_os = "linux"))]
fn set_speed(_fd: RawFd, _baud: u32) -> io::Result<()> {
    Ok(())
}

/// The line rate (baud) a client set on the slave, read through the master (on Linux the
/// master's terminal ioctls reach the slave's settings).
#[cfg(target_os = "linux")]
fn line_speed(fd: RawFd) -> Option<u32> {
    // SAFETY: TCGETS2 fills the plain C struct `t` completely; `fd` is open.
    unsafe {
        let mut t: libc::termios2 = std::mem::zeroed();
        (libc::ioctl(fd, libc::TCGETS2, &mut t) == 0).then_some(t.c_ospeed)
    }
}

#[cfg(not(target_os = "linux"))]
fn line_speed(_fd: RawFd) -> Option<u32> {
    None
}

/// True while no client holds the slave open (the master polls as hung up).
fn hung_up(fd: RawFd) -> bool {
    let mut p = libc::pollfd { fd, events: 0, revents: 0 };
    // SAFETY: one valid pollfd, zero timeout.
    let n = unsafe { libc::poll(&mut p, 1, 0) };
    n > 0 && p.revents & libc::POLLHUP != 0
}

fn nonblocking_read(fd: RawFd, buf: &mut [u8]) -> io::Result<usize> {
    // SAFETY: reads at most `buf.len()` bytes into a valid, initialized buffer.
    let n = unsafe { libc::read(fd, buf.as_mut_ptr().cast(), buf.len()) };
    if n < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(n as usize)
    }
}

/// An inotify descriptor watching `path` for opens (non-blocking).
fn watch_opens(path: &CStr) -> io::Result<OwnedFd> {
    // SAFETY: plain libc calls on a fresh descriptor owned by `OwnedFd`; `path` is a valid
    // NUL-terminated string.
    unsafe {
        let fd = libc::inotify_init1(libc::IN_NONBLOCK | libc::IN_CLOEXEC);
        if fd < 0 {
            return Err(last_os_error("inotify_init1"));
        }
        let fd = OwnedFd::from_raw_fd(fd);
        if libc::inotify_add_watch(fd.as_raw_fd(), path.as_ptr(), libc::IN_OPEN) < 0 {
            return Err(last_os_error("inotify_add_watch on the pty slave"));
        }
        Ok(fd)
    }
}

impl PtyMaster {
    /// Opens a new pty pair in raw mode at `baud` (the rate a client that sets none sees).
    /// Must be called inside a tokio runtime.
    pub fn open_at(baud: u32) -> io::Result<Self> {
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
        let c = CString::new(slave.as_os_str().as_encoded_bytes())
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
        set_speed(master.as_raw_fd(), baud)?;
        // SAFETY (both registrations): each descriptor is owned by its `AsyncFd`, neither closed
        // nor replaced while registered (`into_inner` gives it back before it is re-registered).
        let opens = unsafe { AsyncFd::register(watch_opens(&c)?) }?;
        Ok(PtyMaster { fd: None, idle: Some(master), opens, slave })
    }

    /// Opens a new pty pair in raw mode at 1 000 000 baud. Must be called inside a tokio
    /// runtime.
    pub fn open() -> io::Result<Self> {
        Self::open_at(1_000_000)
    }

    /// The slave path clients open (e.g. `/dev/pts/3`).
    pub fn slave_path(&self) -> &Path {
        &self.slave
    }

    fn raw(&self) -> RawFd {
        match (&self.fd, &self.idle) {
            (Some(fd), _) => fd.get_ref().as_raw_fd(),
            (None, Some(fd)) => fd.as_raw_fd(),
            (None, None) => -1,
        }
    }

    /// The line rate the client set (bits/s), when the platform tells.
    pub fn line_baud(&self) -> Option<u32> {
        line_speed(self.raw())
    }

    /// Sets the line rate stored in the slave's settings (what a client that sets none sees).
    pub fn set_line_baud(&mut self, baud: u32) -> io::Result<()> {
        set_speed(self.raw(), baud)
    }

    /// A second descriptor of the master, for asking the line rate from another task.
    pub fn baud_probe(&self) -> io::Result<BaudProbe> {
        // SAFETY: dup of an open descriptor; the new one is owned by `OwnedFd`.
        let fd = unsafe { libc::dup(self.raw()) };
        if fd < 0 {
            return Err(last_os_error("dup pty master"));
        }
        // SAFETY: `fd` was just returned by dup and is owned only here.
        Ok(BaudProbe(unsafe { OwnedFd::from_raw_fd(fd) }))
    }

    /// Drops the reactor registration after a hang-up (see [`PtyMaster::fd`]).
    fn unregister(&mut self) {
        if let Some(fd) = self.fd.take() {
            self.idle = Some(fd.into_inner());
        }
    }

    /// Ready once a client holds the slave: registers the master with the reactor. Without a
    /// client it sleeps on inotify until an open of the slave.
    fn poll_client(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        loop {
            if self.fd.is_some() {
                return Poll::Ready(Ok(()));
            }
            // Forget opens seen so far, then look: an open after this look leaves an event.
            let mut events = [0u8; 1024];
            while let Ok(n) = nonblocking_read(self.opens.get_ref().as_raw_fd(), &mut events) {
                if n == 0 {
                    break;
                }
            }
            let Some(master) = self.idle.take() else {
                return Poll::Ready(Err(io::Error::other("pty master lost")));
            };
            if !hung_up(master.as_raw_fd()) {
                self.fd = Some(unsafe { AsyncFd::register(master) }?);
                return Poll::Ready(Ok(()));
            }
            self.idle = Some(master);
            let mut guard = ready!(self.opens.poll_read_ready(cx))?;
            guard.clear_ready();
        }
    }
}

/// A descriptor of a pty master that tells the line rate its client set.
pub struct BaudProbe(OwnedFd);

impl BaudProbe {
    /// The line rate the client set (bits/s), when the platform tells.
    pub fn baud(&self) -> Option<u32> {
        line_speed(self.0.as_raw_fd())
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
            ready!(this.poll_client(cx))?;
            let Some(fd) = this.fd.as_ref() else { continue };
            let mut guard = ready!(fd.poll_read_ready(cx))?;
            let unfilled = buf.initialize_unfilled();
            match guard.try_io(|fd| nonblocking_read(fd.as_raw_fd(), unfilled)) {
                Ok(Ok(n)) if n > 0 => {
                    buf.advance(n);
                    return Poll::Ready(Ok(()));
                }
                // 0 bytes or EIO: the client closed the slave. Wait for the next one.
                Ok(Ok(_)) => this.unregister(),
                Ok(Err(e)) if e.raw_os_error() == Some(libc::EIO) => this.unregister(),
                Ok(Err(e)) if e.kind() == io::ErrorKind::Interrupted => {}
                Ok(Err(e)) => return Poll::Ready(Err(e)),
                Err(_would_block) => {}
            }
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
        loop {
            // Bytes sent with nobody listening are lost, as on a bus with no host attached
            // (the kernel would otherwise hand them to the next client).
            let Some(fd) = this.fd.as_ref().filter(|fd| !hung_up(fd.get_ref().as_raw_fd())) else {
                return Poll::Ready(Ok(data.len()));
            };
            let mut guard = ready!(fd.poll_write_ready(cx))?;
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
    use std::time::Duration;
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

    #[tokio::test]
    async fn the_line_rate_is_the_clients() {
        let m = PtyMaster::open_at(57_600).unwrap();
        assert_eq!(m.line_baud(), Some(57_600), "a client that sets no rate sees the bus's");
        let c = open_client(m.slave_path());
        set_speed(c.as_raw_fd(), 1_000_000).unwrap();
        assert_eq!(m.baud_probe().unwrap().baud(), Some(1_000_000));
    }
}
