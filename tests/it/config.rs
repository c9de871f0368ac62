//! Rig config: the `gonio init` text is the default rig, and malformed configs are refused with
//! errors naming the file, the line (found independently by searching the text) and the field.

use gonio::config::{ConfigError, Coordinate, RigConfig, SimNoise};

const ORIGIN: &str = "rig.toml";

/// The default text with the first line starting with `old` (after trimming) replaced by `new`.
fn edit(old: &str, new: &str) -> String {
    let text = gonio::config::default_config_toml();
    let mut done = false;
    let lines: Vec<String> = text
        .lines()
        .map(|l| {
            if !done && l.trim_start().starts_with(old) {
                done = true;
                new.to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(done, "test setup: no line starts with {old:?}");
    lines.join("\n") + "\n"
}

/// 1-based number of the `nth` (0-based) line starting with `start` — the truth a message's
/// line number is checked against.
fn line_of(text: &str, start: &str, nth: usize) -> usize {
    text.lines()
        .enumerate()
        .filter(|(_, l)| l.trim_start().starts_with(start))
        .nth(nth)
        .map(|(i, _)| i + 1)
        .expect("line present")
}

fn error_of(text: &str) -> ConfigError {
    match RigConfig::from_toml_str(text, ORIGIN) {
        Ok(_) => panic!("config was accepted:\n{text}"),
        Err(e) => e,
    }
}

#[test]
fn default_text_is_the_default_rig() {
    let parsed = RigConfig::from_toml_str(gonio::config::default_config_toml(), "<default>")
        .expect("default config parses");
    assert_eq!(parsed, RigConfig::default_rig());
    RigConfig::default_rig().validate().expect("default rig is valid");
}

#[test]
fn default_rig_matches_the_design_table() {
    let rig = RigConfig::default_rig();
    assert_eq!(rig.bus.port, "sim");
    let (_, light) = rig.axis_for(Coordinate::ThetaI).unwrap();
    let (_, camera) = rig.axis_for(Coordinate::ThetaO).unwrap();
    let (_, table) = rig.axis_for(Coordinate::PhiO).unwrap();
    assert_eq!((light.id, camera.id, table.id, rig.light.id), (1, 2, 3, 10));
    assert_eq!((light.soft_min_deg, light.soft_max_deg), (-85.0, 85.0));
    assert_eq!((camera.soft_min_deg, camera.soft_max_deg), (0.0, 85.0));
    // 3:1 belt: 0.029°/tick at the arm; 1:1 turntable: 0.088°/tick.
    assert!((1.0 / light.ticks_per_deg - 0.0293).abs() < 1e-4);
    assert!((light.gear_ratio() - 3.0).abs() < 1e-12);
    assert!((table.gear_ratio() - 1.0).abs() < 1e-12);
    assert!(table.soft_max_deg - table.soft_min_deg >= 360.0);
    assert_eq!(rig.sample.white_reference_albedo, 0.99);
}

#[test]
fn omitted_bus_fields_take_their_defaults() {
    let text = edit("baud =", "");
    let text = text.replace("adapter_latency_ms = 1.0", "");
    // Drop the whole [sim] table (the last one).
    let text = text[..text.find("\n[sim]\n").expect("a [sim] table")].to_string();
    let c = RigConfig::from_toml_str(&text, ORIGIN).expect("parses");
    assert_eq!(c.bus.baud, 1_000_000);
    assert_eq!(c.bus.adapter_latency_ms, 1.0);
    assert_eq!(c.sim.noise, SimNoise::On);
}

#[test]
fn wrong_type_names_line_and_field() {
    let text = edit("baud =", "baud = \"fast\"");
    let e = error_of(&text);
    let msg = e.to_string();
    assert_eq!(e.line(), Some(line_of(&text, "baud =", 0)), "{msg}");
    assert_eq!(e.field(), Some("bus.baud"), "{msg}");
    assert!(msg.starts_with("rig.toml:"), "{msg}");
    assert!(msg.contains("string"), "{msg}");
}

#[test]
fn unknown_field_names_it() {
    let text = edit("retries =", "retries = 3\nspeed = 9");
    let e = error_of(&text);
    let msg = e.to_string();
    assert!(msg.contains("unknown field") && msg.contains("speed"), "{msg}");
    assert_eq!(e.line(), Some(line_of(&text, "speed =", 0)), "{msg}");
    assert_eq!(e.field(), Some("bus.speed"), "{msg}");
}

#[test]
fn unknown_coordinate_is_refused() {
    let text = edit("coordinate = \"theta_o\"", "coordinate = \"theta_x\"");
    let e = error_of(&text);
    let msg = e.to_string();
    assert!(msg.contains("theta_x"), "{msg}");
    assert_eq!(e.field(), Some("axis[1].coordinate"), "{msg}");
    assert_eq!(e.line(), Some(line_of(&text, "coordinate = \"theta_x\"", 0)), "{msg}");
}

#[test]
fn missing_field_is_named() {
    let text = edit("port =", "");
    let msg = error_of(&text).to_string();
    assert!(msg.contains("missing field") && msg.contains("port"), "{msg}");
}

#[test]
fn nan_is_refused_with_field_and_line() {
    let text = edit("ticks_per_deg = 34.13333333333333", "ticks_per_deg = nan");
    let e = error_of(&text);
    let msg = e.to_string();
    assert!(matches!(e, ConfigError::Invalid { .. }), "{msg}");
    assert_eq!(e.field(), Some("axis[0].ticks_per_deg"), "{msg}");
    assert_eq!(e.line(), Some(line_of(&text, "ticks_per_deg = nan", 0)), "{msg}");
    assert!(msg.contains("NaN"), "{msg}");
}

#[test]
fn limit_outside_the_servo_range_is_refused() {
    // The camera arm is in position mode: 1024 + 150° · 34.13 ticks/° = 6144 > 4095.
    let text = gonio::config::default_config_toml().replacen(
        "soft_max_deg = 85.0          # motor 1024",
        "soft_max_deg = 150.0         # motor 1024",
        1,
    );
    assert_ne!(text, gonio::config::default_config_toml(), "test setup");
    let e = error_of(&text);
    let msg = e.to_string();
    assert_eq!(e.field(), Some("axis[1].soft_max_deg"), "{msg}");
    assert_eq!(e.line(), Some(line_of(&text, "soft_max_deg = 150.0", 0)), "{msg}");
    assert!(msg.contains("4095") && msg.contains("6144"), "{msg}");
}

#[test]
fn duplicate_ids_are_refused() {
    let text = edit("id = 3", "id = 1");
    let e = error_of(&text);
    let msg = e.to_string();
    assert_eq!(e.field(), Some("axis[2].id"), "{msg}");
    assert_eq!(e.line(), Some(line_of(&text, "id = 1", 1)), "{msg}");
    assert!(msg.contains("axis[0]"), "{msg}");
}

#[test]
fn axis_id_equal_to_the_light_is_refused() {
    let text = edit("id = 10", "id = 2");
    let e = error_of(&text);
    assert_eq!(e.field(), Some("axis[1].id"), "{e}");
}

#[test]
fn inverted_soft_limits_are_refused() {
    let text = edit("soft_min_deg = -85.0", "soft_min_deg = 86.0");
    let e = error_of(&text);
    let msg = e.to_string();
    assert_eq!(e.field(), Some("axis[0].soft_max_deg"), "{msg}");
    assert!(msg.contains("not above"), "{msg}");
}

#[test]
fn bad_sign_and_negative_distance_are_refused() {
    let e = error_of(&edit("sign = 1", "sign = 2"));
    assert_eq!(e.field(), Some("axis[0].sign"), "{e}");
    let text = edit("distance_mm = 500.0", "distance_mm = -5.0");
    let e = error_of(&text);
    assert_eq!(e.field(), Some("light.distance_mm"), "{e}");
    assert_eq!(e.line(), Some(line_of(&text, "distance_mm = -5.0", 0)), "{e}");
}

#[test]
fn baud_rate_must_be_a_servo_rate() {
    let e = error_of(&edit("baud =", "baud = 1234"));
    assert_eq!(e.field(), Some("bus.baud"), "{e}");
}

#[test]
fn profile_velocity_beyond_the_servo_is_refused() {
    // 1000 °/s at a 3:1 arm = 500 rpm at the motor = 2183 units > 1023.
    let e = error_of(&edit("profile_velocity_deg_s = 30.0", "profile_velocity_deg_s = 1000.0"));
    assert_eq!(e.field(), Some("axis[0].profile_velocity_deg_s"), "{e}");
    assert!(e.to_string().contains("1023"), "{e}");
}

#[test]
fn command_camera_needs_a_command() {
    let e = error_of(&edit("backend = \"sim\"", "backend = \"command\""));
    assert_eq!(e.field(), Some("camera.command"), "{e}");
}

#[test]
fn sim_noise_takes_bool_or_level() {
    let c = RigConfig::from_toml_str(&edit("noise = true", "noise = 0.5"), ORIGIN).unwrap();
    assert_eq!(c.sim.noise, SimNoise::Level(0.5));
    let c = RigConfig::from_toml_str(&edit("noise = true", "noise = false"), ORIGIN).unwrap();
    assert_eq!(c.sim.noise, SimNoise::Off);
    let e = error_of(&edit("noise = true", "noise = \"loud\""));
    assert_eq!(e.field(), Some("sim.noise"), "{e}");
}

#[test]
fn load_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad-rig.toml");
    std::fs::write(&path, edit("baud =", "baud = \"fast\"")).unwrap();
    let msg = RigConfig::load(&path).unwrap_err().to_string();
    assert!(msg.starts_with(&path.display().to_string()), "{msg}");
    let missing = dir.path().join("missing.toml");
    let msg = RigConfig::load(&missing).unwrap_err().to_string();
    assert!(msg.contains("missing.toml"), "{msg}");
}

#[test]
fn syntax_error_has_line_and_column() {
    let text = edit("retries =", "retries = = 3");
    let e = error_of(&text);
    assert_eq!(e.line(), Some(line_of(&text, "retries = = 3", 0)), "{e}");
}

#[test]
fn a_relative_sim_material_path_is_the_file_beside_the_config() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("materials");
    std::fs::create_dir(&sub).unwrap();
    std::fs::write(sub.join("mat.toml"), "model = \"lambert\"\nkd = [0.25, 0.5, 0.75]\n").unwrap();
    let config_path = dir.path().join("rig.toml");
    std::fs::write(&config_path, edit("material =", "material = \"materials/mat.toml\"")).unwrap();
    // The test's working directory is the crate root, where materials/mat.toml does not exist.
    assert!(!std::path::Path::new("materials/mat.toml").exists());
    let c = RigConfig::load(&config_path).unwrap();
    assert_eq!(std::path::Path::new(&c.sim.material), sub.join("mat.toml"));
    let m = gonio_brdf::Material::resolve(&c.sim.material).unwrap();
    assert_eq!(m.model_name(), "lambert");
    // Presets stay names.
    std::fs::write(&config_path, edit("material =", "material = \"glossy-black\"")).unwrap();
    assert_eq!(RigConfig::load(&config_path).unwrap().sim.material, "glossy-black");
}

// ---------------------------------------------------------------------------------------------
// [camera]: every setting of the command backend, checked by name

/// The default config with a command camera whose `[camera]` also holds `extra` lines.
fn command_camera(extra: &str) -> String {
    edit(
        "backend = \"sim\"",
        &format!("backend = \"command\"\ncommand = \"cam --shutter {{exposure_us}} -o {{out}}\"\n{extra}"),
    )
}

#[test]
fn camera_takes_every_command_setting_into_the_one_type() {
    let text = command_camera(
        "max_dn = 4095\nroi = { x = 10, y = 20, w = 64, h = 48 }\ntimeout_s = 5.5\n\
         extension = \"tif\"\ndark_hint_dn = 64.0\nread_noise_dn = 0.6",
    );
    let c = RigConfig::from_toml_str(&text, ORIGIN).unwrap();
    let want = gonio::camera::CommandSettings {
        timeout_s: 5.5,
        roi: Some(gonio::camera::Roi { x: 10, y: 20, w: 64, h: 48 }),
        max_dn: 4095,
        extension: "tif".into(),
        dark_hint_dn: Some(64.0),
        read_noise_dn: Some(0.6),
    };
    assert_eq!(c.camera.device, want);
    // Unset settings keep the command backend's defaults (full 16-bit scale, 30 s, png).
    let c = RigConfig::from_toml_str(&command_camera(""), ORIGIN).unwrap();
    assert_eq!(c.camera.device, gonio::camera::CommandSettings::default());
    assert_eq!(c.camera.device.max_dn, 65535);
    // A config written back and read again is the same config (the flattened settings too).
    let c = RigConfig::from_toml_str(&text, ORIGIN).unwrap();
    let back = toml::to_string(&c).unwrap();
    assert_eq!(RigConfig::from_toml_str(&back, "<written>").unwrap(), c, "{back}");
}

#[test]
fn init_text_spells_out_the_twelve_bit_case() {
    let text = gonio::config::default_config_toml();
    for needle in [
        "max_dn = 4095",
        "12-bit data stored right-aligned",
        "roi =",
        "timeout_s =",
        "extension =",
        "dark_hint_dn =",
        "read_noise_dn =",
    ] {
        assert!(text.contains(needle), "gonio init's config lacks `{needle}`");
    }
    // The commented settings are valid when uncommented.
    let uncommented: String = text
        .lines()
        .map(|l| match l.strip_prefix("# ") {
            Some(rest)
                if ["max_dn", "roi", "timeout_s", "extension", "dark_hint_dn", "read_noise_dn"]
                    .iter()
                    .any(|k| rest.starts_with(&format!("{k} ="))) =>
            {
                rest.to_string()
            }
            _ => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    let c = RigConfig::from_toml_str(&uncommented, ORIGIN).unwrap();
    assert_eq!(c.camera.device.max_dn, 4095);
    assert_eq!(c.camera.device.roi.map(|r| (r.w, r.h)), Some((64, 64)));
}

#[test]
fn bad_camera_settings_are_named_with_their_line() {
    let cases = [
        ("max_dn = 0", "camera.max_dn"),
        ("timeout_s = -1.0", "camera.timeout_s"),
        ("timeout_s = nan", "camera.timeout_s"),
        ("extension = \"jpg\"", "camera.extension"),
        ("roi = { x = 0, y = 0, w = 0, h = 8 }", "camera.roi"),
        ("dark_hint_dn = -3.0", "camera.dark_hint_dn"),
        ("dark_hint_dn = 70000.0", "camera.dark_hint_dn"),
        ("read_noise_dn = inf", "camera.read_noise_dn"),
    ];
    for (line, field) in cases {
        let text = command_camera(line);
        let e = error_of(&text);
        assert_eq!(e.field(), Some(field), "{line}: {e}");
        assert_eq!(e.line(), Some(line_of(&text, line, 0)), "{line}: {e}");
        assert!(e.to_string().starts_with(ORIGIN), "{e}");
    }
    // A command line the camera cannot run is refused at load, not at the first frame.
    let e = error_of(&edit(
        "backend = \"sim\"",
        "backend = \"command\"\ncommand = \"cam -o {out} --shutter {exposure}\"",
    ));
    assert_eq!(e.field(), Some("camera.command"), "{e}");
    assert!(e.to_string().contains("{exposure}"), "{e}");
}

#[test]
fn camera_settings_of_the_wrong_shape_are_refused_by_name() {
    // Values the type cannot hold, and names that are not settings.
    for (line, needle) in [
        ("max_dn = 70000", "max_dn: must be a whole number"),
        ("timeout_s = \"long\"", "timeout_s"),
        ("max_dn = -1", "max_dn"),
        ("roi = { x = 0, y = 0, w = 8 }", "roi: missing field `h`"),
        ("maxdn = 4095", "maxdn"),
    ] {
        let text = command_camera(line);
        let e = error_of(&text);
        let msg = e.to_string();
        assert!(msg.starts_with(ORIGIN) && msg.contains(needle), "{line}: {msg}");
    }
}
