//! # simavr-kilobot
//!
//! Runs a Kilobot firmware ELF on simavr's ATmega328P (through `simavr-ffi`), with what tests
//! of a Kilobot need and `avr-tester` lacks: EEPROM contents before boot, the IR receiver's
//! comparator driven by a waveform at given cycles, cycle-stamped pin transitions (IR LED,
//! motor PWM, LED), SRAM and ELF-symbol reads, a program-counter watch, and the lowest stack
//! pointer ever seen (the exact peak stack, for the memory budget).
//!
//! The sleep callback is replaced, so a sleeping MCU costs no wall-clock time.

pub mod eeprom;
pub mod waveform;

use std::collections::VecDeque;
use std::ffi::CString;
use std::path::Path;

use simavr_ffi as ffi;

pub use eeprom::EepromImage;

/// Kilobot clock.
pub const FREQUENCY_HZ: u32 = 8_000_000;
/// Cycles in one kilo-tick (Timer0: 256 counts of 1024 cycles).
pub const TICK_CYCLES: u64 = 256 * 1024;
/// Comparator reference (AIN1) and pulse level (AIN0) in millivolts.
pub const AIN1_REFERENCE_MV: u32 = 250;
pub const AIN0_PULSE_MV: u32 = 500;
/// simavr's AREF: 1023 mV makes an ADC reading equal to the input in mV.
pub const AREF_MV: u32 = 1023;

/// Data-space address of SPL (SPH follows).
const SP_ADDR: usize = 0x5D;
/// The ATmega328P's SRAM: 2 KiB from 0x100.
const SRAM_START: u16 = 0x100;
const SRAM_END: usize = 0x900;

const fn ioctl(a: u8, b: u8, c: u8, d: u8) -> u32 {
    ((a as u32) << 24) | ((b as u32) << 16) | ((c as u32) << 8) | d as u32
}
const IOCTL_EEPROM_SET: u32 = ioctl(b'e', b'e', b's', b'p');
const IOCTL_ACOMP_GETIRQ: u32 = ioctl(b'a', b'c', b'm', b'p');
const IOCTL_ADC_GETIRQ: u32 = ioctl(b'a', b'd', b'c', b'0');
const fn ioctl_ioport(port: u8) -> u32 {
    ioctl(b'i', b'o', b'g', port)
}

/// A pin (or DDR bit) change, stamped with the cycle it happened at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PinEdge {
    pub cycle: u64,
    /// 'B', 'C' or 'D'.
    pub port: char,
    pub pin: u8,
    pub high: bool,
}

/// What can go wrong loading a firmware.
#[derive(Debug)]
pub enum Error {
    NoMcu,
    ElfUnreadable(String),
    SymbolMissing(String),
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::NoMcu => write!(f, "simavr has no atmega328p model"),
            Error::ElfUnreadable(p) => write!(f, "cannot read firmware ELF {p}"),
            Error::SymbolMissing(s) => write!(f, "symbol {s} not in the ELF"),
        }
    }
}

impl std::error::Error for Error {}

/// One pin watch: the callback's context.
struct Watch {
    avr: *mut ffi::avr_t,
    port: char,
    pin: u8,
    /// Watch a DDR bit (IOPORT_IRQ_DIRECTION_ALL) instead of the pin level.
    direction: bool,
    last: Option<bool>,
    log: *mut Vec<PinEdge>,
}

unsafe extern "C" fn on_pin(_irq: *mut ffi::avr_irq_t, value: u32, param: *mut std::ffi::c_void) {
    let w = &mut *(param as *mut Watch);
    let high = if w.direction {
        (value >> w.pin) & 1 != 0
    } else {
        value & 1 != 0
    };
    if w.last == Some(high) {
        return;
    }
    w.last = Some(high);
    (*w.log).push(PinEdge {
        cycle: (*w.avr).cycle,
        port: w.port,
        pin: w.pin,
        high,
    });
}

unsafe extern "C" fn no_sleep(_avr: *mut ffi::avr_t, _how_long: ffi::avr_cycle_count_t) {}

