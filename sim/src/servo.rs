//! A simulated X-series (XM430-W350) servo on gonio-protocol's device handler: Torque Enable,
//! operating modes 3 and 4, Goal Position → a trapezoidal move (re-planned on a new goal),
//! Present Position/Velocity, Moving/Moving Status, Hardware Error Status with Shutdown and
//! REBOOT, Bus Watchdog, and the drive's imperfections (ticks, backlash, repeatability).
//! Motion is evaluated lazily at the bus's time stamp; the wire is the bus's business.

use gonio_protocol::device::{Device, Memory};
use gonio_protocol::table::x_series::{self as x, hardware_error, moving_status};
use gonio_protocol::units::{
    ACCELERATION_UNIT_DEG_S2, DEG_PER_TICK, TICKS_PER_REV, VELOCITY_UNIT_DEG_S,
};
use gonio_protocol::ErrorNumber;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::motion::{Limits, Trajectory};
use crate::spec::AxisSpec;

/// What a test or the ground truth sees of one servo.
#[derive(Clone, Debug, PartialEq)]
pub struct ServoSnapshot {
    pub id: u8,
    pub name: String,
    /// Goal Position register, ticks.
    pub goal: i32,
    /// Present Position register, ticks.
    pub present: i32,
    pub torque_enabled: bool,
    pub moving: bool,
    /// Hardware Error Status (70).
    pub hardware_error: u8,
    /// The arm's actual angle (the world), degrees.
    pub arm_deg: f64,
    /// Moves started since power-on.
    pub moves: u32,
}

/// One simulated servo.
#[derive(Clone, Debug)]
pub struct Servo {
    mem: Memory,
    axis: AxisSpec,
    now: f64,
    traj: Trajectory,
    /// Multiple of 4096: physical shaft ticks − reported ticks (multi-turn count lost on reboot).
    enc_offset: f64,
    /// Direction the play was last taken up in (±1, 0 = centred).
    play_dir: f64,
    /// Where the arm stopped about the motor on the last move (`arm_repeatability_deg`),
    /// degrees at the arm.
    arm_error_deg: f64,
    last_rx: f64,
    /// Torque Enable as last seen (to act on changes only).
    torque_on: bool,
    moves: u32,
    moves_since_faults: u32,
    overload_after: Option<u32>,
    pub(crate) overloads: u64,
    rng: ChaCha8Rng,
}

fn covers(addr: u16, len: u16, f: &gonio_protocol::table::Field) -> bool {
    addr <= f.addr && f.addr + f.size as u16 <= addr + len
}

impl Servo {
    /// A servo at power-on for `axis`, EEPROM set for `baud_code`, resting at `initial_deg`.
    pub fn new(axis: &AxisSpec, baud_code: u8, seed: u64) -> Self {
        let mut mem = Memory::new(&x::XM430_W350, axis.id);
        mem.set(&x::BAUD_RATE, baud_code as i64);
        mem.set(&x::OPERATING_MODE, axis.operating_mode as i64);
        if let Some((lo, hi)) = axis.position_limits {
            mem.set(&x::MIN_POSITION_LIMIT, lo as i64);
            mem.set(&x::MAX_POSITION_LIMIT, hi as i64);
        }
        let phys =
            axis.zero_ticks as f64 + axis.sign * axis.initial_deg * axis.gear_ratio / DEG_PER_TICK;
        let mut s = Servo {
            mem,
            axis: axis.clone(),
            now: 0.0,
            traj: Trajectory::at_rest(0.0, phys),
            enc_offset: 0.0,
            play_dir: 0.0,
            arm_error_deg: 0.0,
            last_rx: 0.0,
            torque_on: false,
            moves: 0,
            moves_since_faults: 0,
            overload_after: None,
            overloads: 0,
            rng: ChaCha8Rng::seed_from_u64(seed ^ (0x5E20_0000 + axis.id as u64)),
        };
        s.wrap_to_one_turn();
        s.refresh();
        s
    }

    /// The servo's current ID.
    pub fn memory_id(&self) -> u8 {
        self.mem.id()
    }

    /// The axis this servo drives.
    pub fn axis(&self) -> &AxisSpec {
        &self.axis
    }

    /// Sets the time of the instruction being handled (rig seconds); applies a Bus Watchdog
    /// expiry that happened before it.
    pub fn set_now(&mut self, t: f64) {
        self.now = t.max(self.now);
        self.check_watchdog();
    }

    /// An instruction addressed to this servo (or broadcast) arrived at `t`.
    pub fn note_instruction(&mut self, t: f64) {
        self.set_now(t);
        self.last_rx = self.now;
    }

    /// Arms an overload on the `n`-th move from now (`None` disarms).
    pub fn arm_overload(&mut self, n: Option<u32>) {
        self.overload_after = n;
        self.moves_since_faults = 0;
    }

