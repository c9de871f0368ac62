//! The device-side handler against the reference: golden replies produced by a device built on
//! the X-series table (the XM430-W210 of the vectors), and the protocol rules — Access, Data
//! Length, Data Range, Data Limit, Status Return Level, broadcast, Reg Write/Action, reboot,
//! factory reset, the Alert bit — each checked on both the reply and the memory.

use crate::common;
use common::{decode_one, hex, Owned};
use gonio_protocol::device::{handle, Device, Memory, Reply, SimpleDevice};
use gonio_protocol::table::{light, x_series as x};
use gonio_protocol::{encode, ErrorNumber, FactoryResetOption, FastReplyAssembler, StatusError};
use gonio_protocol::{Decoder, Instruction, Packet};

/// Decodes `wire` (one instruction) and lets `dev` handle it; returns the reply bytes.
fn run<D: Device>(dev: &mut D, wire: &[u8]) -> (Reply, Vec<u8>) {
    let mut dec = Decoder::<1024>::new();
    let mut input = wire;
    let Some(Ok(Packet::Instruction(p))) = dec.feed(&mut input) else {
        panic!("not an instruction")
    };
    let mut out = [0u8; 512];
    let r = handle(dev, &p, &mut out).expect("reply fits");
    let n = match r {
        Reply::None => 0,
        Reply::Status { len, .. } | Reply::FastBlock { len, .. } => len,
    };
    (r, out[..n].to_vec())
}

fn packet(f: impl FnOnce(&mut [u8]) -> Result<usize, gonio_protocol::EncodeError>) -> Vec<u8> {
    let mut b = [0u8; 512];
    let n = f(&mut b).unwrap();
    b[..n].to_vec()
}

/// The error number of a status reply.
fn err_of(bytes: &[u8]) -> Option<ErrorNumber> {
    match decode_one(bytes) {
        Owned::Status { err, .. } => StatusError::from_byte(err).error,
        other => panic!("not a status: {other:?}"),
    }
}

fn servo(id: u8) -> SimpleDevice {
    SimpleDevice::new(&x::XM430_W210, id)
}

fn write(dev: &mut SimpleDevice, addr: u16, data: &[u8]) -> Option<ErrorNumber> {
    let (_, bytes) = run(dev, &packet(|b| encode::write(b, dev.memory.id(), addr, data)));
    err_of(&bytes)
}

#[test]
fn golden_replies_from_a_device() {
    let mut d1 = servo(1);
    assert_eq!(run(&mut d1, &hex("H 01 03 00 01 19 4E")).1, hex("H 01 07 00 55 00 06 04 26 65 5D"));
    let mut d2 = servo(2);
    let (r, bytes) = run(&mut d2, &hex("H FE 03 00 01 31 42"));
    assert_eq!(bytes, hex("H 02 07 00 55 00 06 04 26 6F 6D"));
    assert_eq!(r, Reply::Status { len: 14, order: None });

    d1.memory.set(&x::PRESENT_POSITION, 166);
    let read = hex("H 01 07 00 02 84 00 04 00 1D 15");
    assert_eq!(run(&mut d1, &read).1, hex("H 01 08 00 55 00 A6 00 00 00 8C C0"));

    let w = hex("H 01 09 00 03 74 00 00 02 00 00 CA 89");
    assert_eq!(run(&mut d1, &w).1, hex("H 01 04 00 55 00 A1 0C"));
    assert_eq!(d1.memory.get(&x::GOAL_POSITION), 512);

    // Sync Read: device 2 is second in the list, so it replies in order 1.
    d2.memory.set(&x::PRESENT_POSITION, 2079);
    let sr = hex("H FE 09 00 82 84 00 04 00 01 02 CE FA");
    let (r, bytes) = run(&mut d2, &sr);
    assert_eq!(bytes, hex("H 02 08 00 55 00 1F 08 00 00 BA BE"));
    assert!(matches!(r, Reply::Status { order: Some(1), .. }));

    // Bulk Read: voltage from 1, temperature from 2.
    d1.memory.set(&x::PRESENT_INPUT_VOLTAGE, 119);
    d2.memory.set(&x::PRESENT_TEMPERATURE, 36);
    let br = hex("H FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05");
    let (r1, b1) = run(&mut d1, &br);
    let (r2, b2) = run(&mut d2, &br);
    assert_eq!(b1, hex("H 01 06 00 55 00 77 00 C3 69"));
    assert_eq!(b2, hex("H 02 05 00 55 00 24 8B A9"));
    assert!(matches!(
        (r1, r2),
        (Reply::Status { order: Some(0), .. }, Reply::Status { order: Some(1), .. })
    ));

    // Sync Write moves both goals, no replies.
    let sw = hex("H FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87");
    assert_eq!(run(&mut d1, &sw).0, Reply::None);
    assert_eq!(run(&mut d2, &sw).0, Reply::None);
    assert_eq!((d1.memory.get(&x::GOAL_POSITION), d2.memory.get(&x::GOAL_POSITION)), (150, 170));
}