/// A simulated Kilobot.
///
/// Invariant behind every `unsafe` block below: `avr` is the non-null core that
/// `avr_make_mcu_by_name` made in [`Kilobot::load`], initialised there and terminated only in
/// `Drop`, so it is valid for the Kilobot's whole life; the raw pointer makes the type neither
/// `Send` nor `Sync`, so simavr is only ever entered from one thread. Its `data` array spans
/// `ramend + 1` bytes and its `flash` array `flashend + 1`.
pub struct Kilobot {
    avr: *mut ffi::avr_t,
    symbols: Vec<(String, u32, u64)>,
    // Boxed so that the addresses handed to simavr's pin callbacks stay put when the
    // Kilobot moves (the log) or the watch list grows (each watch).
    #[allow(clippy::box_collection)]
    log: Box<Vec<PinEdge>>,
    #[allow(clippy::vec_box)]
    _watches: Vec<Box<Watch>>,
    ain0: *mut ffi::avr_irq_t,
    adc: *mut ffi::avr_irq_t,
    /// Comparator input changes to apply: (cycle, AIN0 high).
    ain_queue: VecDeque<(u64, bool)>,
    min_sp: u16,
    /// SPH has been written and SPL not yet: SP is half old, half new (see [`Kilobot::step`]).
    sp_half_written: bool,
    pc_watch: Vec<(u32, Option<u64>)>,
    stop_at_watch: bool,
    /// Addresses whose every execution is recorded (timing measurements), and the hits.
    pc_trace: Vec<u32>,
    pc_hits: Vec<PcHit>,
    /// Spans with the I flag clear, when recorded: (first cycle, cycle it was set again,
    /// program counter at the start).
    record_irq_off: bool,
    irq_off_since: Option<(u64, u32)>,
    irq_off_spans: Vec<(u64, u64, u32)>,
}

/// One execution of a traced address: the cycle its instruction starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PcHit {
    pub address: u32,
    pub cycle: u64,
}

impl Kilobot {
    /// Loads `elf` on an ATmega328P at 8 MHz with `eeprom` in its EEPROM, at cycle 0 of reset.
    pub fn load(elf: &Path, eeprom: &EepromImage) -> Result<Kilobot, Error> {
        let symbols = read_symbols(elf)?;
        // SAFETY: every pointer passed to simavr is either the core it just made (checked
        // non-null before use) or a live local (`name`, `path`, `fw`, `desc`, which simavr
        // copies from during the call); the IRQ pointers it returns belong to that core.
        unsafe {
            let name = CString::new("atmega328p").unwrap();
            let avr = ffi::avr_make_mcu_by_name(name.as_ptr());
            if avr.is_null() {
                return Err(Error::NoMcu);
            }
            ffi::avr_init(avr);
            let path = CString::new(elf.to_string_lossy().as_bytes()).unwrap();
            let mut fw: Box<ffi::elf_firmware_t> = Box::new(std::mem::zeroed());
            if ffi::elf_read_firmware(path.as_ptr(), &mut *fw) != 0 {
                return Err(Error::ElfUnreadable(elf.display().to_string()));
            }
            ffi::avr_load_firmware(avr, &mut *fw);
            (*avr).frequency = FREQUENCY_HZ;
            (*avr).aref = AREF_MV;
            (*avr).avcc = 3300;
            (*avr).vcc = 3300;
            (*avr).sleep = Some(no_sleep);
            // Log level 0: simavr's messages (e.g. its unimplemented ADC trigger) stay quiet.
            (*avr).set_log(0);

            let mut bytes = eeprom.bytes().to_vec();
            let mut desc = ffi::avr_eeprom_desc_t {
                ee: bytes.as_mut_ptr(),
                offset: 0,
                size: bytes.len() as u32,
            };
            ffi::avr_ioctl(
                avr,
                IOCTL_EEPROM_SET,
                &mut desc as *mut _ as *mut std::ffi::c_void,
            );

            let ain0 = ffi::avr_io_getirq(avr, IOCTL_ACOMP_GETIRQ, ffi::ACOMP_IRQ_AIN0 as i32);
            let ain1 = ffi::avr_io_getirq(avr, IOCTL_ACOMP_GETIRQ, ffi::ACOMP_IRQ_AIN1 as i32);
            ffi::avr_raise_irq(ain1, AIN1_REFERENCE_MV);
            ffi::avr_raise_irq(ain0, 0);
            let adc = ffi::avr_io_getirq(avr, IOCTL_ADC_GETIRQ, ffi::ADC_IRQ_ADC0 as i32);

            let mut kb = Kilobot {
                avr,
                symbols,
                log: Box::new(Vec::new()),
                _watches: Vec::new(),
                ain0,
                adc,
                ain_queue: VecDeque::new(),
                min_sp: u16::MAX,
                sp_half_written: false,
                pc_watch: Vec::new(),
                stop_at_watch: true,
                pc_trace: Vec::new(),
                pc_hits: Vec::new(),
                record_irq_off: false,
                irq_off_since: None,
                irq_off_spans: Vec::new(),
            };
            for pin in [0u8, 1, 2, 3, 6, 7] {
                kb.watch('B', pin, false);
            }
            kb.watch('D', 3, false);
            for (port, pin) in [('D', 5), ('D', 4), ('C', 3), ('C', 2), ('C', 5), ('C', 4)] {
                kb.watch(port, pin, true);
            }
            Ok(kb)
        }
    }

