//! ARK's "three-in-one" messages: the wire format, this project's commands in it, the host-side
//! encoder and the robot-side decoder.
//!
//! # Wire format (ARK, message type 0)
//! The 9 data bytes are 3 slots of 3 bytes; a slot is a 10-bit robot id, a 4-bit kind and 10
//! bits of data: `b0 = id >> 2; b1 = (id & 3) << 6 | kind << 2 | data >> 8; b2 = data & 0xFF`.
//! Id 1023 marks an empty slot. A robot reads only the first slot carrying its own id.
//!
//! **Wide form** (robots with ids 1023 and above, swarms of more than 1023): bytes 0-2 are
//! `FF FF FF` (a slot of id 1023, so no narrow reader takes it, and never what the encoder
//! writes for an empty slot, `FF C0 00`), bytes 3-4 the robot id (little-endian, 0..=65534),
//! byte 5 the kind, bytes 6-7 the data (little-endian), byte 8 zero: one command, one robot
//! ([`wide_frame`]). Ids below 1023 are always sent in the narrow form.
//!
//! # Commands (this project's use of the 14 bits)
//! ARK addresses one slot per robot per fix (the authors' model sends a fix at most every
//! max(1 s, N x 0.05 / 3 s): 3 slots per 50 ms packet), so a fix must fit one slot.
//! - kind 0..=14: **position fix**, heading sector = kind (15 sectors of 24 degrees, as the
//!   authors quantised heading); data = `x_cell << 5 | y_cell`, 5 bits each.
//! - kind 15: **control**; data bits 9..8 = operation:
//!   - op 0: **set commitment**: bit 0 = b_c, bits 7..1 zero;
//!   - op 1: **set threshold**: bits 7..0 = tau in percent, 0..=100 (only the quorum bit and
//!     the LED depend on tau; the buffer does not, so this can change at any time);
//!   - ops 2..=3: reserved (dropped and counted as malformed).
//!
//! # Position quantisation
//! 2 cm cells and 15 headings do not fit 14 bits for a 1 m arena (50 x 50 x 15 > 2^14). Each
//! axis is cut into 32 cells of `max(20 mm, ceil(side / 32))` ([`PositionGrid`]); the robot takes
//! the centre of the cell (clamped to the arena). So:
//!
//! | arena side | cell  | worst position error per axis |
//! |-----------:|------:|------------------------------:|
//! | <= 640 mm  | 20 mm | 10 mm (the authors' 2 cm)     |
//! | 1000 mm    | 32 mm | 16 mm                         |
//! | 2000 mm    | 63 mm | 31.5 mm                       |
//!
//! The arrival tolerance is raised to half a cell when that exceeds the 2 cm of the paper (a
//! 32 mm grid keeps 20 mm; a 63 mm grid needs 32 mm), so every waypoint stays reachable.
//! A fix whose cell lies outside the robot's arena is malformed (dropped and counted).
//!
//! # Individual fixes (message type 1): the authors' 2 cm
//! The authors' ARK model sends each robot its own message (their `ARK_INDIVIDUAL_MSG`, type 1)
//! with the position floored to 2 cm cells in every arena and the heading floored to 24 degree
//! sectors; the robot takes the cell's lower corner and the sector's lower edge, as their
//! controller reads `cell * 0.02` and `sector * 24`. [`IndividualFix`] is that message in this
//! project's layout: data bytes 0-1 the robot id (little-endian, 0..=65534), 2 and 3 the low
//! bytes of the x and y cells (20 mm each), 4 the sector (0..=14), 5 the cells' high bits (x in
//! bits 0-3, y in bits 4-7: cells up to 4095, arenas up to 81.9 m; zero below 5.12 m, so a
//! small arena's frames are what they were), 6-8 zero. One robot per frame.
//!
//! # Frame of reference
//! x along the arena width, y along its height, heading counter-clockwise from +x (see
//! [`crate::waypoint`]). ARK's camera frame has y downwards: the host flips y (and the sense
//! of the heading) before calling [`PositionFix::quantise`].

use crate::digest::{Digest, StateDigest};
use crate::frame::{message_type, Frame, DATA_LEN};
use crate::params::Arena;
use crate::waypoint::{sector_from_binary_angle, Pose, SECTORS};

/// The id of an empty slot.
pub const EMPTY_ID: u16 = 1023;
/// The id no frame can address: ids run 0..=65534 in the wide forms.
pub const NO_ROBOT: u16 = u16::MAX;
/// The first three bytes of a wide-form ARK frame.
const WIDE_MARK: [u8; 3] = [0xFF; 3];
/// Largest cell of an [`IndividualFix`] (12 bits).
pub const INDIVIDUAL_MAX_CELL: u16 = 0x0FFF;
/// Slots in one ARK message.
pub const SLOTS: usize = 3;
/// Position cells per axis.
pub const GRID_CELLS: u16 = 32;
/// Smallest position cell: the authors' 2 cm.
pub const MIN_CELL_MM: u16 = 20;

