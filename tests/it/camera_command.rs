//! The `command` camera backend against a real external program: a tiny shell script that copies
//! images the test wrote beforehand (so the truth is the test's own pixels) to `{out}`. Checks
//! placeholder substitution, argv without a shell, pixel formats, the region of interest, and
//! every failure mode (non-zero exit, missing output, 8-bit data, timeout, values above full
//! scale). Real processes, so these tests run on the real tokio clock.

use std::path::{Path, PathBuf};

use gonio::camera::{Camera, CameraError, CommandCameraConfig, Frame, Roi};
use image::{ImageBuffer, Luma, Rgb, Rgba};

/// A directory with a space in its name (argv must keep it one word), holding the script and
/// the pre-made images.
struct Fixture {
    _tmp: tempfile::TempDir,
    dir: PathBuf,
}

impl Fixture {
    fn new() -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("cam dir");
        std::fs::create_dir(&dir).unwrap();
        Self { _tmp: tmp, dir }
    }

    /// Writes `script.sh` with `body` (run as `sh script EXPOSURE OUT`).
    fn script(&self, body: &str) -> String {
        let path = self.dir.join("script.sh");
        std::fs::write(&path, format!("#!/bin/sh\n{body}\n")).unwrap();
        format!("sh '{}' {{exposure_us}} {{out}}", path.display())
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

/// A 16-bit RGB test pattern that encodes the exposure and the pixel position.
fn pattern(exposure_us: u32, w: u32, h: u32) -> Frame {
    Frame::from_fn(w, h, |x, y| {
        Rgb([(exposure_us / 10) as u16, (100 * x + y) as u16, 40_000 + x as u16])
    })
}

fn camera(cmd: String) -> Camera {
    Camera::command(CommandCameraConfig::new(cmd)).unwrap()
}

/// Copies `$DIR/frame-<exposure>.<ext>` to `{out}`.
fn copy_script(f: &Fixture, ext: &str) -> String {
    f.script(&format!("cp \"{}/frame-$1.{ext}\" \"$2\"", f.dir.display()))
}

#[tokio::test]
async fn exposure_substitution_selects_the_frame() {
    let f = Fixture::new();
    for t in [1000u32, 4000, 16_000] {
        pattern(t, 6, 5).save(f.path(&format!("frame-{t}.png"))).unwrap();
    }
    let mut cam = camera(copy_script(&f, "png"));
    for t in [4000u32, 1000, 16_000] {
        let got = cam.capture(t).await.unwrap();
        assert_eq!(got, pattern(t, 6, 5), "exposure {t}");
    }
    let info = cam.info();
    assert_eq!(info.backend, "sh");
    assert_eq!(info.max_dn, u16::MAX);
}

#[tokio::test]
async fn exposure_in_seconds_and_literal_words() {
    let f = Fixture::new();
    // The script checks its arguments itself and writes the image only when they are right.
    pattern(7, 3, 3).save(f.path("ok.png")).unwrap();
    let script = f.path("args.sh");
    std::fs::write(
        &script,
        format!(
            "#!/bin/sh\n[ \"$1\" = 0.0125 ] && [ \"$2\" = 'a b' ] && [ \"$3\" = '$x' ] || {{ echo \"bad args: $*\" >&2; exit 9; }}\ncp \"{}\" \"$4\"\n",
            f.path("ok.png").display()
        ),
    )
    .unwrap();
    let cmd = format!("sh '{}' {{exposure_s}} \"a b\" '$x' {{out}}", script.display());
    let mut cam = camera(cmd);
    assert_eq!(cam.capture(12_500).await.unwrap(), pattern(7, 3, 3));
    // A different exposure makes the script complain: proves the value was substituted.
    let e = cam.capture(12_000).await.unwrap_err();
    assert!(
        matches!(&e, CameraError::Failed { stderr_tail, .. } if stderr_tail.contains("bad args: 0.012 a b $x")),
        "{e}"
    );
}

#[tokio::test]
async fn non_zero_exit_reports_status_and_stderr_tail() {
    let f = Fixture::new();
    let mut cam = camera(f.script("echo 'line one' >&2\necho 'PTP: camera not found' >&2\nexit 3"));
    let e = cam.capture(1000).await.unwrap_err();
    match &e {
        CameraError::Failed { program, status, stderr_tail } => {
            assert_eq!(program, "sh");
            assert!(status.contains('3'), "{status}");
            assert!(stderr_tail.ends_with("PTP: camera not found"), "{stderr_tail}");
        }
        other => panic!("wrong error: {other}"),
    }
    assert!(e.to_string().contains("camera not found"));
}

#[tokio::test]
async fn missing_output_is_an_error() {
    let f = Fixture::new();
    let mut cam = camera(f.script("echo 'saved to card instead' >&2\nexit 0"));
    let e = cam.capture(1000).await.unwrap_err();
    assert!(
        matches!(&e, CameraError::MissingOutput { stderr_tail, .. } if stderr_tail.contains("saved to card")),
        "{e}"
    );
}

#[tokio::test]
async fn eight_bit_images_are_refused() {
    let f = Fixture::new();
    ImageBuffer::<Rgb<u8>, _>::from_pixel(4, 4, Rgb([10, 20, 30]))
        .save(f.path("frame-1000.png"))
        .unwrap();
    ImageBuffer::<Luma<u8>, _>::from_pixel(4, 4, Luma([10]))
        .save(f.path("frame-2000.png"))
        .unwrap();
    let mut cam = camera(copy_script(&f, "png"));
    for (t, what) in [(1000, "8-bit RGB"), (2000, "8-bit gray")] {
        let e = cam.capture(t).await.unwrap_err();
        match &e {
            CameraError::UnsupportedPixels { found, .. } => assert_eq!(found, what),
            other => panic!("wrong error: {other}"),
        }
        assert!(e.to_string().contains("16-bit"), "{e}");
    }
}

#[tokio::test]
async fn gray_rgba_and_tiff_are_converted() {
    let f = Fixture::new();
    ImageBuffer::<Luma<u16>, _>::from_fn(4, 3, |x, y| Luma([1000 * x as u16 + y as u16]))
        .save(f.path("frame-1.png"))
        .unwrap();
    ImageBuffer::<Rgba<u16>, _>::from_fn(4, 3, |x, _| Rgba([x as u16, 2, 3, 0]))
        .save(f.path("frame-2.png"))
        .unwrap();
    pattern(30, 5, 4).save(f.path("frame-3.tiff")).unwrap();
    std::fs::copy(f.path("frame-3.tiff"), f.path("frame-3.png")).unwrap(); // content decides, not the name
    let mut cam = camera(copy_script(&f, "png"));
    let gray = cam.capture(1).await.unwrap();
    assert_eq!(gray.get_pixel(2, 1).0, [2001, 2001, 2001]);
    let rgba = cam.capture(2).await.unwrap();
    assert_eq!(rgba.get_pixel(3, 0).0, [3, 2, 3], "alpha dropped, even when transparent");
    assert_eq!(cam.capture(3).await.unwrap(), pattern(30, 5, 4));
}

#[tokio::test]
async fn roi_crops_and_is_checked() {
    let f = Fixture::new();
    pattern(100, 8, 6).save(f.path("frame-100.png")).unwrap();
    let mut cfg = CommandCameraConfig::new(copy_script(&f, "png"));
    cfg.settings.roi = Some(Roi { x: 2, y: 1, w: 3, h: 4 });
    let mut cam = Camera::command(cfg.clone()).unwrap();
    let got = cam.capture(100).await.unwrap();
    let full = pattern(100, 8, 6);
    assert_eq!(got.dimensions(), (3, 4));
    for (x, y, p) in got.enumerate_pixels() {
        assert_eq!(p, full.get_pixel(x + 2, y + 1));
    }
    cfg.settings.roi = Some(Roi { x: 6, y: 0, w: 3, h: 1 });
    let mut cam = Camera::command(cfg).unwrap();
    let e = cam.capture(100).await.unwrap_err();
    assert!(matches!(e, CameraError::RoiOutOfBounds { width: 8, height: 6, .. }), "{e}");
}

#[tokio::test]
async fn values_above_full_scale_name_max_dn() {
    let f = Fixture::new();
    pattern(100, 4, 4).save(f.path("frame-100.png")).unwrap(); // blue is 40,000+
    let mut cfg = CommandCameraConfig::new(copy_script(&f, "png"));
    cfg.settings.max_dn = 4095;
    let mut cam = Camera::command(cfg).unwrap();
    let e = cam.capture(100).await.unwrap_err();
    assert!(matches!(&e, CameraError::BadConfig { field: "max_dn", .. }), "{e}");
    assert_eq!(cam.info().max_dn, 4095);
}

#[tokio::test]
async fn a_hung_program_is_killed_at_the_timeout() {
    let f = Fixture::new();
    let marker = f.path("still-running");
    // A background child that would leave a mark after the timeout: killing only the script
    // would let it run on.
    let body = format!("(sleep 0.6; touch \"{}\") &\nsleep 30", marker.display());
    let mut cfg = CommandCameraConfig::new(f.script(&body));
    cfg.settings.timeout_s = 0.3;
    let mut cam = Camera::command(cfg).unwrap();
    let e = cam.capture(1000).await.unwrap_err();
    assert!(matches!(e, CameraError::Timeout { .. }), "{e}");
    tokio::time::sleep(std::time::Duration::from_millis(1000)).await;
    assert!(!marker.exists(), "the program's process group was not killed");
}

#[tokio::test]
async fn temp_dir_is_private_and_removed() {
    let f = Fixture::new();
    pattern(1, 2, 2).save(f.path("frame-1.png")).unwrap();
    let cam = CommandCameraConfig::new(copy_script(&f, "png"));
    let cam = gonio::camera::CommandCamera::new(cam).unwrap();
    let dir: PathBuf = cam.temp_dir().to_path_buf();
    assert!(dir.is_dir());
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        assert_eq!(std::fs::metadata(&dir).unwrap().permissions().mode() & 0o777, 0o700);
    }
    let mut cam = Camera::Command(cam);
    cam.capture(1).await.unwrap();
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "frames are deleted after reading");
    drop(cam);
    assert!(!Path::new(&dir).exists());
}