    /// Logs the edges of a pin (or a port's DDR bits) into `log`.
    ///
    /// # Safety
    /// Only while `self.avr` is valid (the type's invariant); the `Watch` handed to simavr is
    /// boxed and kept in `_watches`, and `log` is boxed, so both outlive every callback.
    unsafe fn watch(&mut self, port: char, pin: u8, direction: bool) {
        let irq_index = if direction {
            ffi::IOPORT_IRQ_DIRECTION_ALL as i32
        } else {
            pin as i32
        };
        let irq = ffi::avr_io_getirq(self.avr, ioctl_ioport(port as u8), irq_index);
        if irq.is_null() {
            return;
        }
        let mut w = Box::new(Watch {
            avr: self.avr,
            port,
            pin,
            direction,
            last: if direction { Some(false) } else { None },
            log: &mut *self.log,
        });
        ffi::avr_irq_register_notify(
            irq,
            Some(on_pin),
            &mut *w as *mut Watch as *mut std::ffi::c_void,
        );
        self._watches.push(w);
    }

    /// The I flag (global interrupt enable) of SREG.
    pub fn interrupts_enabled(&self) -> bool {
        // SAFETY: `avr` is valid (the type's invariant); a plain field read.
        unsafe { (*self.avr).sreg[7] != 0 }
    }

    /// Current cycle.
    pub fn cycle(&self) -> u64 {
        // SAFETY: `avr` is valid (the type's invariant); a plain field read.
        unsafe { (*self.avr).cycle }
    }

    /// Program counter (byte address).
    pub fn pc(&self) -> u32 {
        // SAFETY: `avr` is valid (the type's invariant); a plain field read.
        unsafe { (*self.avr).pc }
    }

    /// Whether simavr stopped the core (crash, or the watched address was reached).
    pub fn is_stopped(&self) -> bool {
        // SAFETY: `avr` is valid (the type's invariant); a plain field read.
        let s = unsafe { (*self.avr).state };
        s == ffi::cpu_Done as i32 || s == ffi::cpu_Crashed as i32 || s == ffi::cpu_Stopped as i32
    }

    /// Runs until `cycle` (or until a watched address is reached, or the core stops).
    pub fn run_until(&mut self, cycle: u64) {
        while self.cycle() < cycle {
            if !self.step() {
                break;
            }
        }
    }

    /// Runs `cycles` more cycles.
    pub fn run_cycles(&mut self, cycles: u64) {
        let end = self.cycle() + cycles;
        self.run_until(end);
    }

    /// Runs for `ms` milliseconds of Kilobot time.
    pub fn run_ms(&mut self, ms: u64) {
        self.run_cycles(ms * (FREQUENCY_HZ as u64 / 1000));
    }

