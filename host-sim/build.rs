//! The model's source fingerprint: FNV-1a-64 over the sources that can change a run's result
//! (qs-core's and host-sim's `src/`, minus host-sim's figures and replay page, which never feed a
//! run file, plus the workspace's `Cargo.lock`). Every run file records it, so `--resume` and the
//! merge never mix runs of two builds. Any edit of those files counts as a model change, comments
//! included: a stale run is simulated again, never kept by mistake.

use std::path::{Path, PathBuf};

fn sources(dir: &Path, skip: &[&str], out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            if !skip.contains(&name.as_str()) {
                sources(&p, skip, out);
            }
        } else if name.ends_with(".rs") {
            out.push(p);
        }
    }
}

fn main() {
    let here = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into()));
    let root = here
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| here.clone());
    let mut files = Vec::new();
    sources(&here.join("src"), &["figures", "replay"], &mut files);
    sources(&root.join("qs-core/src"), &[], &mut files);
    files.push(root.join("Cargo.lock"));
    files.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01B3);
        }
    };
    for f in &files {
        // Paths relative to the workspace, so the hash is the same in every checkout.
        let rel = f.strip_prefix(&root).unwrap_or(f);
        eat(rel.to_string_lossy().as_bytes());
        eat(&[0]);
        eat(&std::fs::read(f).unwrap_or_default());
        eat(&[0]);
    }
    println!("cargo:rustc-env=QS_MODEL_SOURCE_HASH={h:016x}");
    println!("cargo:rerun-if-changed=src");
    println!("cargo:rerun-if-changed=../qs-core/src");
    println!("cargo:rerun-if-changed=../Cargo.lock");
}