#[test]
fn bad_commands_are_rejected_up_front() {
    for (cmd, needle) in [
        ("gphoto2 --capture-image-and-download", "{out}"),
        ("cam {exposure_us} > {out}", "without a shell"),
        ("cam '{exposure_us} {out}", "unterminated"),
        ("cam {shutter} {out}", "unknown placeholder"),
    ] {
        let e = Camera::command(CommandCameraConfig::new(cmd)).err().unwrap();
        assert!(e.to_string().contains(needle), "{cmd}: {e}");
    }
}

#[tokio::test]
async fn a_missing_program_is_a_spawn_error() {
    let mut cam = camera("/nonexistent/gonio-test-camera {exposure_us} {out}".into());
    let e = cam.capture(1).await.unwrap_err();
    assert!(
        matches!(&e, CameraError::Spawn { program, .. } if program == "/nonexistent/gonio-test-camera"),
        "{e}"
    );
}

// ---------------------------------------------------------------------------------------------
// The hardware path's camera program: tests/camera/sim_camera.py against `gonio sim`'s socket

/// The simulated rig `gonio sim` runs, its camera socket served as `gonio sim` serves it
/// (`gonio_sim::serve::serve_camera`), the light switched on over its bus, and a command
/// camera running `tests/camera/sim_camera.py` against the socket, which also leaves the raw
/// socket bytes of each frame at `raw`. The program needs python3: without it the test fails
/// with the hint.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sim_camera_program_delivers_the_sockets_pixels_exactly() {
    let python = std::process::Command::new("python3").arg("--version").output();
    assert!(
        python.is_ok_and(|o| o.status.success()),
        "python3 is needed to run tests/camera/sim_camera.py: install it (apt-get install python3)"
    );
    let tmp = tempfile::tempdir().unwrap();
    let sock = tmp.path().join("camera.sock");
    let raw = tmp.path().join("frame.raw");
    let sim = gonio_sim::SimRig::start(gonio_sim::RigSpec::default()).unwrap();
    let _server = gonio_sim::serve::serve_camera(&sim, &sock).unwrap();
    sim.mount(gonio_sim::Mounted::Material(
        gonio_brdf::Material::preset("white-reference").unwrap(),
    ));
    let mut bus = gonio::bus::BusClient::new(sim.connect(), gonio::bus::BusTiming::default());
    bus.write(10, gonio_protocol::table::light::LED_ON.addr, &[1]).await.unwrap();
    // The camera arm (ID 2) off the light's direction: torque on, Goal Position 45° up.
    use gonio_protocol::table::x_series::{GOAL_POSITION, TORQUE_ENABLE};
    let cam_arm = sim.spec().axes.iter().find(|a| a.id == 2).unwrap().clone();
    let ticks_per_deg = 4096.0 / 360.0 * cam_arm.gear_ratio * cam_arm.sign;
    let goal = (f64::from(cam_arm.zero_ticks) + 45.0 * ticks_per_deg).round() as i32;
    bus.write(2, TORQUE_ENABLE.addr, &[1]).await.unwrap();
    bus.write(2, GOAL_POSITION.addr, &goal.to_le_bytes()).await.unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while sim.truth().blocked || sim.servo(2).is_some_and(|s| s.moving) {
        assert!(std::time::Instant::now() < deadline, "the camera arm did not get clear");
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/camera/sim_camera.py");
    let command = format!(
        "python3 '{}' --socket '{}' --exposure-us {{exposure_us}} --out {{out}} --raw '{}'",
        script.display(),
        sock.display(),
        raw.display()
    );
    let mut cfg = CommandCameraConfig::new(command);
    cfg.settings.max_dn = 4095;
    let mut cam = Camera::command(cfg).unwrap();
    for exposure_us in [2000u32, 8000] {
        let frame = cam.capture(exposure_us).await.unwrap();
        // The independent reader of what the socket sent: its bytes, u16 little-endian RGB.
        let bytes = std::fs::read(&raw).unwrap();
        let socket: Vec<u16> =
            bytes.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect();
        let info = sim.camera().sensor();
        assert_eq!(frame.dimensions(), (info.width, info.height));
        assert_eq!(
            frame.as_raw(),
            &socket,
            "PNG pixels differ from the socket's at {exposure_us} µs"
        );
        // Real 12-bit data, lit: well above the 64 DN offset, below 4096, and noisy.
        let max = *socket.iter().max().unwrap();
        let min = *socket.iter().min().unwrap();
        assert!(max <= 4095 && min > 64 + 100 && max > min, "{min}…{max} at {exposure_us} µs");
    }
    // A socket that is not there is the program's clear failure, not an empty frame.
    let mut cfg = CommandCameraConfig::new(format!(
        "python3 '{}' --socket '{}' --exposure-us {{exposure_us}} --out {{out}}",
        script.display(),
        tmp.path().join("absent.sock").display()
    ));
    cfg.settings.max_dn = 4095;
    let e = Camera::command(cfg).unwrap().capture(1000).await.unwrap_err();
    assert!(
        matches!(e, CameraError::Failed { .. }) && e.to_string().contains("absent.sock"),
        "{e}"
    );
    sim.shutdown();
}