#[test]
fn fast_sync_read_assembled_from_device_blocks_is_golden() {
    let req = hex("H FE 0A 00 8A 84 00 04 00 03 07 04 20 F2");
    let mut devs: Vec<SimpleDevice> = [(3u8, 166i64), (7, 2079), (4, 1023)]
        .iter()
        .map(|&(id, pos)| {
            let mut d = servo(id);
            d.memory.set(&x::PRESENT_POSITION, pos);
            d
        })
        .collect();
    let mut blocks: Vec<(usize, Vec<u8>)> = devs
        .iter_mut()
        .rev() // the order devices are asked in must not matter
        .map(|d| match run(d, &req) {
            (Reply::FastBlock { index, .. }, b) => (index, b),
            other => panic!("{other:?}"),
        })
        .collect();
    blocks.sort();
    let mut dec = Decoder::<64>::new();
    let mut input = &req[..];
    let Some(Ok(Packet::Instruction(p))) = dec.feed(&mut input) else { panic!() };
    let inst = p.instruction().unwrap();
    let mut buf = [0u8; 64];
    let mut asm = FastReplyAssembler::for_request(&mut buf, &inst).unwrap().unwrap();
    for (_, b) in &blocks {
        asm.push_block(b).unwrap();
    }
    let n = asm.finish().unwrap();
    assert_eq!(
        buf[..n],
        hex(
            "H FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E"
        )[..]
    );
}

#[test]
fn fast_bulk_read_assembled_from_device_blocks_is_golden() {
    let req = hex("H FE 12 00 9A 03 84 00 04 00 07 7C 00 02 00 04 92 00 01 00 DA 2D");
    let mut d3 = servo(3);
    d3.memory.set(&x::PRESENT_POSITION, 166);
    let mut d7 = servo(7);
    d7.memory.bytes_mut()[124..126].copy_from_slice(&[0xA5, 0x01]); // undefined gap reads as stored
    let mut d4 = servo(4);
    d4.memory.set(&x::PRESENT_TEMPERATURE, 0x1F);
    let mut buf = [0u8; 64];
    let mut asm = FastReplyAssembler::new(&mut buf, 8 + 6 + 5).unwrap();
    for d in [&mut d3, &mut d7, &mut d4] {
        let (_, b) = run(d, &req);
        asm.push_block(&b).unwrap();
    }
    let n = asm.finish().unwrap();
    assert_eq!(
        buf[..n],
        hex("H FE 14 00 55 00 03 A6 00 00 00 67 A4 00 07 A5 01 24 74 00 04 1F D9 C1")[..]
    );
}

#[test]
fn assembler_refuses_a_missing_block() {
    let mut buf = [0u8; 64];
    let mut asm = FastReplyAssembler::new(&mut buf, 16).unwrap();
    asm.push(StatusError::OK, 1, &[1, 2, 3, 4]).unwrap();
    assert!(asm.finish().is_err());
}

#[test]
fn eeprom_is_locked_under_torque() {
    let mut d = servo(1);
    assert_eq!(write(&mut d, 64, &[1]), None);
    assert_eq!(write(&mut d, 11, &[4]), Some(ErrorNumber::Access));
    assert_eq!(write(&mut d, 48, &3000u32.to_le_bytes()), Some(ErrorNumber::Access));
    assert_eq!(d.memory.get(&x::OPERATING_MODE), 3);
    assert_eq!(d.memory.get(&x::MAX_POSITION_LIMIT), 4095);
    assert_eq!(write(&mut d, 64, &[0]), None);
    assert_eq!(write(&mut d, 11, &[4]), None);
    assert_eq!(d.memory.get(&x::OPERATING_MODE), 4);
}