const KIND_CONTROL: u8 = 15;
const OP_SET_COMMITMENT: u16 = 0;
const OP_SET_THRESHOLD: u16 = 1;

/// One raw slot: 10-bit id, 4-bit kind, 10-bit data.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Slot {
    /// Robot id (1023 = empty).
    pub id: u16,
    /// Kind, 0..=15.
    pub kind: u8,
    /// Data, 0..=1023.
    pub data: u16,
}

impl Slot {
    /// The empty slot.
    pub const EMPTY: Slot = Slot {
        id: EMPTY_ID,
        kind: 0,
        data: 0,
    };

    /// The 3 bytes on the wire (fields masked to their widths).
    pub const fn encode(self) -> [u8; 3] {
        let id = self.id & 0x3FF;
        let kind = self.kind & 0xF;
        let data = self.data & 0x3FF;
        [
            (id >> 2) as u8,
            (((id & 3) << 6) as u8) | (kind << 2) | ((data >> 8) as u8),
            data as u8,
        ]
    }

    /// The slot in 3 wire bytes (every bit pattern is a slot).
    pub const fn decode(b: [u8; 3]) -> Slot {
        Slot {
            id: ((b[0] as u16) << 2) | ((b[1] >> 6) as u16),
            kind: (b[1] >> 2) & 0xF,
            data: (((b[1] & 3) as u16) << 8) | b[2] as u16,
        }
    }
}

/// How positions map to 5-bit cells for one arena.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PositionGrid {
    arena: Arena,
    cell_x_mm: u16,
    cell_y_mm: u16,
}

const fn cell_for(side: u16) -> u16 {
    let c = (side as u32 + GRID_CELLS as u32 - 1) >> 5;
    if c < MIN_CELL_MM as u32 {
        MIN_CELL_MM
    } else {
        c as u16
    }
}

impl PositionGrid {
    /// The grid for `arena`.
    pub const fn new(arena: Arena) -> PositionGrid {
        PositionGrid {
            arena,
            cell_x_mm: cell_for(arena.width_mm),
            cell_y_mm: cell_for(arena.height_mm),
        }
    }

    /// Cell size along x, mm.
    pub const fn cell_x_mm(&self) -> u16 {
        self.cell_x_mm
    }

    /// Cell size along y, mm.
    pub const fn cell_y_mm(&self) -> u16 {
        self.cell_y_mm
    }

    /// The arrival tolerance the grid needs: half the larger cell, rounded up.
    pub const fn min_arrival_mm(&self) -> u16 {
        let c = if self.cell_x_mm > self.cell_y_mm {
            self.cell_x_mm
        } else {
            self.cell_y_mm
        };
        c.div_ceil(2)
    }

    /// The centre of cell `cell` on an axis of `side` mm with `cell_mm` cells; `None` if the
    /// cell starts outside the arena.
    const fn centre(cell: u8, cell_mm: u16, side: u16) -> Option<u16> {
        let start = cell as u32 * cell_mm as u32;
        if cell as u16 >= GRID_CELLS || start >= side as u32 {
            return None;
        }
        let c = start + (cell_mm as u32 >> 1);
        Some(if c > side as u32 { side } else { c as u16 })
    }

    /// The pose a fix stands for, or `None` if a cell or the sector is outside the arena.
    pub const fn pose(&self, fix: PositionFix) -> Option<Pose> {
        if fix.sector >= SECTORS {
            return None;
        }
        let x = match Self::centre(fix.x_cell, self.cell_x_mm, self.arena.width_mm) {
            Some(x) => x,
            None => return None,
        };
        let y = match Self::centre(fix.y_cell, self.cell_y_mm, self.arena.height_mm) {
            Some(y) => y,
            None => return None,
        };
        Some(Pose {
            x_mm: x,
            y_mm: y,
            sector: fix.sector,
        })
    }
}

/// A position fix as it travels: two 5-bit cells and a heading sector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PositionFix {
    /// x cell, 0..=31.
    pub x_cell: u8,
    /// y cell, 0..=31.
    pub y_cell: u8,
    /// Heading sector, 0..=14.
    pub sector: u8,
}