// ---- the session's temporary directory --------------------------------------------------------

const SESSION_CHILD_ENV: &str = "GONIO_CAMERA_SESSION_CHILD";

/// Child side of `a_process_that_exits_or_is_killed_holding_a_camera_leaves_no_session_dir`:
/// opens a command camera (its session directory in `$TMPDIR`), prints the directory, hands the
/// camera to a thread that is never joined (as the daemon's rig thread holds its rig), then
/// returns (`exit`: the process exits with the camera never dropped) or waits to be killed
/// (`hold`). Run only by that test (ignored otherwise).
#[test]
#[ignore = "child process of the session test; runs only when spawned by it"]
fn session_child() {
    let Some(mode) = std::env::var_os(SESSION_CHILD_ENV) else { return };
    let cam =
        gonio::camera::CommandCamera::new(CommandCameraConfig::new("true {exposure_us} {out}"))
            .unwrap();
    println!("\nGONIO_SESSION_DIR {}", cam.temp_dir().display());
    std::thread::spawn(move || {
        let _held = cam;
        loop {
            std::thread::park();
        }
    });
    if mode == "hold" {
        std::thread::sleep(std::time::Duration::from_secs(600));
    }
}

/// Spawns `session_child` in `mode` with `$TMPDIR` = `tmp`; the child and its session directory.
fn session_child_in(tmp: &Path, mode: &str) -> (std::process::Child, PathBuf) {
    use std::io::BufRead;
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "camera_command::session_child", "--ignored", "--nocapture"])
        .args(["--test-threads", "1"])
        .env(SESSION_CHILD_ENV, mode)
        .env("TMPDIR", tmp)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let dir = lines
        .by_ref()
        .map_while(Result::ok)
        .find_map(|l| l.strip_prefix("GONIO_SESSION_DIR ").map(PathBuf::from))
        .expect("the child printed its session directory");
    // The rest is read to the end: a closed pipe would fail the child's last lines.
    std::thread::spawn(move || lines.for_each(drop));
    (child, dir)
}

