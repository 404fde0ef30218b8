//! A sub-step's contact detection, four robot-robot contacts to an AVX2 register where the
//! processor has it: the operations of [`Contact::detect`] in the same order, so every contact
//! gets its bits (a test checks it field by field). In the hd100 bank about 60 % of the
//! candidates touch, in no order a branch predictor can follow, and a touching contact waits on a
//! square root and four divisions; the lanes take both sides of the branch and overlap four
//! chains. A group of four with a wall contact in it goes through [`Contact::detect`].

use super::{Body, Caps, Contact, Walls};
#[cfg(target_arch = "x86_64")]
use super::{ContactPoint, ROBOT_FRICTION, WALL};

/// Detects every contact at the current positions, as [`Contact::detect`] does one by one, and
/// calls `each(contact, was_touching, touches)` for each, in order.
#[allow(clippy::too_many_arguments)]
pub(super) fn detect_all(
    contacts: &mut [Contact],
    x: &[f64],
    y: &[f64],
    cs: &[[f64; 2]],
    body: Body,
    walls: Walls,
    caps: Caps,
    mut each: impl FnMut(&Contact, bool, bool),
) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, the only feature the function enables.
        unsafe { detect_all_avx2(contacts, x, y, cs, body, walls, caps, &mut each) };
        return;
    }
    one_by_one(contacts, x, y, cs, body, walls, caps, &mut each);
}

/// [`Contact::detect`] of each contact in turn, and `each` after it.
#[inline]
#[allow(clippy::too_many_arguments)]
fn one_by_one(
    contacts: &mut [Contact],
    x: &[f64],
    y: &[f64],
    cs: &[[f64; 2]],
    body: Body,
    walls: Walls,
    caps: Caps,
    each: &mut impl FnMut(&Contact, bool, bool),
) {
    for c in contacts.iter_mut() {
        let was = c.touching;
        let now = c.detect(x, y, cs, body, walls, caps);
        each(c, was, now);
    }
}

/// [`detect_all`] with groups of four robot-robot contacts in AVX2 lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn detect_all_avx2(
    contacts: &mut [Contact],
    x: &[f64],
    y: &[f64],
    cs: &[[f64; 2]],
    body: Body,
    walls: Walls,
    caps: Caps,
    each: &mut impl FnMut(&Contact, bool, bool),
) {
    let mut quads = contacts.chunks_exact_mut(4);
    for quad in &mut quads {
        let quad: &mut [Contact; 4] = quad.try_into().expect("chunks of four");
        if quad.iter().any(|c| c.j >= WALL) {
            one_by_one(quad, x, y, cs, body, walls, caps, each);
            continue;
        }
        let was = quad.map(|c| c.touching);
        let touches = detect4(quad, x, y, cs, body, caps);
        for (l, c) in quad.iter().enumerate() {
            each(c, was[l], touches & (1 << l) != 0);
        }
    }
    one_by_one(quads.into_remainder(), x, y, cs, body, walls, caps, each);
}