#[test]
fn read_only_and_undefined_addresses_are_access_errors() {
    let mut d = servo(1);
    assert_eq!(write(&mut d, 132, &[0; 4]), Some(ErrorNumber::Access)); // Present Position
    assert_eq!(write(&mut d, 0, &[0; 2]), Some(ErrorNumber::Access)); // Model Number
    assert_eq!(write(&mut d, 12, &[0]), Some(ErrorNumber::Access)); // undefined
    assert_eq!(write(&mut d, 224, &[0xFF, 0xFF, 0xFD]), Some(ErrorNumber::Access)); // past table
    let (_, bytes) = run(&mut d, &packet(|b| encode::read(b, 1, 146, 2)));
    assert_eq!(err_of(&bytes), Some(ErrorNumber::Access));
    let (_, bytes) = run(&mut d, &packet(|b| encode::read(b, 1, 0, 147)));
    assert_eq!(err_of(&bytes), None, "the whole table reads");
}

#[test]
fn data_length_range_and_limit_errors() {
    let mut d = servo(1);
    assert_eq!(write(&mut d, 116, &[0, 2]), Some(ErrorNumber::DataLength)); // half a field
    assert_eq!(write(&mut d, 117, &[0, 2, 0, 0]), Some(ErrorNumber::DataLength)); // mid-field
    let (_, bytes) = run(&mut d, &packet(|b| encode::read(b, 1, 132, 0)));
    assert_eq!(err_of(&bytes), Some(ErrorNumber::DataLength));
    assert_eq!(write(&mut d, 64, &[2]), Some(ErrorNumber::DataRange));
    assert_eq!(write(&mut d, 11, &[2]), Some(ErrorNumber::DataRange)); // no mode 2
    assert_eq!(write(&mut d, 68, &[3]), Some(ErrorNumber::DataRange));
    assert_eq!(write(&mut d, 116, &4096i32.to_le_bytes()), Some(ErrorNumber::DataLimit));
    assert_eq!(write(&mut d, 116, &(-1i32).to_le_bytes()), Some(ErrorNumber::DataLimit));
    assert_eq!(write(&mut d, 116, &4095i32.to_le_bytes()), None);
    // Tighter limits apply to later goals.
    assert_eq!(write(&mut d, 52, &1000u32.to_le_bytes()), None);
    assert_eq!(write(&mut d, 116, &999i32.to_le_bytes()), Some(ErrorNumber::DataLimit));
    assert_eq!(d.memory.get(&x::GOAL_POSITION), 4095, "failed writes store nothing");
    // Extended position mode ignores the limits but keeps the field's range.
    assert_eq!(write(&mut d, 11, &[4]), None);
    assert_eq!(write(&mut d, 116, &(-300_000i32).to_le_bytes()), None);
    assert_eq!(d.memory.get(&x::GOAL_POSITION), -300_000);
    assert_eq!(write(&mut d, 116, &2_000_000i32.to_le_bytes()), Some(ErrorNumber::DataRange));
}

#[test]
fn status_return_level_and_broadcast() {
    let mut d = servo(1);
    let ping = packet(|b| encode::ping(b, 1));
    let read = packet(|b| encode::read(b, 1, 132, 4));
    let goal = packet(|b| encode::write(b, 1, 116, &100u32.to_le_bytes()));
    for (srl, ping_r, read_r, write_r) in
        [(0, true, false, false), (1, true, true, false), (2, true, true, true)]
    {
        d.memory.set(&x::STATUS_RETURN_LEVEL, srl);
        assert_eq!(run(&mut d, &ping).0 != Reply::None, ping_r, "ping at SRL {srl}");
        assert_eq!(run(&mut d, &read).0 != Reply::None, read_r, "read at SRL {srl}");
        d.memory.set(&x::GOAL_POSITION, 0);
        assert_eq!(run(&mut d, &goal).0 != Reply::None, write_r, "write at SRL {srl}");
        assert_eq!(d.memory.get(&x::GOAL_POSITION), 100, "write applied at SRL {srl}");
    }
    // Broadcast: writes apply silently, reads (plain Read) get no reply, Ping does.
    let bw = packet(|b| encode::write(b, 0xFE, 65, &[1]));
    assert_eq!(run(&mut d, &bw).0, Reply::None);
    assert_eq!(d.memory.get(&x::LED), 1);
    assert_eq!(run(&mut d, &packet(|b| encode::read(b, 0xFE, 132, 4))).0, Reply::None);
    assert_ne!(run(&mut d, &packet(|b| encode::ping(b, 0xFE))).0, Reply::None);
    assert_eq!(run(&mut d, &packet(|b| encode::reboot(b, 0xFE))).0, Reply::None);
    // Someone else's packets.
    assert_eq!(run(&mut d, &packet(|b| encode::ping(b, 2))).0, Reply::None);
    assert_eq!(run(&mut d, &packet(|b| encode::sync_read(b, 132, 4, &[2, 3]))).0, Reply::None);
}

