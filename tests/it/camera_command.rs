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