impl PositionFix {
    /// Quantises a tracked pose (host side): positions in mm (clamped to the arena),
    /// heading as a binary angle (65536 = one turn, counter-clockwise from +x).
    pub fn quantise(grid: &PositionGrid, x_mm: u16, y_mm: u16, heading: u16) -> PositionFix {
        let cx = x_mm.min(grid.arena.width_mm) / grid.cell_x_mm;
        let cy = y_mm.min(grid.arena.height_mm) / grid.cell_y_mm;
        PositionFix {
            x_cell: cx.min(GRID_CELLS - 1) as u8,
            y_cell: cy.min(GRID_CELLS - 1) as u8,
            sector: sector_from_binary_angle(heading),
        }
    }
}

/// The message type of [`IndividualFix`].
pub const INDIVIDUAL_FIX_TYPE: u8 = 0x01;
/// Cell of an [`IndividualFix`], mm (the authors' 2 cm).
pub const INDIVIDUAL_CELL_MM: u16 = 20;

/// A position fix for one robot in a frame of its own (type 1): 2 cm cells, floored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct IndividualFix {
    /// The robot addressed, 0..=65534.
    pub id: u16,
    /// x cell: x = 20 mm * cell, 0..=4095.
    pub x_cell: u16,
    /// y cell, 0..=4095.
    pub y_cell: u16,
    /// Heading sector, 0..=14 (floored: sector s covers [24 s, 24 s + 24) degrees).
    pub sector: u8,
}

impl IndividualFix {
    /// Host side: floors a tracked pose, positions in mm, heading as a binary angle (65536 =
    /// one turn, counter-clockwise from +x). Cells saturate at 4095 (81.9 m).
    pub fn quantise(id: u16, x_mm: u16, y_mm: u16, heading: u16) -> IndividualFix {
        let cell = |v: u16| (v / INDIVIDUAL_CELL_MM).min(INDIVIDUAL_MAX_CELL);
        // floor(heading * 15 / 65536) is 0..=14.
        let sector = ((heading as u32 * SECTORS as u32) >> 16) as u8;
        IndividualFix {
            id,
            x_cell: cell(x_mm),
            y_cell: cell(y_mm),
            sector,
        }
    }

    /// The frame (type 1, CRC computed); `BadId` or `Malformed` for out-of-range fields.
    pub const fn frame(&self) -> Result<Frame, ArkError> {
        if self.id == NO_ROBOT {
            return Err(ArkError::BadId(self.id));
        }
        if self.sector >= SECTORS
            || self.x_cell > INDIVIDUAL_MAX_CELL
            || self.y_cell > INDIVIDUAL_MAX_CELL
        {
            return Err(ArkError::Malformed);
        }
        let data = [
            self.id as u8,
            (self.id >> 8) as u8,
            self.x_cell as u8,
            self.y_cell as u8,
            self.sector,
            ((self.x_cell >> 8) as u8) | (((self.y_cell >> 8) as u8) << 4),
            0,
            0,
            0,
        ];
        Ok(Frame::new(data, INDIVIDUAL_FIX_TYPE))
    }

    /// Robot side: the fix if `frame` addresses `uid`, `Ok(None)` if it addresses another
    /// robot. Reserved bytes must be zero.
    pub const fn read_for(frame: &Frame, uid: u16) -> Result<Option<IndividualFix>, ArkError> {
        IndividualFix::read(frame, uid, true)
    }

    /// [`IndividualFix::read_for`], with `wide` false for a robot that reads only the narrow
    /// form (ids below 1023, cells below 256): a fix with cells above 255 is malformed there.
    pub const fn read(
        frame: &Frame,
        uid: u16,
        wide: bool,
    ) -> Result<Option<IndividualFix>, ArkError> {
        if frame.msg_type() != INDIVIDUAL_FIX_TYPE {
            return Err(ArkError::WrongType(frame.msg_type()));
        }
        let b = frame.bytes();
        let id = b[0] as u16 | (b[1] as u16) << 8;
        // The narrow form has no high nibbles: byte 5 is reserved there, like 6-8.
        let reserved = if wide { 0 } else { b[5] };
        if id == NO_ROBOT || b[4] >= SECTORS || b[6] | b[7] | b[8] | reserved != 0 {
            return Err(ArkError::Malformed);
        }
        if id != uid {
            return Ok(None);
        }
        // The cells' high nibbles (zero in the narrow form).
        let high = if wide { b[5] } else { 0 };
        Ok(Some(IndividualFix {
            id,
            x_cell: b[2] as u16 | ((high & 0x0F) as u16) << 8,
            y_cell: b[3] as u16 | ((high >> 4) as u16) << 8,
            sector: b[4],
        }))
    }