    /// One instruction (or one sleep slice). Returns false when the run must stop.
    pub fn step(&mut self) -> bool {
        // SAFETY: `avr` and the comparator IRQ `ain0` belong to the valid core (the type's
        // invariant); `avr_run` is entered from this thread only, and the pin callbacks it
        // makes write to the boxed log and watches this Kilobot owns.
        unsafe {
            while let Some(&(at, high)) = self.ain_queue.front() {
                if at > (*self.avr).cycle {
                    break;
                }
                ffi::avr_raise_irq(self.ain0, if high { AIN0_PULSE_MV } else { 0 });
                self.ain_queue.pop_front();
            }
            // The instruction about to run: a frame's prologue and epilogue write the stack
            // pointer's high byte (I/O 0x3E) first and its low byte (0x3D) two instructions
            // later, so in between SP holds the new high byte with the old low byte. Crossing
            // a 256-byte page that transient is up to 255 bytes off; it is not a stack depth.
            let op = self.flash_word((*self.avr).pc);
            let out_to =
                |op: u16| (op & 0xF800 == 0xB800).then_some(((op >> 5) & 0x30) | (op & 0x0F));
            match out_to(op) {
                Some(0x3E) => self.sp_half_written = true,
                Some(0x3D) => self.sp_half_written = false,
                _ => {}
            }
            let state = ffi::avr_run(self.avr);
            let data = (*self.avr).data;
            let sp = u16::from(*data.add(SP_ADDR)) | (u16::from(*data.add(SP_ADDR + 1)) << 8);
            if sp < self.min_sp && !self.sp_half_written {
                self.min_sp = sp;
            }
            let pc = (*self.avr).pc;
            let cycle = (*self.avr).cycle;
            if !self.pc_trace.is_empty() && self.pc_trace.contains(&pc) {
                self.pc_hits.push(PcHit { address: pc, cycle });
            }
            if self.record_irq_off {
                let off = (*self.avr).sreg[7] == 0;
                match (off, self.irq_off_since) {
                    (true, None) => self.irq_off_since = Some((cycle, pc)),
                    (false, Some((from, at))) => {
                        self.irq_off_spans.push((from, cycle, at));
                        self.irq_off_since = None;
                    }
                    _ => {}
                }
            }
            let mut hit = false;
            for w in self.pc_watch.iter_mut() {
                if w.0 == pc && w.1.is_none() {
                    w.1 = Some(cycle);
                    hit = true;
                }
            }
            if hit && self.stop_at_watch {
                return false;
            }
            !(state == ffi::cpu_Done as i32 || state == ffi::cpu_Crashed as i32)
        }
    }

    /// Records the first cycle the program counter equals `byte_address` (runs stop there).
    pub fn watch_pc(&mut self, byte_address: u32) {
        self.pc_watch.push((byte_address, None));
    }

    /// Cycle at which a watched address was first reached.
    pub fn pc_reached(&self, byte_address: u32) -> Option<u64> {
        self.pc_watch
            .iter()
            .find(|w| w.0 == byte_address)
            .and_then(|w| w.1)
    }

    /// Forgets that watched addresses were reached (to detect the next time).
    pub fn rearm_pc_watches(&mut self) {
        for w in self.pc_watch.iter_mut() {
            w.1 = None;
        }
    }

    /// Records every later execution of the instruction at `byte_address` (runs go on).
    pub fn trace_pc(&mut self, byte_address: u32) {
        self.pc_trace.push(byte_address);
    }

    /// The traced executions so far, in order.
    pub fn pc_hits(&self) -> &[PcHit] {
        &self.pc_hits
    }

    /// Forgets the traced executions so far.
    pub fn clear_pc_hits(&mut self) {
        self.pc_hits.clear();
    }

    /// Starts recording the spans in which interrupts are disabled (the I flag clear), as seen
    /// between instructions: interrupt handlers and the main loop's critical sections.
    pub fn record_interrupts_off(&mut self) {
        self.record_irq_off = true;
    }

    /// The recorded spans with interrupts off: (first cycle, cycle they were on again, program
    /// counter where they went off).
    pub fn interrupts_off_spans(&self) -> &[(u64, u64, u32)] {
        &self.irq_off_spans
    }

    /// Whether the stack pointer is whole: false between a write of its high byte and the
    /// write of its low byte, when it is half old, half new (see [`Kilobot::step`]).
    pub fn stack_pointer_settled(&self) -> bool {
        !self.sp_half_written
    }

    /// One 16-bit word of program flash at a byte address.
    /// Addresses beyond the flash read as 0xFFFF (erased flash).
    pub fn flash_word(&self, byte_address: u32) -> u16 {
        // SAFETY: `avr` is valid (the type's invariant) and both bytes read lie within its
        // `flashend + 1` bytes of flash (checked first).
        unsafe {
            let a = byte_address as usize;
            if a >= (*self.avr).flashend as usize {
                return 0xFFFF;
            }
            let f = (*self.avr).flash;
            u16::from(*f.add(a)) | (u16::from(*f.add(a + 1)) << 8)
        }
    }

