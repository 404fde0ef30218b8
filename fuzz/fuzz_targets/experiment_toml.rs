//! host-sim's experiment file: any text through the TOML parser and every field check.
#![no_main]

use host_sim::experiment::ExperimentFile;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(file) = ExperimentFile::from_toml(text) {
        let _ = file.resolve();
    }
});