    /// [`IndividualFix::pose`] of a fix read in the narrow form (cells below 256, which
    /// [`IndividualFix::read`] guarantees without `wide`): the same pose in 16-bit arithmetic.
    pub const fn pose_narrow(&self, arena: Arena) -> Option<Pose> {
        let x = (self.x_cell as u8) as u16 * INDIVIDUAL_CELL_MM;
        let y = (self.y_cell as u8) as u16 * INDIVIDUAL_CELL_MM;
        if x > arena.width_mm || y > arena.height_mm || self.sector >= SECTORS {
            return None;
        }
        Some(Pose {
            x_mm: x,
            y_mm: y,
            sector: self.sector,
        })
    }

    /// The pose the robot takes: the cell's lower corner, `None` outside `arena`.
    pub const fn pose(&self, arena: Arena) -> Option<Pose> {
        let x = self.x_cell as u32 * INDIVIDUAL_CELL_MM as u32;
        let y = self.y_cell as u32 * INDIVIDUAL_CELL_MM as u32;
        if x > arena.width_mm as u32 || y > arena.height_mm as u32 || self.sector >= SECTORS {
            return None;
        }
        Some(Pose {
            x_mm: x as u16,
            y_mm: y as u16,
            sector: self.sector,
        })
    }
}

/// A command for one robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ArkCommand {
    /// Where the robot is.
    Position(PositionFix),
    /// Where the robot is, from an [`IndividualFix`] frame (not a three-in-one slot).
    Individual(IndividualFix),
    /// Set the robot's commitment b_c.
    SetCommitment(bool),
    /// Set the quorum threshold tau to this many percent (0..=100).
    SetThreshold(u8),
}

/// Why an ARK message or slot is not acceptable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ArkError {
    /// The frame's type is not ARK's (0).
    WrongType(u8),
    /// A field of the command is out of range (encoder) or reserved bits are set (decoder).
    Malformed,
    /// A control operation this robot does not know.
    UnknownOperation(u8),
    /// Id 1023 (empty) or above cannot be addressed in a slot, 65535 in no frame.
    BadId(u16),
    /// All 3 slots are taken.
    Full,
    /// The position's cell is outside this robot's arena.
    OutsideArena,
}

impl core::fmt::Display for ArkError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            ArkError::WrongType(t) => write!(f, "message type {t} is not ARK (0)"),
            ArkError::Malformed => {
                write!(f, "ARK slot has an out-of-range field or reserved bits set")
            }
            ArkError::UnknownOperation(op) => write!(f, "ARK control operation {op} is unknown"),
            ArkError::BadId(id) => write!(
                f,
                "robot id {id} is not addressable (0..=1022 in a slot, 0..=65534 in a wide frame)"
            ),
            ArkError::Full => write!(f, "ARK message already holds 3 slots"),
            ArkError::OutsideArena => write!(f, "position cell lies outside the arena"),
        }
    }
}

impl core::error::Error for ArkError {}

impl ArkCommand {
    /// The (kind, data) pair of this command; `Malformed` if a field is out of range.
    pub const fn to_kind_data(self) -> Result<(u8, u16), ArkError> {
        match self {
            ArkCommand::Position(p) => {
                if p.x_cell >= GRID_CELLS as u8
                    || p.y_cell >= GRID_CELLS as u8
                    || p.sector >= SECTORS
                {
                    Err(ArkError::Malformed)
                } else {
                    Ok((p.sector, ((p.x_cell as u16) << 5) | p.y_cell as u16))
                }
            }
            // Travels in a frame of its own (type 1), never in a slot.
            ArkCommand::Individual(_) => Err(ArkError::Malformed),
            ArkCommand::SetCommitment(c) => Ok((KIND_CONTROL, (OP_SET_COMMITMENT << 8) | c as u16)),
            ArkCommand::SetThreshold(p) => {
                if p > 100 {
                    Err(ArkError::Malformed)
                } else {
                    Ok((KIND_CONTROL, (OP_SET_THRESHOLD << 8) | p as u16))
                }
            }
        }
    }

    /// The command in a (kind, data) pair.
    pub const fn from_kind_data(kind: u8, data: u16) -> Result<ArkCommand, ArkError> {
        if kind > KIND_CONTROL || data > 0x3FF {
            return Err(ArkError::Malformed);
        }
        if kind < KIND_CONTROL {
            return Ok(ArkCommand::Position(PositionFix {
                x_cell: (data >> 5) as u8,
                y_cell: (data & 0x1F) as u8,
                sector: kind,
            }));
        }
        let op = data >> 8;
        let arg = data & 0xFF;
        if op == OP_SET_COMMITMENT {
            if arg > 1 {
                return Err(ArkError::Malformed);
            }
            Ok(ArkCommand::SetCommitment(arg == 1))
        } else if op == OP_SET_THRESHOLD {
            if arg > 100 {
                return Err(ArkError::Malformed);
            }
            Ok(ArkCommand::SetThreshold(arg as u8))
        } else {
            Err(ArkError::UnknownOperation(op as u8))
        }
    }
}