    /// Panics unless `address..address + len` lies in the data space (a harness bug).
    fn check_data_range(&self, address: u16, len: usize) {
        // SAFETY: `avr` is valid (the type's invariant); a plain field read.
        let size = unsafe { (*self.avr).ramend } as usize + 1;
        let end = address as usize + len;
        assert!(
            end <= size,
            "data {address:#x}..{end:#x} beyond the data space ({size:#x})"
        );
    }

    /// A function symbol's byte address and size in flash.
    pub fn function(&self, name: &str) -> Result<(u32, u64), Error> {
        self.symbols
            .iter()
            .find(|(n, a, _)| n == name && *a < 0x80_0000)
            .map(|&(_, a, s)| (a, s))
            .ok_or_else(|| Error::SymbolMissing(name.to_string()))
    }

    /// The first function symbol whose (mangled) name contains `part`: byte address and size.
    pub fn function_containing(&self, part: &str) -> Option<(u32, u64)> {
        self.symbols
            .iter()
            .find(|(n, a, s)| n.contains(part) && *a < 0x80_0000 && *s > 0)
            .map(|&(_, a, s)| (a, s))
    }

    /// The (mangled) name of the function symbol holding flash byte address `address`.
    pub fn function_at(&self, address: u32) -> Option<&str> {
        self.symbols
            .iter()
            .find(|(_, a, s)| *a < 0x80_0000 && (*a..*a + *s as u32).contains(&address))
            .map(|(n, _, _)| n.as_str())
    }

    /// Every pin / LED-DDR change so far.
    pub fn edges(&self) -> &[PinEdge] {
        &self.log
    }

    /// Changes of one pin (`port`, `pin`) so far.
    pub fn pin_edges(&self, port: char, pin: u8) -> Vec<PinEdge> {
        self.log
            .iter()
            .copied()
            .filter(|e| e.port == port && e.pin == pin)
            .collect()
    }

    /// Sets the comparator's AIN0 high or low at `cycle` (not before the present).
    pub fn drive_comparator(&mut self, cycle: u64, high: bool) {
        let pos = self
            .ain_queue
            .iter()
            .position(|&(c, _)| c > cycle)
            .unwrap_or(self.ain_queue.len());
        self.ain_queue.insert(pos, (cycle, high));
    }

    /// Puts a whole frame on the receiver, first pulse at `start_cycle` (kilolib's timing).
    pub fn inject_frame(&mut self, bytes: &[u8; 12], start_cycle: u64) {
        for rise in waveform::frame_pulses(bytes) {
            self.drive_comparator(start_cycle + rise, true);
            self.drive_comparator(start_cycle + rise + waveform::PULSE_CYCLES, false);
        }
    }

    /// Cycle at which an injected frame starting now + 100 cycles ends.
    pub fn inject_frame_now(&mut self, bytes: &[u8; 12]) -> u64 {
        let start = self.cycle() + 100;
        self.inject_frame(bytes, start);
        start + waveform::FRAME_CYCLES
    }

    /// Sets an ADC input (channel 0..=7) in millivolts (= the reading, with AREF 1023 mV).
    pub fn set_adc_mv(&mut self, channel: u8, mv: u32) {
        // SAFETY: `avr` is valid (the type's invariant); simavr returns null for a channel it
        // lacks, which `avr_raise_irq` is not given.
        unsafe {
            let irq = ffi::avr_io_getirq(
                self.avr,
                IOCTL_ADC_GETIRQ,
                ffi::ADC_IRQ_ADC0 as i32 + channel as i32,
            );
            let _ = self.adc;
            if !irq.is_null() {
                ffi::avr_raise_irq(irq, mv);
            }
        }
    }

    /// Sets a pin's input level (e.g. PD0 low = charging).
    pub fn set_input(&mut self, port: char, pin: u8, high: bool) {
        // SAFETY: `avr` is valid (the type's invariant); simavr returns null for a port or
        // pin it lacks, which `avr_raise_irq` is not given.
        unsafe {
            let irq = ffi::avr_io_getirq(self.avr, ioctl_ioport(port as u8), pin as i32);
            if !irq.is_null() {
                ffi::avr_raise_irq(irq, high as u32);
            }
        }
    }

