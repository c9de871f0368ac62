//! A `command` camera session's private temporary directory (`gonio-camera-<pid>-…`): made at
//! the session's start, removed on drop and at process exit, and the sweep of those a process
//! that died without either (power loss, `kill -9`) left behind. Owns those directories only;
//! not what the camera program writes into them (`command`).

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use super::CameraError;

/// The name every session directory starts with, followed by `<pid>-`.
pub const PREFIX: &str = "gonio-camera-";

/// The name every file the session writes starts with (`frame-000001.png`, and whatever the
/// camera program derives from `{out}`).
pub(super) const FILE_PREFIX: &str = "frame-";

/// The session directories of this process not yet removed, for the exit hook.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// A private directory for one camera session's `{out}` files, removed with its contents on
/// drop, or at exit when the process ends without dropping it (a thread still holding it).
pub(super) struct SessionDir {
    pub(super) path: PathBuf,
}

impl SessionDir {
    /// Sweeps the stale session directories of `std::env::temp_dir()` ([`sweep_stale`]), then
    /// creates this session's.
    pub(super) fn create() -> Result<Self, CameraError> {
        use std::sync::atomic::{AtomicU64, Ordering};
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let base = std::env::temp_dir();
        for path in sweep_stale(&base) {
            tracing::info!("removed a stale camera temp dir {}", path.display());
        }
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        let mut last_err = None;
        for _ in 0..16 {
            let n = COUNTER.fetch_add(1, Ordering::Relaxed);
            let path = base.join(format!("{PREFIX}{}-{nanos:09}-{n}", std::process::id()));
            let mut builder = std::fs::DirBuilder::new();
            #[cfg(unix)]
            std::os::unix::fs::DirBuilderExt::mode(&mut builder, 0o700);
            match builder.create(&path) {
                Ok(()) => {
                    remove_at_exit(&path);
                    return Ok(Self { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    last_err = Some((path, e))
                }
                Err(source) => return Err(CameraError::TempDir { path, source }),
            }
        }
        let (path, source) =
            last_err.unwrap_or_else(|| (base, std::io::Error::other("no attempt made")));
        Err(CameraError::TempDir { path, source })
    }
}

impl Drop for SessionDir {
    fn drop(&mut self) {
        if let Ok(mut live) = LIVE.lock() {
            live.retain(|p| p != &self.path);
        }
        if let Err(e) = std::fs::remove_dir_all(&self.path) {
            tracing::warn!("could not remove camera temp dir {}: {e}", self.path.display());
        }
    }
}

/// Registers `path` for removal at process exit (`atexit`, installed once): a process that
/// returns from `main` or calls `exit` while another thread still holds its camera (the
/// daemon's rig thread is never joined) removes the directory all the same.
fn remove_at_exit(path: &Path) {
    static HOOK: std::sync::Once = std::sync::Once::new();
    #[cfg(unix)]
    HOOK.call_once(|| {
        // SAFETY: registers a plain `extern "C"` function that takes nothing and never unwinds.
        unsafe {
            libc::atexit(remove_live);
        }
    });
    #[cfg(not(unix))]
    HOOK.call_once(|| {});
    if let Ok(mut live) = LIVE.lock() {
        live.push(path.to_path_buf());
    }
}

/// The exit hook: removes every session directory still registered. It must not panic (it
/// runs outside any Rust frame), so a lock held elsewhere at exit skips the removal; the next
/// session's sweep removes what is left.
#[cfg(unix)]
extern "C" fn remove_live() {
    if let Ok(mut live) = LIVE.try_lock() {
        for path in live.drain(..) {
            let _ = std::fs::remove_dir_all(path);
        }
    }
}

/// Removes the session directories directly in `base` that a dead process of ours left: an
/// entry is removed only when its name is `gonio-camera-<pid>-…` with `pid` not a live
/// process, it is a real directory (never a symlink, never followed) owned by this user, and
/// it holds nothing but regular files of this user named `frame-…`; anything else is kept as
/// it is (nothing inside is removed unless all of it may be). Returns the directories removed.
/// Every error (an unreadable `base`, another process sweeping the same entry) leaves the
/// entry where it is.
pub fn sweep_stale(base: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(base) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let path = entry.path();
        let Some(pid) = entry.file_name().to_str().and_then(session_pid) else {
            continue;
        };
        if pid == std::process::id() || process_alive(pid) {
            continue;
        }
        let Some(files) = own_session_files(&path) else {
            continue;
        };
        if files.iter().all(|f| std::fs::remove_file(f).is_ok())
            && std::fs::remove_dir(&path).is_ok()
        {
            removed.push(path);
        }
    }
    removed
}

/// The pid in a session directory's name `gonio-camera-<pid>-<rest>` (rest not empty).
fn session_pid(name: &str) -> Option<u32> {
    let (pid, rest) = name.strip_prefix(PREFIX)?.split_once('-')?;
    let digits = !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit());
    (digits && !rest.is_empty()).then(|| pid.parse().ok()).flatten().filter(|&p| p > 0)
}

/// The files of `dir` when it is a session directory this user may sweep: a directory (not a
/// symlink) of this user holding only this user's regular files named `frame-…`; else `None`.
fn own_session_files(dir: &Path) -> Option<Vec<PathBuf>> {
    let meta = std::fs::symlink_metadata(dir).ok()?;
    if !meta.file_type().is_dir() || !ours(&meta) {
        return None;
    }
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).ok()? {
        let entry = entry.ok()?;
        let meta = std::fs::symlink_metadata(entry.path()).ok()?;
        let named = entry.file_name().to_str().is_some_and(|n| n.starts_with(FILE_PREFIX));
        if !(named && meta.file_type().is_file() && ours(&meta)) {
            return None;
        }
        files.push(entry.path());
    }
    Some(files)
}

/// Whether this process's user owns the file `meta` describes.
fn ours(meta: &std::fs::Metadata) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        // SAFETY: geteuid(2) takes nothing and cannot fail.
        meta.uid() == unsafe { libc::geteuid() }
    }
    #[cfg(not(unix))]
    {
        let _ = meta;
        false
    }
}

/// Whether a process `pid` exists (of any user): `kill(pid, 0)` fails with `ESRCH` only when
/// there is none. Where that cannot be asked, every process counts as alive.
fn process_alive(pid: u32) -> bool {
    #[cfg(unix)]
    {
        let Ok(pid) = libc::pid_t::try_from(pid) else {
            return true;
        };
        // SAFETY: signal 0 only checks that the process exists; nothing is sent.
        let rc = unsafe { libc::kill(pid, 0) };
        rc == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
    }
    #[cfg(not(unix))]
    {
        let _ = pid;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::session_pid;

    #[test]
    fn only_a_pid_and_a_rest_name_a_session() {
        assert_eq!(session_pid("gonio-camera-123-000000001-0"), Some(123));
        assert_eq!(session_pid("gonio-camera-123-x"), Some(123));
        for name in [
            "gonio-camera-123",
            "gonio-camera-123-",
            "gonio-camera--1-x",
            "gonio-camera-0-x",
            "gonio-camera-12a-x",
            "gonio-camera-99999999999-x",
            "gonio-sim-123-x",
        ] {
            assert_eq!(session_pid(name), None, "{name}");
        }
    }
}