/// Host-side builder of one ARK message: up to 3 (robot id, command) slots.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ArkMessage {
    slots: [Slot; SLOTS],
    len: u8,
}

impl Default for ArkMessage {
    fn default() -> Self {
        ArkMessage::new()
    }
}

impl ArkMessage {
    /// A message of 3 empty slots.
    pub const fn new() -> ArkMessage {
        ArkMessage {
            slots: [Slot::EMPTY; SLOTS],
            len: 0,
        }
    }

    /// Adds a command for robot `id`.
    pub fn push(&mut self, id: u16, command: ArkCommand) -> Result<(), ArkError> {
        if id >= EMPTY_ID {
            return Err(ArkError::BadId(id));
        }
        let (kind, data) = command.to_kind_data()?;
        let slot = self
            .slots
            .get_mut(self.len as usize)
            .ok_or(ArkError::Full)?;
        *slot = Slot { id, kind, data };
        self.len += 1;
        Ok(())
    }

    /// Slots filled so far.
    pub const fn len(&self) -> u8 {
        self.len
    }

    /// Whether no slot is filled.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The frame to send (type 0, CRC computed).
    pub const fn frame(&self) -> Frame {
        let mut data = [0u8; DATA_LEN];
        let mut i = 0;
        while i < SLOTS {
            let b = self.slots[i].encode();
            data[3 * i] = b[0];
            data[3 * i + 1] = b[1];
            data[3 * i + 2] = b[2];
            i += 1;
        }
        Frame::new(data, message_type::ARK)
    }
}

/// Host side: the wide-form frame (type 0) of one command for robot `id`, any id but 65535
/// (see the module's wire format); for robots the three-in-one slots cannot address.
pub const fn wide_frame(id: u16, command: ArkCommand) -> Result<Frame, ArkError> {
    if id == NO_ROBOT {
        return Err(ArkError::BadId(id));
    }
    let (kind, data) = match command.to_kind_data() {
        Ok(kd) => kd,
        Err(e) => return Err(e),
    };
    let bytes = [
        WIDE_MARK[0],
        WIDE_MARK[1],
        WIDE_MARK[2],
        id as u8,
        (id >> 8) as u8,
        kind,
        data as u8,
        (data >> 8) as u8,
        0,
    ];
    Ok(Frame::new(bytes, message_type::ARK))
}

/// Robot side: the command in the first slot addressed to `uid`, `Ok(None)` when no slot is;
/// or, for a wide-form frame, its command if it addresses `uid`.
///
/// Only that slot is looked at: a malformed slot for another robot changes nothing here.
pub fn read_for(frame: &Frame, uid: u16) -> Result<Option<ArkCommand>, ArkError> {
    read(frame, uid, true)
}

/// [`read_for`], with `wide` false for a robot that reads only three-in-one slots (a build for
/// swarms of up to 1,022 robots, [`crate::Variants::WIDE_ARK`]): a wide-form frame addresses
/// none of them, so it is `Ok(None)` there.
pub fn read(frame: &Frame, uid: u16, wide: bool) -> Result<Option<ArkCommand>, ArkError> {
    if frame.msg_type() != message_type::ARK {
        return Err(ArkError::WrongType(frame.msg_type()));
    }
    let b = frame.bytes();
    // One (kind, data) pair from either form, decoded in one place.
    let (kind, data) = if b[0] == WIDE_MARK[0] && b[1] == WIDE_MARK[1] && b[2] == WIDE_MARK[2] {
        if !wide {
            return Ok(None);
        }
        let id = b[3] as u16 | (b[4] as u16) << 8;
        if id == NO_ROBOT || b[8] != 0 {
            return Err(ArkError::Malformed);
        }
        if id != uid {
            return Ok(None);
        }
        (b[5], b[6] as u16 | (b[7] as u16) << 8)
    } else {
        let mut i = 0;
        loop {
            if i == SLOTS {
                return Ok(None);
            }
            let slot = Slot::decode([b[3 * i], b[3 * i + 1], b[3 * i + 2]]);
            if slot.id == uid && slot.id != EMPTY_ID {
                break (slot.kind, slot.data);
            }
            i += 1;
        }
    };
    ArkCommand::from_kind_data(kind, data).map(Some)
}