    /// Reads data memory (SRAM 0x100.., or I/O registers below).
    pub fn read_data(&self, address: u16, len: usize) -> Vec<u8> {
        self.check_data_range(address, len);
        // SAFETY: `avr` is valid (the type's invariant) and the range lies in its data array
        // (checked above).
        unsafe { std::slice::from_raw_parts((*self.avr).data.add(address as usize), len).to_vec() }
    }

    /// The stack pointer (SPL and SPH; see [`Kilobot::stack_pointer_settled`] for when it is
    /// half written).
    pub fn stack_pointer(&self) -> u16 {
        u16::from(self.data_byte(SP_ADDR as u16))
            | (u16::from(self.data_byte(SP_ADDR as u16 + 1)) << 8)
    }

    /// One data byte.
    pub fn data_byte(&self, address: u16) -> u8 {
        self.check_data_range(address, 1);
        // SAFETY: `avr` is valid (the type's invariant) and the byte lies in its data array
        // (checked above).
        unsafe { *(*self.avr).data.add(address as usize) }
    }

    /// Writes data memory (SRAM 0x100..=0x8FF) between two instructions, as a test-only input
    /// path into the firmware (e.g. the trace-replay mailbox). Panics on an address range
    /// outside the SRAM: a harness bug, not a firmware one.
    pub fn write_data(&mut self, address: u16, bytes: &[u8]) {
        let end = address as usize + bytes.len();
        assert!(
            address >= SRAM_START && end <= SRAM_END,
            "write_data {address:#x}..{end:#x} outside SRAM"
        );
        // SAFETY: `avr` is valid (the type's invariant) and the range lies in the SRAM part of
        // its data array (asserted above); `bytes` is a distinct Rust slice, so no overlap.
        unsafe {
            std::ptr::copy_nonoverlapping(
                bytes.as_ptr(),
                (*self.avr).data.add(address as usize),
                bytes.len(),
            );
        }
    }

    /// Runs until the data byte at `address` satisfies `done`, at most `max_cycles` more
    /// cycles. Returns the byte, or `None` when the budget ran out or the core stopped.
    pub fn run_until_byte(
        &mut self,
        address: u16,
        max_cycles: u64,
        done: impl Fn(u8) -> bool,
    ) -> Option<u8> {
        let end = self.cycle() + max_cycles;
        loop {
            let b = self.data_byte(address);
            if done(b) {
                return Some(b);
            }
            if self.cycle() >= end || !self.step() {
                return None;
            }
        }
    }

    /// A data symbol's SRAM address and size (from the ELF symbol table).
    pub fn symbol(&self, name: &str) -> Result<(u16, u64), Error> {
        self.symbols
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|&(_, a, s)| ((a & 0xFFFF) as u16, s))
            .ok_or_else(|| Error::SymbolMissing(name.to_string()))
    }

    /// The bytes of a data symbol.
    pub fn read_symbol(&self, name: &str) -> Result<Vec<u8>, Error> {
        let (addr, size) = self.symbol(name)?;
        Ok(self.read_data(addr, size as usize))
    }

    /// The EEPROM as the firmware left it.
    pub fn eeprom(&self) -> Vec<u8> {
        // SAFETY: `avr` is valid (the type's invariant); simavr's EEPROM-get ioctl points
        // `desc.ee` at its own EEPROM copy of `desc.size` = 1024 bytes (or leaves it at
        // `bytes`, as long), and 1024 bytes are read from it before anything else runs.
        unsafe {
            let mut bytes = vec![0u8; 1024];
            let mut desc = eeprom_get_desc(&mut bytes);
            ffi::avr_ioctl(
                self.avr,
                ioctl(b'e', b'e', b'g', b'p'),
                &mut desc as *mut _ as *mut std::ffi::c_void,
            );
            std::slice::from_raw_parts(desc.ee, 1024).to_vec()
        }
    }

    /// The lowest stack pointer seen since load or the last reset of the watermark.
    pub fn min_stack_pointer(&self) -> u16 {
        self.min_sp
    }

    /// Starts the watermark afresh.
    pub fn reset_min_stack_pointer(&mut self) {
        self.min_sp = u16::MAX;
    }

    /// LED colour shown now, kilolib RGB: each channel 0..=3 from its two DDR bits.
    pub fn led(&self) -> (u8, u8, u8) {
        let ddrc = self.data_byte(0x27);
        let ddrd = self.data_byte(0x2A);
        let bit = |v: u8, b: u8| (v >> b) & 1;
        (
            bit(ddrd, 5) | (bit(ddrd, 4) << 1),
            bit(ddrc, 3) | (bit(ddrc, 2) << 1),
            bit(ddrc, 5) | (bit(ddrc, 4) << 1),
        )
    }

    /// Timer2 compare registers (left, right duty).
    pub fn motor_duties(&self) -> (u8, u8) {
        (self.data_byte(0xB3), self.data_byte(0xB4))
    }

    /// The PWM the motor pins output, read from Timer2's registers as the datasheet defines it:
    /// for PB3 (OC2A, left) and PD3 (OC2B, right), `Some(duty)` (high for duty / 255 of each
    /// period) when the pin is an output in non-inverting phase-correct 8-bit PWM with the
    /// timer clocked, `None` when the pin is not driven by the PWM.
    ///
    /// simavr's phase-correct ("fc_pwm") mode does not toggle the OC2A/OC2B pins, so the
    /// waveform cannot be recorded as edges; this is the closest level it models.
    pub fn motor_pwm(&self) -> (Option<u8>, Option<u8>) {
        let tccr2a = self.data_byte(0xB0);
        let tccr2b = self.data_byte(0xB1);
        let wgm = (tccr2a & 0b11) | ((tccr2b >> 1) & 0b100);
        let clocked = tccr2b & 0b111 != 0;
        let phase_correct = wgm == 1 && clocked;
        let ddrb = self.data_byte(0x24);
        let ddrd = self.data_byte(0x2A);
        let com2a = (tccr2a >> 6) & 0b11;
        let com2b = (tccr2a >> 4) & 0b11;
        let left =
            (phase_correct && com2a == 0b10 && ddrb & (1 << 3) != 0).then(|| self.data_byte(0xB3));
        let right =
            (phase_correct && com2b == 0b10 && ddrd & (1 << 3) != 0).then(|| self.data_byte(0xB4));
        (left, right)
    }
}