    fn torque(&self) -> bool {
        self.mem.get(&x::TORQUE_ENABLE) != 0
    }

    fn phys(&self, t: f64) -> (f64, f64) {
        self.traj.state(t)
    }

    fn reported(&self, phys: f64) -> i64 {
        (phys - self.enc_offset).round() as i64 + self.mem.get(&x::HOMING_OFFSET)
    }

    fn wrap_to_one_turn(&mut self) {
        let (p, _) = self.phys(self.now);
        self.enc_offset = (p.round() / TICKS_PER_REV).floor() * TICKS_PER_REV;
    }

    fn freeze(&mut self, t: f64) {
        let (p, _) = self.phys(t);
        self.traj = Trajectory::at_rest(t, p);
    }

    /// Whether the shaft is on a move (a trajectory in progress) at some instant of [t0, t1]:
    /// ground truth for the camera (the latest trajectory; an earlier one ended before it began).
    pub(crate) fn moving_during(&self, t0: f64, t1: f64) -> bool {
        let (start, end) = self.traj.span();
        start < end && start < t1 && end > t0
    }

    /// The arm's actual angle at `t`, radians: sign · (shaft − play − zero) · 2π/4096 / gear,
    /// plus the last move's arm error (`arm_repeatability_deg`).
    pub fn arm_angle(&self, t: f64) -> f64 {
        let (p, _) = self.phys(t);
        let play =
            self.play_dir * 0.5 * self.axis.backlash_deg * self.axis.gear_ratio / DEG_PER_TICK;
        let motor_deg = (p - play - self.axis.zero_ticks as f64) * DEG_PER_TICK;
        (self.axis.sign * motor_deg / self.axis.gear_ratio + self.arm_error_deg).to_radians()
    }

    fn check_watchdog(&mut self) {
        let wd = self.mem.get(&x::BUS_WATCHDOG);
        if wd > 0 && wd != 0xFF && self.torque() {
            let t_trip = self.last_rx + wd as f64 * 0.020;
            if t_trip < self.now {
                self.freeze(t_trip);
                let p = self.reported(self.traj.target());
                self.mem.set(&x::GOAL_POSITION, p);
                self.mem.set(&x::BUS_WATCHDOG, -1);
            }
        }
    }

    fn limits(&self) -> Limits {
        let vel_limit = self.mem.get(&x::VELOCITY_LIMIT).max(1) as f64;
        let pv = self.mem.get(&x::PROFILE_VELOCITY) as f64;
        let pa = self.mem.get(&x::PROFILE_ACCELERATION) as f64;
        let step = pv == 0.0;
        let v_units = if step { vel_limit } else { pv.min(vel_limit) };
        let v_max = v_units * VELOCITY_UNIT_DEG_S / DEG_PER_TICK;
        let a_max = (!step && pa > 0.0).then(|| pa * ACCELERATION_UNIT_DEG_S2 / DEG_PER_TICK);
        Limits { v_max, a_max, step }
    }

    fn start_move(&mut self) {
        // A move is a goal that sends the axis somewhere it is not (or turns an unfinished
        // move): a Sync Write that repeats an axis's goal moves nothing and counts for nothing.
        let goal = self.mem.get(&x::GOAL_POSITION);
        let wanted = (goal - self.mem.get(&x::HOMING_OFFSET)) as f64 + self.enc_offset;
        let (here, _) = self.phys(self.now);
        if (wanted - here).abs() < 0.5 && !self.traj.in_progress(self.now) {
            return;
        }
        self.moves += 1;
        self.moves_since_faults += 1;
        if self.overload_after == Some(self.moves_since_faults) {
            self.overload_after = None;
            self.latch(hardware_error::OVERLOAD);
            return;
        }
        let goal = self.mem.get(&x::GOAL_POSITION);
        let mut target = (goal - self.mem.get(&x::HOMING_OFFSET)) as f64 + self.enc_offset;
        if self.axis.repeatability_ticks > 0.0 {
            if let Ok(n) = Normal::new(0.0, self.axis.repeatability_ticks) {
                target += n.sample(&mut self.rng);
            }
        }
        if self.axis.arm_repeatability_deg > 0.0 {
            if let Ok(n) = Normal::new(0.0, self.axis.arm_repeatability_deg) {
                self.arm_error_deg = n.sample(&mut self.rng);
            }
        }
        let (p, v) = self.phys(self.now);
        self.traj = Trajectory::plan(self.now, p, v, target, self.limits());
        let dir = self.traj.direction();
        if dir != 0.0 {
            self.play_dir = dir;
        }
    }