impl StateDigest for PositionGrid {
    fn digest(&self, d: &mut Digest) {
        let PositionGrid {
            arena,
            cell_x_mm,
            cell_y_mm,
        } = self;
        d.put(arena).put(cell_x_mm).put(cell_y_mm);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_narrow_build_ignores_wide_frames_and_reads_narrow_ones_alike() {
        let cmd = ArkCommand::SetThreshold(70);
        let wide = wide_frame(2000, cmd).unwrap();
        assert_eq!(read(&wide, 2000, true), Ok(Some(cmd)));
        assert_eq!(read(&wide, 2000, false), Ok(None));
        let mut m = ArkMessage::new();
        m.push(5, cmd).unwrap();
        for uid in [5, 6] {
            assert_eq!(read(&m.frame(), uid, false), read(&m.frame(), uid, true));
        }
        // An individual fix with a cell above 255 exists only in the wide form.
        let far = IndividualFix {
            id: 9,
            x_cell: 300,
            y_cell: 4,
            sector: 2,
        };
        let frame = far.frame().unwrap();
        assert_eq!(IndividualFix::read(&frame, 9, true), Ok(Some(far)));
        assert_eq!(
            IndividualFix::read(&frame, 9, false),
            Err(ArkError::Malformed)
        );
        let near = IndividualFix { x_cell: 30, ..far };
        let frame = near.frame().unwrap();
        assert_eq!(IndividualFix::read(&frame, 9, false), Ok(Some(near)));
        let arena = Arena {
            width_mm: 600,
            height_mm: 600,
        };
        for x_cell in [0u16, 1, 29, 30, 31, 255] {
            let f = IndividualFix { x_cell, ..near };
            assert_eq!(f.pose_narrow(arena), f.pose(arena), "cell {x_cell}");
        }
    }

    #[test]
    fn slot_layout_is_arks() {
        let s = Slot {
            id: 0b10_1100_1101,
            kind: 0b1011,
            data: 0b11_0101_0110,
        };
        assert_eq!(s.encode(), [0b1011_0011, 0b0110_1111, 0b0101_0110]);
        assert_eq!(Slot::decode(s.encode()), s);
        assert_eq!(Slot::EMPTY.encode()[0], 0xFF);
    }

    #[test]
    fn grid_per_arena() {
        let g = |w| {
            PositionGrid::new(Arena {
                width_mm: w,
                height_mm: w,
            })
        };
        assert_eq!(g(500).cell_x_mm(), 20);
        assert_eq!(g(640).cell_x_mm(), 20);
        assert_eq!(g(1000).cell_x_mm(), 32);
        assert_eq!(g(2000).cell_x_mm(), 63);
        assert_eq!(g(500).min_arrival_mm(), 10);
        assert_eq!(g(2000).min_arrival_mm(), 32);
    }

    proptest! {
        #[test]
        fn fixes_round_trip_within_half_a_cell(
            w in 200u16..=4000, h in 200u16..=4000, fx in 0.0f64..=1.0, fy in 0.0f64..=1.0,
            heading: u16, id in 0u16..1023, slot in 0usize..3,
        ) {
            let grid = PositionGrid::new(Arena { width_mm: w, height_mm: h });
            let x = (fx * w as f64) as u16;
            let y = (fy * h as f64) as u16;
            let fix = PositionFix::quantise(&grid, x, y, heading);
            let mut m = ArkMessage::new();
            for other in 0..slot {
                m.push((id + 1 + other as u16) % 1023, ArkCommand::SetCommitment(true)).unwrap();
            }
            m.push(id, ArkCommand::Position(fix)).unwrap();
            let frame = Frame::parse(m.frame().bytes()).unwrap();
            let got = read_for(&frame, id).unwrap().unwrap();
            prop_assert_eq!(got, ArkCommand::Position(fix));
            let pose = grid.pose(fix).unwrap();
            prop_assert!((pose.x_mm as i32 - x as i32).unsigned_abs() <= grid.cell_x_mm() as u32 / 2 + 1);
            prop_assert!((pose.y_mm as i32 - y as i32).unsigned_abs() <= grid.cell_y_mm() as u32 / 2 + 1);
            // Heading within half a sector (12 degrees = 2184.5 binary units).
            let back = crate::waypoint::sector_binary_angle(pose.sector);
            let err = back.wrapping_sub(heading) as i16;
            prop_assert!(err.unsigned_abs() <= 2185);
        }

        #[test]
        fn any_slot_decodes_without_panic(b0: u8, b1: u8, b2: u8, uid in 0u16..1023) {
            let s = Slot::decode([b0, b1, b2]);
            prop_assert_eq!(s.encode(), [b0, b1, b2]);
            let mut data = [0xFFu8; 9];
            data[0] = b0; data[1] = b1; data[2] = b2;
            let _ = read_for(&Frame::new(data, 0), uid);
        }
    }

    #[test]
    fn commitment_round_trip_and_reserved() {
        for c in [false, true] {
            let mut m = ArkMessage::new();
            m.push(5, ArkCommand::SetCommitment(c)).unwrap();
            assert_eq!(
                read_for(&m.frame(), 5),
                Ok(Some(ArkCommand::SetCommitment(c)))
            );
            assert_eq!(read_for(&m.frame(), 6), Ok(None));
        }
        assert_eq!(
            ArkCommand::from_kind_data(15, 0x200),
            Err(ArkError::UnknownOperation(2))
        );
        assert_eq!(
            ArkCommand::from_kind_data(15, 0x300),
            Err(ArkError::UnknownOperation(3))
        );
        assert_eq!(
            ArkCommand::from_kind_data(15, 0x002),
            Err(ArkError::Malformed)
        );
        for p in 0..=100u8 {
            let mut m = ArkMessage::new();
            m.push(7, ArkCommand::SetThreshold(p)).unwrap();
            assert_eq!(
                read_for(&m.frame(), 7),
                Ok(Some(ArkCommand::SetThreshold(p)))
            );
        }
        assert_eq!(
            ArkCommand::from_kind_data(15, 0x165),
            Err(ArkError::Malformed)
        ); // 101 %
        assert_eq!(
            ArkMessage::new().push(7, ArkCommand::SetThreshold(101)),
            Err(ArkError::Malformed)
        );
    }

    #[test]
    fn encoder_refuses_bad_input() {
        let mut m = ArkMessage::new();
        assert_eq!(
            m.push(1023, ArkCommand::SetCommitment(true)),
            Err(ArkError::BadId(1023))
        );
        let bad = PositionFix {
            x_cell: 32,
            y_cell: 0,
            sector: 0,
        };
        assert_eq!(
            m.push(1, ArkCommand::Position(bad)),
            Err(ArkError::Malformed)
        );
        let bad = PositionFix {
            x_cell: 0,
            y_cell: 0,
            sector: 15,
        };
        assert_eq!(
            m.push(1, ArkCommand::Position(bad)),
            Err(ArkError::Malformed)
        );
        for i in 0..3 {
            m.push(i, ArkCommand::SetCommitment(false)).unwrap();
        }
        assert_eq!(
            m.push(9, ArkCommand::SetCommitment(false)),
            Err(ArkError::Full)
        );
    }

    proptest! {
        #[test]
        fn individual_fixes_floor_to_2cm_and_24_degrees(
            x in 0u16..=1100, y in 0u16..=1100, heading: u16, id in 0u16..1023, other in 0u16..1023,
        ) {
            let fix = IndividualFix::quantise(id, x, y, heading);
            let frame = Frame::parse(fix.frame().unwrap().bytes()).unwrap();
            prop_assert_eq!(IndividualFix::read_for(&frame, id), Ok(Some(fix)));
            if other != id {
                prop_assert_eq!(IndividualFix::read_for(&frame, other), Ok(None));
            }
            let pose = fix.pose(Arena { width_mm: 1100, height_mm: 1100 }).unwrap();
            prop_assert!(pose.x_mm <= x && x - pose.x_mm < 20);
            prop_assert!(pose.y_mm <= y && y - pose.y_mm < 20);
            // The sector's lower edge is at most 24 degrees (4369.07 binary units) below.
            let edge = (pose.sector as u32 * 65536 / 15) as u16;
            prop_assert!(heading.wrapping_sub(edge) < 4370);
        }

        #[test]
        fn any_individual_frame_decodes_without_panic(data: [u8; 9], uid in 0u16..1023) {
            let _ = IndividualFix::read_for(&Frame::new(data, INDIVIDUAL_FIX_TYPE), uid);
        }
    }

    proptest! {
        /// Wide ids: fixes in arenas up to 81.9 m and commands in the wide form round-trip,
        /// for any id but 65535, and address no other robot.
        #[test]
        fn wide_ids_and_cells_round_trip(
            x: u16, y: u16, heading: u16, id in 0u16..u16::MAX, other in 0u16..u16::MAX,
            commit: bool, tau in 0u8..=100,
        ) {
            let fix = IndividualFix::quantise(id, x, y, heading);
            let frame = Frame::parse(fix.frame().unwrap().bytes()).unwrap();
            prop_assert_eq!(IndividualFix::read_for(&frame, id), Ok(Some(fix)));
            let pose = fix.pose(Arena { width_mm: u16::MAX, height_mm: u16::MAX }).unwrap();
            prop_assert!(pose.x_mm <= x && x - pose.x_mm < 20);
            prop_assert!(pose.y_mm <= y && y - pose.y_mm < 20);
            for command in [ArkCommand::SetCommitment(commit), ArkCommand::SetThreshold(tau)] {
                let frame = Frame::parse(wide_frame(id, command).unwrap().bytes()).unwrap();
                prop_assert_eq!(read_for(&frame, id), Ok(Some(command)));
                if other != id {
                    prop_assert_eq!(read_for(&frame, other), Ok(None));
                    prop_assert_eq!(IndividualFix::read_for(
                        &Frame::parse(fix.frame().unwrap().bytes()).unwrap(), other), Ok(None));
                }
            }
        }

        #[test]
        fn any_ark_frame_decodes_without_panic(data: [u8; 9], uid: u16) {
            let _ = read_for(&Frame::new(data, message_type::ARK), uid);
        }
    }

    /// Below 1023 robots and 5.12 m the frames are byte for byte the narrow ones of before:
    /// slots for commands, and an individual fix's byte 5 zero.
    #[test]
    fn small_swarms_keep_the_narrow_encoding() {
        let fix = IndividualFix::quantise(1022, 5110, 4000, 1234);
        assert_eq!(fix.frame().unwrap().bytes()[5], 0);
        let mut m = ArkMessage::new();
        m.push(1022, ArkCommand::SetThreshold(70)).unwrap();
        let b = m.frame();
        assert_eq!(&b.bytes()[..3], &[0xFF, 0xBD, 0x46]);
        assert_eq!(read_for(&b, 1022), Ok(Some(ArkCommand::SetThreshold(70))));
        // The wide form's marker is never an encoded empty slot.
        assert_ne!(Slot::EMPTY.encode(), WIDE_MARK);
        // A reserved byte set or id 65535 is malformed in both wide forms.
        let frame = wide_frame(2000, ArkCommand::SetCommitment(true)).unwrap();
        let mut wide = [0u8; DATA_LEN];
        wide.copy_from_slice(&frame.bytes()[..DATA_LEN]);
        assert_eq!(
            read_for(&Frame::new(wide, message_type::ARK), 2000),
            Ok(Some(ArkCommand::SetCommitment(true)))
        );
        wide[8] = 1;
        assert_eq!(
            read_for(&Frame::new(wide, message_type::ARK), 2000),
            Err(ArkError::Malformed)
        );
        assert_eq!(
            wide_frame(u16::MAX, ArkCommand::SetCommitment(true)),
            Err(ArkError::BadId(u16::MAX))
        );
    }

    #[test]
    fn individual_fix_refuses_bad_fields() {
        let f = IndividualFix {
            id: 3,
            x_cell: 1,
            y_cell: 2,
            sector: 15,
        };
        assert_eq!(f.frame(), Err(ArkError::Malformed));
        assert_eq!(
            IndividualFix { id: u16::MAX, ..f }.frame(),
            Err(ArkError::BadId(u16::MAX))
        );
        assert_eq!(
            IndividualFix {
                x_cell: 4096,
                sector: 0,
                ..f
            }
            .frame(),
            Err(ArkError::Malformed)
        );
        let mut data = [3, 0, 1, 2, 4, 0, 0, 0, 0];
        assert!(IndividualFix::read_for(&Frame::new(data, 1), 3)
            .unwrap()
            .is_some());
        data[7] = 1;
        assert_eq!(
            IndividualFix::read_for(&Frame::new(data, 1), 3),
            Err(ArkError::Malformed)
        );
        assert_eq!(
            IndividualFix::read_for(&Frame::new(data, 0), 3),
            Err(ArkError::WrongType(0))
        );
        // 28 cells = 560 mm: outside a 550 mm arena.
        let f = IndividualFix {
            id: 3,
            x_cell: 28,
            y_cell: 0,
            sector: 0,
        };
        assert_eq!(
            f.pose(Arena {
                width_mm: 550,
                height_mm: 550
            }),
            None
        );
    }

    #[test]
    fn cells_outside_a_small_arena_are_rejected() {
        let grid = PositionGrid::new(Arena::SMALL); // 20 mm cells: 25 cover 500 mm
        assert!(grid
            .pose(PositionFix {
                x_cell: 24,
                y_cell: 0,
                sector: 0
            })
            .is_some());
        assert_eq!(
            grid.pose(PositionFix {
                x_cell: 25,
                y_cell: 0,
                sector: 0
            }),
            None
        );
        assert_eq!(
            grid.pose(PositionFix {
                x_cell: 0,
                y_cell: 31,
                sector: 3
            }),
            None
        );
    }
}
