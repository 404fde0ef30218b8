//! Overhead-controller system messages (types 0x80..), as kilolib's `process_message` reads them.

/// kilolib's message types.
pub mod types {
    pub const BOOT: u8 = 0x80;
    // 0x81 BOOTPGM_PAGE and 0x82 BOOTPGM_SIZE are the bootloader's: ignored here.
    pub const RESET: u8 = 0x83;
    pub const SLEEP: u8 = 0x84;
    pub const WAKEUP: u8 = 0x85;
    pub const CHARGE: u8 = 0x86;
    pub const VOLTAGE: u8 = 0x87;
    pub const RUN: u8 = 0x88;
    pub const READUID: u8 = 0x89;
    pub const CALIB: u8 = 0x8A;
}

/// A CALIB message's command (kilolib `calibmsg_t`: mode, uid LE, four duties).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Calib {
    /// Store uid and duties in EEPROM (only while in calibration).
    Save,
    Uid(u16),
    TurnLeft(u8),
    TurnRight(u8),
    Straight {
        left: u8,
        right: u8,
    },
}

/// A system message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum System {
    Boot,
    Reset,
    Sleep,
    Wakeup,
    Charge,
    Voltage,
    Run,
    /// Show bit `n` of the uid (left motor when set).
    ReadUid(u8),
    Calib(Calib),
    /// Bootloader page traffic and unknown system types: nothing to do in the application.
    Ignored,
}

impl System {
    /// `msg_type` >= 0x80 with its 9 data bytes.
    pub fn parse(msg_type: u8, data: &[u8; 9]) -> System {
        match msg_type {
            types::BOOT => System::Boot,
            types::RESET => System::Reset,
            types::SLEEP => System::Sleep,
            types::WAKEUP => System::Wakeup,
            types::CHARGE => System::Charge,
            types::VOLTAGE => System::Voltage,
            types::RUN => System::Run,
            types::READUID => System::ReadUid(data[0]),
            types::CALIB => match data[0] {
                0 => System::Calib(Calib::Save),
                1 => System::Calib(Calib::Uid(u16::from(data[1]) | (u16::from(data[2]) << 8))),
                2 => System::Calib(Calib::TurnLeft(data[3])),
                3 => System::Calib(Calib::TurnRight(data[4])),
                4 => System::Calib(Calib::Straight {
                    left: data[5],
                    right: data[6],
                }),
                _ => System::Ignored,
            },
            _ => System::Ignored,
        }
    }

    /// kilolib stops the motors for every system message except READUID, RUN and CALIB.
    pub fn stops_motors(self) -> bool {
        !matches!(self, System::ReadUid(_) | System::Run | System::Calib(_))
    }
}
