//! Control tables against the reference's X-series list (address, size, area, access), table
//! consistency (sorted, no overlaps, defaults in range) for every known model, and the unit
//! conversions against their closed forms (4096 ticks/rev, 0.229 rpm, 214.577 rev/min²).

use gonio_protocol::table::{self, light, x_series, Access, Area, ControlTable};
use gonio_protocol::units::*;

/// The reference's X-series rows: (address, size, EEPROM?, read-only?).
const REFERENCE: [(u16, u8, bool, bool); 32] = [
    (0, 2, true, true),
    (6, 1, true, true),
    (7, 1, true, false),
    (8, 1, true, false),
    (9, 1, true, false),
    (10, 1, true, false),
    (11, 1, true, false),
    (20, 4, true, false),
    (24, 4, true, false),
    (31, 1, true, false),
    (44, 4, true, false),
    (48, 4, true, false),
    (52, 4, true, false),
    (63, 1, true, false),
    (64, 1, false, false),
    (65, 1, false, false),
    (68, 1, false, false),
    (69, 1, false, true),
    (70, 1, false, true),
    (84, 2, false, false),
    (98, 1, false, false),
    (108, 4, false, false),
    (112, 4, false, false),
    (116, 4, false, false),
    (120, 2, false, true),
    (122, 1, false, true),
    (123, 1, false, true),
    (126, 2, false, true),
    (128, 4, false, true),
    (132, 4, false, true),
    (144, 2, false, true),
    (146, 1, false, true),
];

#[test]
fn x_series_matches_the_reference() {
    let t = &x_series::XM430_W350;
    assert_eq!(t.fields.len(), REFERENCE.len());
    for (f, &(addr, size, eeprom, ro)) in t.fields.iter().zip(REFERENCE.iter()) {
        assert_eq!((f.addr, f.size), (addr, size), "{}", f.name);
        assert_eq!(f.area == Area::Eeprom, eeprom, "{} area", f.name);
        assert_eq!(f.access == Access::R, ro, "{} access", f.name);
    }
    let d = |name: &str| t.field(name).map(|f| f.default);
    assert_eq!(d("Baud Rate"), Some(1));
    assert_eq!(d("Return Delay Time"), Some(250));
    assert_eq!(d("Operating Mode"), Some(3));
    assert_eq!(d("Moving Threshold"), Some(10));
    assert_eq!(d("Max Position Limit"), Some(4095));
    assert_eq!(d("Min Position Limit"), Some(0));
    assert_eq!(d("Shutdown"), Some(0x34));
    assert_eq!(d("Status Return Level"), Some(2));
    assert!(t.field("Present Position").is_some_and(|f| f.signed()));
    assert!(t.field("Present Velocity").is_some_and(|f| f.signed()));
}

fn consistent(t: &ControlTable) {
    for w in t.fields.windows(2) {
        assert!(w[0].end() <= w[1].addr, "{}: {} overlaps {}", t.name, w[0].name, w[1].name);
    }
    for f in t.fields {
        assert!(f.end() <= t.extent, "{}: {} past extent", t.name, f.name);
        assert!(f.min <= f.default && f.default <= f.max, "{}: {} default", t.name, f.name);
        assert_eq!(t.field_at(f.addr + f.size as u16 - 1).map(|g| g.addr), Some(f.addr));
    }
    for a in [7, 8, 9, 68, 69, 70] {
        assert!(t.field_starting(a).is_some(), "{}: shared address {a}", t.name);
    }
}

#[test]
fn tables_are_consistent() {
    for t in table::TABLES {
        consistent(t);
        assert_eq!(table::table_for_model(t.model).map(|x| x.name), Some(t.name));
    }
    assert_eq!(table::model_name(1020), Some("XM430-W350"));
    assert_eq!(table::model_name(1030), Some("XM430-W210"));
    assert_eq!(table::model_name(1060), Some("XL430-W250"));
    assert_eq!(table::model_name(light::MODEL), Some("gonio light controller"));
    assert_eq!(table::model_name(1), None);
}

#[test]
fn field_values_encode_little_endian_and_sign_extend() {
    let f = x_series::PRESENT_POSITION;
    let mut b = [0u8; 4];
    f.encode(-2, &mut b);
    assert_eq!(b, [0xFE, 0xFF, 0xFF, 0xFF]);
    assert_eq!(f.decode(&b), -2);
    assert_eq!(x_series::PRESENT_INPUT_VOLTAGE.decode(&[0x77, 0x00]), 119);
    assert_eq!(x_series::PRESENT_CURRENT.decode(&[0x00, 0x80]), -32768);
}

#[test]
fn baud_codes() {
    let want = [9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000];
    for (c, b) in want.iter().enumerate() {
        assert_eq!(table::baud_rate(c as u8), Some(*b));
        assert_eq!(table::baud_code(*b), Some(c as u8));
    }
    assert_eq!(table::baud_rate(8), None);
    assert_eq!(table::baud_code(1_500_000), None);
}

#[test]
fn unit_conversions_match_closed_forms() {
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
    assert!(close(ticks_to_deg(4096.0), 360.0));
    assert!(close(ticks_to_deg(1.0), 0.087890625));
    assert!(close(deg_to_ticks(90.0), 1024.0));
    assert_eq!(deg_to_ticks_round(0.0439), 0);
    assert_eq!(deg_to_ticks_round(0.0440), 1); // 0.5006 tick
    assert_eq!(deg_to_ticks_round(-0.0440), -1);
    assert_eq!(deg_to_ticks_round(f64::NAN), 0);
    assert_eq!(deg_to_ticks_round(1e30), i32::MAX);
    // 1 unit = 0.229 rev/min = 0.229 * 360 / 60 deg/s.
    assert!(close(velocity_units_to_deg_s(1.0), 1.374));
    assert!(close(velocity_units_to_deg_s(100.0), 137.4));
    assert!(close(deg_s_to_velocity_units(137.4), 100.0));
    assert_eq!(deg_s_to_velocity_units_round(30.0), 22); // 21.83
                                                         // 1 unit = 214.577 rev/min² = 214.577 * 360 / 3600 deg/s².
    assert!(close(acceleration_units_to_deg_s2(1.0), 21.4577));
    assert!(close(deg_s2_to_acceleration_units(214.577), 10.0));
    assert_eq!(deg_s2_to_acceleration_units_round(100.0), 5); // 4.66
}