fn eeprom_get_desc(bytes: &mut [u8]) -> ffi::avr_eeprom_desc_t {
    ffi::avr_eeprom_desc_t {
        ee: bytes.as_mut_ptr(),
        offset: 0,
        size: bytes.len() as u32,
    }
}

impl Drop for Kilobot {
    fn drop(&mut self) {
        // SAFETY: `avr` is valid until here (the type's invariant) and is never used after.
        unsafe {
            ffi::avr_terminate(self.avr);
        }
    }
}

/// Symbols of the ELF: (name, address, size).
fn read_symbols(elf: &Path) -> Result<Vec<(String, u32, u64)>, Error> {
    use object::{Object, ObjectSymbol};
    let data = std::fs::read(elf).map_err(|_| Error::ElfUnreadable(elf.display().to_string()))?;
    let file =
        object::File::parse(&*data).map_err(|_| Error::ElfUnreadable(elf.display().to_string()))?;
    Ok(file
        .symbols()
        .filter_map(|s| {
            s.name()
                .ok()
                .map(|n| (n.to_string(), s.address() as u32, s.size()))
        })
        .collect())
}

/// All symbol names of an ELF (for checks such as "no panic path is linked").
pub fn symbol_names(elf: &Path) -> Result<Vec<String>, Error> {
    Ok(read_symbols(elf)?.into_iter().map(|(n, _, _)| n).collect())
}

/// Runs two Kilobots in lock-step (by cycle) with `a`'s IR LED (PORTB `tx_mask` pins) driving
/// `b`'s comparator, until both reach `cycle`. Returns how many edges were forwarded.
pub fn run_linked(a: &mut Kilobot, b: &mut Kilobot, tx_mask: u8, cycle: u64) -> usize {
    let mut forwarded = a.log.len();
    let start = forwarded;
    let mut level = false;
    while a.cycle() < cycle || b.cycle() < cycle {
        if a.cycle() <= b.cycle() && a.cycle() < cycle {
            if !a.step() {
                break;
            }
            while forwarded < a.log.len() {
                let e = a.log[forwarded];
                forwarded += 1;
                if e.port == 'B' && tx_mask & (1 << e.pin) != 0 && e.high != level {
                    level = e.high;
                    b.drive_comparator(e.cycle, e.high);
                }
            }
        } else if !b.step() {
            break;
        }
    }
    forwarded - start
}
