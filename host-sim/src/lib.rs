//! # host-sim
//!
//! The Kilobot, its IR channel and ARK modelled in software, running qs-core's behaviour and
//! protocols, and the paper's experiment grid run on it: one trajectory per (scenario, run)
//! feeds every protocol configuration and every (G, tau).

pub mod ark;
pub mod bank;
pub mod bench;
pub mod channel;
pub mod dynamics;
pub mod experiment;
pub mod figures;
pub mod grid;
pub mod kilolib;
pub mod merge;
pub mod metrics;
pub mod replay;
pub mod runfile;
pub mod scale;
pub mod seeds;
pub mod shard;
pub mod sim;
mod spare;
pub mod sweep;
#[cfg(test)]
mod test_draws;
pub mod trace;
mod varint;
pub mod world;
