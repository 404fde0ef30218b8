//! The Kilobot's memory budget and the check that names what broke.

use std::fmt;

use serde::Serialize;

/// Limits a firmware image must respect.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Budget {
    /// Static RAM plus peak stack, in bytes: the Kilobot's user RAM is taken as 1 KiB.
    pub ram_bytes: u64,
    /// Application flash, in bytes: the image must end at or below this byte address.
    pub flash_bytes: u64,
}

impl Budget {
    /// 1 KiB of user RAM.
    pub const KILOBOT_RAM: u64 = 1024;
    /// 0x6000 (24,576) bytes of application flash, although the bootloader only starts at
    /// 0x7000: kilolib's BOOT calls word address 0x7000, which the 14-bit program counter
    /// wraps to byte 0x6000, and from there runs through erased flash (0xFFFF executes as a
    /// skip) into the bootloader. An image of ours reaching past 0x6000 would leave code
    /// there, so a kilolib program uploaded after it could no longer be re-flashed.
    /// (KiloGUI's own cap, 220 pages of 128 B = 28,160 B, is looser.) `scripts/build-firmware.sh`
    /// uses the same limit, and a test holds the two equal.
    pub const KILOBOT_FLASH: u64 = 0x6000;

    /// Every limit the figures exceed; empty when the budget holds.
    pub fn check(&self, usage: &Usage) -> Vec<Breach> {
        let mut breaches = Vec::new();
        if usage.flash > self.flash_bytes {
            breaches.push(Breach::Flash {
                used: usage.flash,
                budget: self.flash_bytes,
            });
        }
        let ram = usage.ram();
        if ram > self.ram_bytes {
            breaches.push(Breach::Ram {
                static_ram: usage.static_ram,
                peak_stack: usage.peak_stack,
                used: ram,
                budget: self.ram_bytes,
            });
        }
        breaches
    }
}

impl Default for Budget {
    fn default() -> Budget {
        Budget {
            ram_bytes: Budget::KILOBOT_RAM,
            flash_bytes: Budget::KILOBOT_FLASH,
        }
    }
}

/// The measured figures a budget is checked against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Usage {
    pub flash: u64,
    pub static_ram: u64,
    /// `None` when the stack was not measured: the RAM check then covers static RAM only.
    pub peak_stack: Option<u64>,
}

impl Usage {
    /// Static RAM plus the peak stack (or static RAM alone when the stack was not measured).
    pub fn ram(&self) -> u64 {
        self.static_ram + self.peak_stack.unwrap_or(0)
    }
}

/// One limit that does not hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(tag = "limit", rename_all = "snake_case")]
pub enum Breach {
    Flash {
        used: u64,
        budget: u64,
    },
    Ram {
        static_ram: u64,
        peak_stack: Option<u64>,
        used: u64,
        budget: u64,
    },
}

impl fmt::Display for Breach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Breach::Flash { used, budget } => {
                write!(f, "flash: {used} bytes used, budget {budget} ({} over)", used - budget)
            }
            Breach::Ram { static_ram, peak_stack: Some(stack), used, budget } => write!(
                f,
                "RAM: static {static_ram} + peak stack {stack} = {used} bytes, budget {budget} ({} over)",
                used - budget
            ),
            Breach::Ram { static_ram, peak_stack: None, budget, .. } => write!(
                f,
                "RAM: static {static_ram} bytes alone exceed the budget {budget} ({} over)",
                static_ram - budget
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_each_limit_that_breaks() {
        let budget = Budget::default();
        let fits = Usage {
            flash: 0x6000,
            static_ram: 600,
            peak_stack: Some(424),
        };
        assert!(budget.check(&fits).is_empty());

        let one_byte_over = Usage {
            peak_stack: Some(425),
            ..fits
        };
        let breaches = budget.check(&one_byte_over);
        assert_eq!(breaches.len(), 1);
        assert_eq!(
            breaches[0].to_string(),
            "RAM: static 600 + peak stack 425 = 1025 bytes, budget 1024 (1 over)"
        );

        let both = Usage {
            flash: 0x6001,
            static_ram: 1100,
            peak_stack: None,
        };
        let breaches = budget.check(&both);
        assert_eq!(breaches.len(), 2);
        assert!(matches!(
            breaches[0],
            Breach::Flash {
                used: 0x6001,
                budget: 0x6000
            }
        ));
        assert!(breaches[1].to_string().contains("static 1100 bytes alone"));
    }
}