/// The session directories (`gonio-camera-*`) directly in `dir`.
fn session_dirs(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("gonio-camera-"))
        })
        .collect();
    v.sort();
    v
}

/// A process that exits while a thread still holds its command camera (the daemon on SIGTERM)
/// leaves no session directory; one killed with SIGKILL leaves its own (named by its pid), and
/// the next session's start removes it. Truth: the directory listing of the children's `$TMPDIR`.
#[test]
fn a_process_that_exits_or_is_killed_holding_a_camera_leaves_no_session_dir() {
    let tmp = tempfile::tempdir().unwrap();
    let (mut child, dir) = session_child_in(tmp.path(), "exit");
    assert!(child.wait().unwrap().success());
    assert!(!dir.exists(), "{} left behind", dir.display());
    assert_eq!(session_dirs(tmp.path()), Vec::<PathBuf>::new());

    let (mut killed, dir) = session_child_in(tmp.path(), "hold");
    let name = dir.file_name().unwrap().to_str().unwrap().to_string();
    assert!(name.starts_with(&format!("gonio-camera-{}-", killed.id())), "{name}");
    assert!(dir.is_dir());
    killed.kill().unwrap(); // SIGKILL: no drop, no exit hook
    killed.wait().unwrap();
    assert_eq!(session_dirs(tmp.path()), std::slice::from_ref(&dir), "what a kill leaves");

    let (mut next, next_dir) = session_child_in(tmp.path(), "exit");
    assert!(next.wait().unwrap().success());
    assert!(!dir.exists(), "the next session did not sweep {}", dir.display());
    assert!(!next_dir.exists());
    assert_eq!(session_dirs(tmp.path()), Vec::<PathBuf>::new());
}