#[test]
fn reg_write_waits_for_action() {
    let mut d = servo(1);
    let rw = packet(|b| encode::reg_write(b, 1, 116, &200u32.to_le_bytes()));
    let (_, bytes) = run(&mut d, &rw);
    assert_eq!(err_of(&bytes), None);
    assert_eq!(d.memory.get(&x::GOAL_POSITION), 0);
    assert_eq!(d.memory.get(&x::REGISTERED_INSTRUCTION), 1);
    let (_, bytes) = run(&mut d, &packet(|b| encode::action(b, 1)));
    assert_eq!(err_of(&bytes), None);
    assert_eq!(d.memory.get(&x::GOAL_POSITION), 200);
    assert_eq!(d.memory.get(&x::REGISTERED_INSTRUCTION), 0);
    let (_, bytes) = run(&mut d, &packet(|b| encode::action(b, 1)));
    assert_eq!(err_of(&bytes), Some(ErrorNumber::Instruction), "Action without Reg Write");
    // A bad Reg Write is refused at once.
    let bad = packet(|b| encode::reg_write(b, 1, 116, &9999u32.to_le_bytes()));
    assert_eq!(err_of(&run(&mut d, &bad).1), Some(ErrorNumber::DataLimit));
}

#[test]
fn unknown_and_malformed_instructions() {
    let mut d = servo(1);
    let mut b = [0u8; 32];
    let mut w = encode::PacketWriter::new(&mut b, 1);
    w.push(0x7E);
    let n = w.finish().unwrap();
    assert_eq!(err_of(&run(&mut d, &b[..n]).1), Some(ErrorNumber::Instruction));
    let mut w = encode::PacketWriter::new(&mut b, 1);
    w.extend(&[0x02, 0x84, 0x00, 0x04]); // Read with 3 parameter bytes
    let n = w.finish().unwrap();
    assert_eq!(err_of(&run(&mut d, &b[..n]).1), Some(ErrorNumber::DataLength));
}

/// A device that records its hooks, with an extra rule (LED may not be lit at Goal 0).
#[derive(Default)]
struct Recorder {
    mem: Option<Memory>,
    reads: Vec<(u16, u16)>,
    writes: Vec<(u16, u16)>,
    reboots: u32,
}

impl Device for Recorder {
    fn memory(&self) -> &Memory {
        self.mem.as_ref().unwrap()
    }
    fn memory_mut(&mut self) -> &mut Memory {
        self.mem.as_mut().unwrap()
    }
    fn before_read(&mut self, addr: u16, len: u16) {
        self.reads.push((addr, len));
        self.memory_mut().set(&x::PRESENT_POSITION, 1234); // refreshed just in time
    }
    fn check_write(&self, addr: u16, data: &[u8]) -> Result<(), ErrorNumber> {
        if addr == 65 && data == [1] && self.memory().get(&x::GOAL_POSITION) == 0 {
            return Err(ErrorNumber::DataLimit);
        }
        Ok(())
    }
    fn after_write(&mut self, addr: u16, len: u16) {
        self.writes.push((addr, len));
    }
    fn on_reboot(&mut self) {
        self.reboots += 1;
        self.memory_mut().reset_ram();
    }
}

#[test]
fn hooks_are_called_with_the_right_ranges() {
    let mut d = Recorder { mem: Some(Memory::new(&x::XM430_W350, 1)), ..Default::default() };
    let (_, bytes) = run(&mut d, &packet(|b| encode::read(b, 1, 132, 4)));
    assert_eq!(
        decode_one(&bytes),
        Owned::Status { id: 1, err: 0, params: 1234u32.to_le_bytes().to_vec() }
    );
    assert_eq!(d.reads, vec![(132, 4)]);
    assert_eq!(
        err_of(&run(&mut d, &packet(|b| encode::write(b, 1, 65, &[1]))).1),
        Some(ErrorNumber::DataLimit)
    );
    assert!(d.writes.is_empty(), "a refused write is not reported as written");
    run(&mut d, &packet(|b| encode::write(b, 1, 112, &[10, 0, 0, 0, 0, 1, 0, 0])));
    assert_eq!(d.writes, vec![(112, 8)]);
    assert_eq!(d.memory().get(&x::GOAL_POSITION), 256);
    // Alert bit on every status while a hardware error is latched; reboot clears it.
    d.memory_mut().set(&x::HARDWARE_ERROR_STATUS, x::hardware_error::OVERLOAD as i64);
    let (_, bytes) = run(&mut d, &packet(|b| encode::ping(b, 1)));
    let Owned::Status { err, .. } = decode_one(&bytes) else { panic!() };
    assert_eq!(StatusError::from_byte(err), StatusError { alert: true, error: None });
    let (_, bytes) = run(&mut d, &packet(|b| encode::reboot(b, 1)));
    assert_eq!(decode_one(&bytes), Owned::Status { id: 1, err: 0x80, params: vec![] });
    assert_eq!(d.reboots, 1);
    assert_eq!(d.memory().hardware_error_status(), 0);
    assert_eq!(d.memory().get(&x::GOAL_POSITION), 0, "RAM back to defaults");
}