    /// Latches hardware error `bit`; a bit in Shutdown (63) drops torque until REBOOT.
    pub fn latch(&mut self, bit: u8) {
        let hw = self.mem.get(&x::HARDWARE_ERROR_STATUS) as u8 | bit;
        self.mem.set(&x::HARDWARE_ERROR_STATUS, hw as i64);
        if bit == hardware_error::OVERLOAD {
            self.overloads += 1;
        }
        if self.mem.get(&x::SHUTDOWN) as u8 & bit != 0 {
            self.mem.set(&x::TORQUE_ENABLE, 0);
            self.torque_on = false;
            self.freeze(self.now);
        }
    }

    /// Writes the RAM values a host reads (Present Position, Moving, …) for the current time.
    fn refresh(&mut self) {
        let t = self.now;
        let (p, v) = self.phys(t);
        let present = self.reported(p);
        self.mem.set(&x::PRESENT_POSITION, present);
        let vel = (v * DEG_PER_TICK / VELOCITY_UNIT_DEG_S).round() as i64;
        self.mem.set(&x::PRESENT_VELOCITY, vel);
        let ongoing = self.traj.in_progress(t);
        let threshold = self.mem.get(&x::MOVING_THRESHOLD);
        let moving = ongoing || vel.abs() > threshold;
        self.mem.set(&x::MOVING, moving as i64);
        let mut ms = (self.traj.kind() as u8) << 4;
        if ongoing {
            ms |= moving_status::PROFILE_ONGOING;
        } else if self.torque() {
            ms |= moving_status::IN_POSITION;
        }
        self.mem.set(&x::MOVING_STATUS, ms as i64);
        self.mem.set(&x::REALTIME_TICK, ((t * 1000.0) as i64).rem_euclid(32768));
    }

    /// A snapshot at the current time.
    pub fn snapshot(&mut self, t: f64) -> ServoSnapshot {
        self.set_now(t);
        self.refresh();
        ServoSnapshot {
            id: self.mem.id(),
            name: self.axis.name.clone(),
            goal: self.mem.get(&x::GOAL_POSITION) as i32,
            present: self.mem.get(&x::PRESENT_POSITION) as i32,
            torque_enabled: self.torque(),
            moving: self.mem.get(&x::MOVING) != 0,
            hardware_error: self.mem.hardware_error_status(),
            arm_deg: self.arm_angle(self.now).to_degrees(),
            moves: self.moves,
        }
    }
}

impl Device for Servo {
    fn memory(&self) -> &Memory {
        &self.mem
    }
    fn memory_mut(&mut self) -> &mut Memory {
        &mut self.mem
    }

    fn before_read(&mut self, _addr: u16, _len: u16) {
        self.refresh();
    }

    fn check_write(&self, addr: u16, data: &[u8]) -> Result<(), ErrorNumber> {
        let value =
            |f: &gonio_protocol::table::Field| gonio_protocol::table::written_value(f, addr, data);
        if value(&x::TORQUE_ENABLE) == Some(1) {
            let hw = self.mem.hardware_error_status();
            if hw & self.mem.get(&x::SHUTDOWN) as u8 != 0 {
                // Shutdown latched: only REBOOT restores torque.
                return Err(ErrorNumber::ResultFail);
            }
        }
        if value(&x::GOAL_POSITION).is_some() && self.mem.get(&x::BUS_WATCHDOG) == 0xFF {
            return Err(ErrorNumber::DataRange);
        }
        Ok(())
    }

    fn after_write(&mut self, addr: u16, len: u16) {
        if covers(addr, len, &x::OPERATING_MODE) {
            // Changing the mode resets the profile (the reference: write it after).
            self.mem.set(&x::PROFILE_VELOCITY, 0);
            self.mem.set(&x::PROFILE_ACCELERATION, 0);
        }
        if covers(addr, len, &x::TORQUE_ENABLE) && self.torque() != self.torque_on {
            self.torque_on = self.torque();
            if self.torque_on {
                if self.mem.get(&x::OPERATING_MODE) == x::MODE_POSITION as i64 {
                    self.wrap_to_one_turn();
                }
                self.freeze(self.now);
                let (p, _) = self.phys(self.now);
                self.mem.set(&x::GOAL_POSITION, self.reported(p));
                self.last_rx = self.now;
            } else {
                self.freeze(self.now);
            }
        }
        if covers(addr, len, &x::BUS_WATCHDOG) {
            self.last_rx = self.now;
        }
        if covers(addr, len, &x::GOAL_POSITION) && self.torque() {
            self.start_move();
        }
        self.refresh();
    }

    fn on_reboot(&mut self) {
        self.freeze(self.now);
        self.mem.reset_ram();
        self.torque_on = false;
        self.wrap_to_one_turn();
        self.refresh();
    }

    fn on_clear(&mut self, option: u8) -> Result<(), ErrorNumber> {
        // Clear 01: reset the multi-turn count (only while stopped, as the e-manual says).
        if option != 0x01 || self.traj.in_progress(self.now) {
            return Err(ErrorNumber::ResultFail);
        }
        self.wrap_to_one_turn();
        self.refresh();
        Ok(())
    }
}