/// [`Contact::detect`] of four contacts between robots; returns which touch (bit l: lane l).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn detect4(
    quad: &mut [Contact; 4],
    x: &[f64],
    y: &[f64],
    cs: &[[f64; 2]],
    body: Body,
    caps: Caps,
) -> u32 {
    use core::arch::x86_64::*;
    let (i, j) = (quad.map(|c| c.i as usize), quad.map(|c| c.j as usize));
    let lanes = |v: &[f64], k: &[usize; 4]| _mm256_set_pd(v[k[3]], v[k[2]], v[k[1]], v[k[0]]);
    let cs_lanes = |part: usize, k: &[usize; 4]| {
        _mm256_set_pd(
            cs[k[3]][part],
            cs[k[2]][part],
            cs[k[1]][part],
            cs[k[0]][part],
        )
    };
    let c = |v: f64| _mm256_set1_pd(v);
    let (mul, add, sub) = (_mm256_mul_pd, _mm256_add_pd, _mm256_sub_pd);
    let neg = |v| _mm256_xor_pd(v, c(-0.0));
    let (xi, yi, xj, yj) = (lanes(x, &i), lanes(y, &i), lanes(x, &j), lanes(y, &j));
    let offset = c(body.offset);
    let ci = [
        add(xi, mul(offset, cs_lanes(0, &i))),
        add(yi, mul(offset, cs_lanes(1, &i))),
    ];
    let cj = [
        add(xj, mul(offset, cs_lanes(0, &j))),
        add(yj, mul(offset, cs_lanes(1, &j))),
    ];
    let d = [sub(cj[0], ci[0]), sub(cj[1], ci[1])];
    let d2 = add(mul(d[0], d[0]), mul(d[1], d[1]));
    let diameter = 2.0 * body.radius;
    // Touching unless d2 >= diameter^2 (a NaN touches, as the scalar test lets it).
    let touch = _mm256_cmp_pd::<_CMP_NGE_UQ>(d2, c(diameter * diameter));
    let touches = _mm256_movemask_pd(touch) as u32;
    if touches == 0 {
        // Sparse swarms: none of the four touches, nothing more to compute.
        for k in quad.iter_mut() {
            (k.jn, k.jt) = (0.0, 0.0);
            k.touching = false;
        }
        return 0;
    }
    let dist = _mm256_sqrt_pd(d2);
    let apart = _mm256_cmp_pd::<_CMP_GT_OQ>(dist, c(1e-12));
    let nrm = [
        _mm256_blendv_pd(c(1.0), _mm256_div_pd(d[0], dist), apart),
        _mm256_blendv_pd(c(0.0), _mm256_div_pd(d[1], dist), apart),
    ];
    let p = [add(ci[0], mul(c(0.5), d[0])), add(ci[1], mul(c(0.5), d[1]))];
    let r1 = [sub(p[0], xi), sub(p[1], yi)];
    let r2 = [sub(p[0], xj), sub(p[1], yj)];
    let t = [neg(nrm[1]), nrm[0]];
    let cross = |a: [__m256d; 2], b: [__m256d; 2]| sub(mul(a[0], b[1]), mul(a[1], b[0]));
    let square = |v| mul(v, v);
    let two_inv_m = c(2.0 * caps.inv_m);
    let inv_i = c(caps.inv_i);
    let kn = add(
        two_inv_m,
        mul(inv_i, add(square(cross(r1, nrm)), square(cross(r2, nrm)))),
    );
    let kt = add(
        two_inv_m,
        mul(inv_i, add(square(cross(r1, t)), square(cross(r2, t)))),
    );
    let n_mass = _mm256_div_pd(c(1.0), kn);
    let t_mass = _mm256_div_pd(c(1.0), kt);

    let out = |v: __m256d| {
        let mut a = [0.0f64; 4];
        // SAFETY: `a` holds the four f64 (32 bytes) stored, unaligned stores being allowed.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
        a
    };
    let (n0, n1) = (out(nrm[0]), out(nrm[1]));
    let (r1p0, r1p1, r2p0, r2p1) = (out(neg(r1[1])), out(r1[0]), out(neg(r2[1])), out(r2[0]));
    let (nm, tm) = (out(n_mass), out(t_mass));
    for (l, k) in quad.iter_mut().enumerate() {
        if touches & (1 << l) != 0 {
            k.at = ContactPoint {
                n: [n0[l], n1[l]],
                r1_perp: [r1p0[l], r1p1[l]],
                r2_perp: [r2p0[l], r2p1[l]],
                n_mass: nm[l],
                t_mass: tm[l],
                friction: ROBOT_FRICTION,
            };
            if !k.touching {
                (k.jn, k.jt) = (0.0, 0.0);
            }
            k.touching = true;
        } else {
            (k.jn, k.jt) = (0.0, 0.0);
            k.touching = false;
        }
    }
    touches
}

