//! The replay page: one HTML file, the template [`TEMPLATE`] with the run's metadata (JSON) and
//! its recording (binary planes, deflated, base64) filled in.
//!
//! # Payload
//! Little-endian planes, each starting at a multiple of 4 bytes, listed by name with
//! `[offset, bytes]` in the metadata's `planes`: positions and headings as deltas from the
//! previous step of the same robot (robot-major, so deflate sees long runs of small values),
//! everything else as recorded (see [`Recording`]). The metadata carries the payload's length
//! and FNV-1a hash, so the page detects a damaged or truncated block and says so.

use serde_json::json;

use super::record::Recording;
use crate::experiment::{Experiment, Scenario};
use crate::world::ROBOT_RADIUS;

/// The page: CSS, JS and two placeholders, `__META__` and `__DATA__`.
pub const TEMPLATE: &str = include_str!("page.html");

/// FNV-1a, 32 bits: the page recomputes it over the inflated payload.
pub fn fnv1a(bytes: &[u8]) -> u32 {
    bytes.iter().fold(0x811c_9dc5u32, |h, &b| {
        (h ^ b as u32).wrapping_mul(0x0100_0193)
    })
}

/// Standard base64 with padding.
pub fn base64(bytes: &[u8]) -> String {
    const ABC: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let w = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            out.push(if i <= c.len() {
                ABC[(w >> shift) as usize & 63] as char
            } else {
                '='
            });
        }
    }
    out
}

/// Planes of the payload, in order.
struct Payload {
    bytes: Vec<u8>,
    planes: serde_json::Map<String, serde_json::Value>,
}

impl Payload {
    fn plane(&mut self, name: &str, data: impl IntoIterator<Item = u8>) {
        let start = self.bytes.len();
        self.bytes.extend(data);
        self.planes
            .insert(name.into(), json!([start, self.bytes.len() - start]));
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
    }
}

/// Per robot, each value minus the previous step's (wrapping), the first one as is.
fn deltas_u16(values: &[u16], steps: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(values.len() * 2);
    for robot in values.chunks(steps) {
        let mut prev = 0u16;
        for &v in robot {
            out.extend(v.wrapping_sub(prev).to_le_bytes());
            prev = v;
        }
    }
    out
}

/// [`deltas_u16`] for bytes.
fn deltas_u8(values: &[u8], steps: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(values.len());
    for robot in values.chunks(steps) {
        let mut prev = 0u8;
        for &v in robot {
            out.push(v.wrapping_sub(prev));
            prev = v;
        }
    }
    out
}

fn le16(values: &[u16]) -> impl Iterator<Item = u8> + '_ {
    values.iter().flat_map(|v| v.to_le_bytes())
}

/// The uncompressed payload and its plane table.
fn payload(r: &Recording) -> Payload {
    let mut p = Payload {
        bytes: Vec::new(),
        planes: serde_json::Map::new(),
    };
    p.plane("x", deltas_u16(&r.x_mm, r.steps));
    p.plane("y", deltas_u16(&r.y_mm, r.steps));
    p.plane("heading", deltas_u8(&r.heading, r.steps));
    p.plane("led", r.led.iter().copied());
    p.plane("rx_per_step", le16(&r.rx_per_step));
    p.plane("rx_from", le16(&r.rx_from));
    p.plane("rx_to", le16(&r.rx_to));
    p.plane("rx_distance", r.rx_distance_mm.iter().copied());
    p.plane("buffer_len", r.buffer_len.iter().copied());
    p.plane("buffer_masked", r.buffer_masked.iter().copied());
    let senders: Vec<u16> = r.buffer_senders.concat();
    p.plane("buffer_senders", le16(&senders));
    p.plane("quorum_count", le16(&r.quorum_count));
    p.plane(
        "diversity_sum",
        r.diversity_sum.iter().flat_map(|v| v.to_le_bytes()),
    );
    p
}

/// The page for run `run` of `sc`, as recorded in `r`.
pub fn html(exp: &Experiment, sc: &Scenario, run: u32, r: &Recording) -> String {
    let p = payload(r);
    let deflated = miniz_oxide::deflate::compress_to_vec(&p.bytes, 9);
    let c = &sc.shape.configs[r.config];
    let label = match c.protocol {
        crate::metrics::ProtocolName::An => "AN".to_string(),
        crate::metrics::ProtocolName::AnT => format!("AN_t (T_m = {} s)", c.t_m_s),
        crate::metrics::ProtocolName::AnTk => format!("AN_t^k (T_m = {} s, k = {})", c.t_m_s, c.k),
    };
    let meta = json!({
        "format": 1,
        "scenario": sc.shape.scenario,
        "run": run,
        "seed": exp.file.seed,
        "robots": r.n,
        "width_mm": (sc.width_m * 1000.0).round(),
        "height_mm": (sc.height_m * 1000.0).round(),
        "radius_mm": ROBOT_RADIUS * 1000.0,
        "range_mm": exp.channel.range * 1000.0,
        "steps": r.steps,
        "steps_per_second": r.steps_per_second,
        "seconds": r.seconds,
        "config": label,
        "g_percent": sc.shape.g_percents[r.g_index],
        "tau_percent": r.tau_percent,
        "buffer_max": sc.buffer_max,
        "min_messages": exp.rule.min_messages,
        "receptions": r.rx_from.len(),
        "committed": r.committed,
        "planes": p.planes,
        "payload_bytes": p.bytes.len(),
        "payload_fnv1a": fnv1a(&p.bytes),
        "host_sim": env!("CARGO_PKG_VERSION"),
    });
    // JSON inside <script>: "</" must not appear; serde_json leaves '/' alone, so escape '<'.
    let meta = meta.to_string().replace('<', "\\u003c");
    // The data first: base64 cannot contain the other placeholder, the metadata could.
    TEMPLATE
        .replacen("__DATA__", &base64(&deflated), 1)
        .replacen("__META__", &meta, 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        let cases = [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ];
        for (plain, coded) in cases {
            assert_eq!(base64(plain.as_bytes()), coded);
        }
    }

    #[test]
    fn fnv1a_known_values() {
        assert_eq!(fnv1a(b""), 0x811c9dc5);
        assert_eq!(fnv1a(b"a"), 0xe40c292c);
    }

    #[test]
    fn deltas_restart_per_robot_and_wrap() {
        assert_eq!(
            deltas_u16(&[5, 7, 3, 10, 10, 9], 3),
            vec![5, 0, 2, 0, 0xfc, 0xff, 10, 0, 0, 0, 0xff, 0xff]
        );
        assert_eq!(deltas_u8(&[250, 2, 1], 3), vec![250, 8, 255]);
    }
}