/// The sweep removes a session directory only when its pid is dead and all of it is ours: an
/// empty one and one of `frame-…` files go; a live process's, this process's, one with a file
/// of another name, a subdirectory or a symlink inside, a symlink named like one (never
/// followed), a name without a pid and (as root) another user's are kept exactly as they were.
#[test]
fn the_sweep_removes_only_dead_sessions_wholly_of_ours() {
    use gonio::camera::session::sweep_stale;
    let tmp = tempfile::tempdir().unwrap();
    let base = tmp.path();
    // pid_max is never a pid (they run 1 … pid_max − 1), so this one is dead for certain.
    let dead: u32 =
        std::fs::read_to_string("/proc/sys/kernel/pid_max").unwrap().trim().parse().unwrap();
    let mut n = 0;
    let mut session = |pid: u32, files: &[&str]| {
        n += 1;
        let dir = base.join(format!("gonio-camera-{pid}-{n:09}-0"));
        std::fs::create_dir(&dir).unwrap();
        for f in files {
            std::fs::write(dir.join(f), "data").unwrap();
        }
        dir
    };
    let empty = session(dead, &[]);
    let frames = session(dead, &["frame-000001.png", "frame-000002.png.tmp"]);
    let mut alive = std::process::Command::new("sleep").arg("600").spawn().unwrap();
    let live = session(alive.id(), &["frame-000001.png"]);
    let own = session(std::process::id(), &[]);
    let foreign = session(dead, &["frame-000001.png", "notes.txt"]);
    let nested = session(dead, &[]);
    std::fs::create_dir(nested.join("frame-dir")).unwrap();
    let outside = base.join("outside");
    std::fs::create_dir(&outside).unwrap();
    std::fs::write(outside.join("frame-000001.png"), "keep").unwrap();
    let link_inside = session(dead, &[]);
    std::os::unix::fs::symlink(outside.join("frame-000001.png"), link_inside.join("frame-1.png"))
        .unwrap();
    let link_named = base.join(format!("gonio-camera-{dead}-link-0"));
    std::os::unix::fs::symlink(&outside, &link_named).unwrap();
    let unnamed = base.join(format!("gonio-camera-{dead}"));
    std::fs::create_dir(&unnamed).unwrap();
    // SAFETY: geteuid(2) takes nothing and cannot fail.
    let root = unsafe { libc::geteuid() } == 0;
    let other_user = root.then(|| {
        let d = session(dead, &[]);
        std::os::unix::fs::chown(&d, Some(4242), Some(4242)).unwrap();
        d
    });

    let mut removed = sweep_stale(base);
    removed.sort();
    assert_eq!(removed, [empty.clone(), frames.clone()]);
    assert!(!empty.exists() && !frames.exists());
    for kept in [&live, &own, &foreign, &nested, &link_inside, &unnamed, &outside] {
        assert!(kept.is_dir(), "{} was removed", kept.display());
    }
    assert!(live.join("frame-000001.png").is_file());
    assert!(foreign.join("frame-000001.png").is_file() && foreign.join("notes.txt").is_file());
    assert!(nested.join("frame-dir").is_dir());
    assert!(std::fs::symlink_metadata(link_inside.join("frame-1.png")).unwrap().is_symlink());
    assert!(std::fs::symlink_metadata(&link_named).unwrap().is_symlink());
    assert_eq!(std::fs::read_to_string(outside.join("frame-000001.png")).unwrap(), "keep");
    if let Some(d) = other_user {
        assert!(d.is_dir(), "another user's directory was removed");
    }
    assert_eq!(sweep_stale(base), Vec::<PathBuf>::new(), "a second sweep finds nothing");
    alive.kill().unwrap();
    alive.wait().unwrap();
}