#[cfg(test)]
mod tests {
    use super::super::{ContactPoint, WALL};
    use super::*;
    use crate::test_draws::uniform;

    fn bits(c: &Contact) -> Vec<u64> {
        let a = &c.at;
        let mut v = vec![
            u64::from(c.i),
            u64::from(c.j),
            c.jn.to_bits(),
            c.jt.to_bits(),
            u64::from(c.touching),
        ];
        v.extend(
            [
                a.n[0],
                a.n[1],
                a.r1_perp[0],
                a.r1_perp[1],
                a.r2_perp[0],
                a.r2_perp[1],
                a.n_mass,
                a.t_mass,
                a.friction,
            ]
            .map(f64::to_bits),
        );
        v
    }

    /// Every contact, in the lanes or not, ends as `Contact::detect` leaves it, and `each` sees
    /// the same (was, touches) in the same order: robots at about a body's distance (touching
    /// or not), a few on top of each other, contacts that were touching or not, walls mixed in
    /// at every place of a group of four, lists of every length around the groups.
    #[test]
    fn lanes_detect_as_contact_detect() {
        let mut next = uniform(0x9e37_79b9_7f4a_7c15);
        let body = Body {
            radius: 0.0165,
            offset: 0.0092,
        };
        let walls = Walls {
            faces: [0.0, 0.5, 0.0, 0.5],
        };
        let caps = Caps {
            lin: 1e-5,
            ang: 1e-5,
            inv_m: 100.0,
            moment: 1e-5,
            inv_i: 1e5,
        };
        let n = 12;
        let mut touched = 0;
        for round in 0..3000 {
            let (mut x, mut y) = (vec![0.0; n], vec![0.0; n]);
            for k in 0..n {
                // A row of robots about a body apart, a few on the same spot.
                x[k] = 0.02 + 0.034 * k as f64 * next() + if k % 5 == 4 { 0.0 } else { 0.01 };
                y[k] = 0.25 + 0.01 * next();
                if round % 7 == 0 && k % 4 == 1 {
                    (x[k], y[k]) = (x[k - 1], y[k - 1]);
                }
            }
            let cs: Vec<[f64; 2]> = (0..n)
                .map(|_| {
                    let (s, c) = libm::sincos(core::f64::consts::TAU * next());
                    [c, s]
                })
                .collect();
            let len = (next() * 11.0) as usize;
            let contacts: Vec<Contact> = (0..len)
                .map(|_| {
                    let i = (next() * (n - 1) as f64) as u32;
                    let j = if next() < 0.08 {
                        WALL + (next() * 4.0) as u32
                    } else {
                        i + 1 + (next() * 2.0) as u32 % (n as u32 - 1 - i).max(1)
                    };
                    Contact {
                        i,
                        j,
                        jn: next(),
                        jt: next() - 0.5,
                        touching: next() < 0.5,
                        at: ContactPoint {
                            n: [next(), next()],
                            n_mass: next(),
                            ..ContactPoint::default()
                        },
                    }
                })
                .collect();
            let mut want = contacts.clone();
            let mut seen_want = Vec::new();
            for c in want.iter_mut() {
                let was = c.touching;
                let now = c.detect(&x, &y, &cs, body, walls, caps);
                seen_want.push((c.i, c.j, was, now));
            }
            let mut got = contacts.clone();
            let mut seen_got = Vec::new();
            detect_all(&mut got, &x, &y, &cs, body, walls, caps, |c, was, now| {
                seen_got.push((c.i, c.j, was, now));
            });
            assert_eq!(seen_got, seen_want, "round {round}");
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(bits(g), bits(w), "round {round}: {g:?} against {w:?}");
                touched += usize::from(w.touching);
            }
        }
        // Both sides of the distance test were exercised.
        assert!(touched > 1000, "{touched}");
    }
}