#[test]
fn factory_reset_respects_torque_and_option() {
    let mut d = servo(5);
    d.memory.set(&x::TORQUE_ENABLE, 1);
    d.memory.set(&x::BAUD_RATE, 3);
    let fr = |o| packet(move |b| encode::factory_reset(b, 5, o));
    assert_eq!(
        err_of(&run(&mut d, &fr(FactoryResetOption::ExceptId)).1),
        Some(ErrorNumber::Access)
    );
    assert_eq!(d.memory.get(&x::BAUD_RATE), 3);
    d.memory.set(&x::TORQUE_ENABLE, 0);
    assert_eq!(err_of(&run(&mut d, &fr(FactoryResetOption::ExceptIdAndBaud)).1), None);
    assert_eq!((d.memory.id(), d.memory.get(&x::BAUD_RATE)), (5, 3));
    assert_eq!(err_of(&run(&mut d, &fr(FactoryResetOption::ExceptId)).1), None);
    assert_eq!((d.memory.id(), d.memory.get(&x::BAUD_RATE)), (5, 1));
    let (_, bytes) = run(&mut d, &fr(FactoryResetOption::All));
    assert_eq!(
        decode_one(&bytes),
        Owned::Status { id: 5, err: 0, params: vec![] },
        "old ID replies"
    );
    assert_eq!(d.memory.id(), 1);
}

#[test]
fn fast_read_error_keeps_block_framing() {
    let mut d = servo(1);
    let req = packet(|b| encode::fast_sync_read(b, 146, 4, &[1]));
    let (r, bytes) = run(&mut d, &req);
    assert_eq!(r, Reply::FastBlock { len: 6, index: 0 });
    assert_eq!(bytes, vec![ErrorNumber::Access.code(), 1, 0, 0, 0, 0]);
}

#[test]
fn light_controller_table() {
    let mut l = SimpleDevice::new(&light::LIGHT_CONTROLLER, 10);
    assert_eq!(l.memory.get(&light::INTENSITY), 1000);
    let (_, bytes) = run(&mut l, &packet(|b| encode::ping(b, 10)));
    assert_eq!(decode_one(&bytes), Owned::Status { id: 10, err: 0, params: vec![0x10, 0x6A, 1] });
    let w = |l: &mut SimpleDevice, a, d: &[u8]| {
        err_of(&run(l, &packet(|b| encode::write(b, 10, a, d))).1)
    };
    assert_eq!(w(&mut l, 66, &1001u16.to_le_bytes()), Some(ErrorNumber::DataRange));
    assert_eq!(w(&mut l, 66, &500u16.to_le_bytes()), None);
    assert_eq!(w(&mut l, 64, &[1]), None);
    assert_eq!(w(&mut l, 7, &[11]), Some(ErrorNumber::Access), "EEPROM locked while on");
    assert_eq!(w(&mut l, 72, &[1]), Some(ErrorNumber::Access), "Ready is read-only");
    assert_eq!(l.memory.get(&light::INTENSITY), 500);
    assert_eq!(gonio_protocol::table::model_name(light::MODEL), Some("gonio light controller"));
    // Parsed instruction view agrees with what was sent.
    let sw = packet(|b| encode::sync_write(b, 66, 2, &[(10, &[1, 2])]));
    let evs = common::decode_all::<64>(&sw, 64);
    let Owned::Instruction { code, params, .. } = &evs[0] else { panic!() };
    let Instruction::SyncWrite(s) = Instruction::parse(*code, params).unwrap() else { panic!() };
    assert_eq!(s.entries().collect::<Vec<_>>(), vec![(10u8, &[1u8, 2][..])]);
}
