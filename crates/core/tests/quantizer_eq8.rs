//! The hysteresis quantizer's band edges against Eq. 8 and SPEC §2, with an oracle that
//! computes the levels `u_i = u_min ζ^(1−i)` and the edges from the paper's formulas
//! (integer powers of ζ, not the code's tables or band functions).
//!
//! For a monotone increase of |u|, Eq. 8 switches from 0 to u_1 above u_min, from u_i to
//! u_i(1+ε) above u_i/(1−ε), from u_i(1+ε) to u_{i+1} above u_{i+1} (upper ends closed).
//! For a monotone decrease, from u_{i+1} to u_i(1+ε) at or below u_{i+1}/(1+ε), from
//! u_i(1+ε) to u_i at or below u_i, from u_1 to 0 at or below u_min/(1+ε) (lower ends open).

use helictl_core::Real;
use helictl_core::quantizer::{Hysteresis, HysteresisLiteral, Quantizer};

/// The level magnitudes L_0 = 0, L_1 = u_1, L_2 = u_1(1+ε), L_3 = u_2, … up to `top`.
fn levels(u_min: Real, eps: Real, top: Real) -> Vec<Real> {
    let zeta = (1.0 - eps) / (1.0 + eps);
    let mut l = vec![0.0];
    for i in 1.. {
        let ui = u_min / zeta.powi(i - 1);
        if ui > top {
            break;
        }
        l.push(ui);
        l.push(ui * (1.0 + eps));
    }
    l
}

/// Where a monotone increase leaves level n for level n + 1 (Eq. 8, u̇ > 0 rows).
fn up_edge(l: &[Real], n: usize, u_min: Real, eps: Real) -> Real {
    if n == 0 {
        u_min
    } else if n % 2 == 1 {
        l[n] / (1.0 - eps) // u_i → u_i(1+ε)
    } else {
        l[n + 1] // u_i(1+ε) → u_{i+1}
    }
}

/// Where a monotone decrease leaves level n + 1 for level n (Eq. 8, u̇ < 0 rows).
fn down_edge(l: &[Real], n: usize, eps: Real) -> Real {
    if n.is_multiple_of(2) {
        l[n + 1] / (1.0 + eps) // u_{i+1} → u_i(1+ε), and u_1 → 0
    } else {
        l[n] // u_i(1+ε) → u_i
    }
}

const CASES: [(Real, Real); 3] = [(0.02, 0.1), (0.5, 0.3), (1e-3, 0.05)];

/// Relative distance from an edge at which both sides are probed: far above the rounding of
/// the code's exp/ln level computation, far below the spacing of neighbouring edges.
const DELTA: Real = 1e-9;

#[test]
fn a_rising_input_switches_at_each_eq8_edge_and_not_before() {
    for (u_min, eps) in CASES {
        let l = levels(u_min, eps, 30.0);
        for sign in [1.0, -1.0] {
            let mut q = Hysteresis::new(u_min, eps, 0.0).unwrap();
            let mut lit = HysteresisLiteral::new(u_min, eps, 0.0).unwrap();
            for n in 0..l.len() - 2 {
                let e = up_edge(&l, n, u_min, eps);
                for (u, want) in [(e * (1.0 - DELTA), l[n]), (e * (1.0 + DELTA), l[n + 1])] {
                    let got = q.quantize(sign * u);
                    assert!(
                        (got - sign * want).abs() <= 1e-12 * want,
                        "u_min {u_min} ε {eps}: rising to {} gave {got}, Eq. 8 gives {}",
                        sign * u,
                        sign * want
                    );
                    assert_eq!(lit.quantize(sign * u), got, "literal Eq. 8 at {}", sign * u);
                }
            }
        }
    }
}

#[test]
fn a_falling_input_switches_at_each_eq8_edge_and_not_before() {
    for (u_min, eps) in CASES {
        let l = levels(u_min, eps, 30.0);
        for sign in [1.0, -1.0] {
            let start = sign * 40.0;
            let mut q = Hysteresis::new(u_min, eps, start).unwrap();
            let mut lit = HysteresisLiteral::new(u_min, eps, start).unwrap();
            for n in (0..l.len() - 2).rev() {
                let e = down_edge(&l, n, eps);
                for (u, want) in [(e * (1.0 + DELTA), l[n + 1]), (e * (1.0 - DELTA), l[n])] {
                    let got = q.quantize(sign * u);
                    assert!(
                        (got - sign * want).abs() <= 1e-12 * want.max(u_min),
                        "u_min {u_min} ε {eps}: falling to {} gave {got}, Eq. 8 gives {}",
                        sign * u,
                        sign * want
                    );
                    assert_eq!(lit.quantize(sign * u), got, "literal Eq. 8 at {}", sign * u);
                }
            }
        }
    }
}

/// Between the edges the loop holds its level in both directions (the dwell that removes
/// chattering): inside the overlap of two bands, the output depends on where u came from.
#[test]
fn inside_an_overlap_the_level_depends_on_the_direction() {
    let (u_min, eps) = (0.02, 0.1);
    let l = levels(u_min, eps, 30.0);
    for n in 1..l.len() - 3 {
        // the overlap of level n's and level n+1's bands: (down edge, up edge]
        let (lo, hi) = (down_edge(&l, n, eps), up_edge(&l, n, u_min, eps));
        assert!(lo < hi, "bands of levels {n} and {} overlap", n + 1);
        let mid = 0.5 * (lo + hi);
        let mut from_below = Hysteresis::new(u_min, eps, 0.0).unwrap();
        assert!((from_below.quantize(mid) - l[n]).abs() <= 1e-12 * l[n]);
        let mut from_above = Hysteresis::new(u_min, eps, 0.0).unwrap();
        from_above.quantize(hi * (1.0 + DELTA));
        assert!((from_above.quantize(mid) - l[n + 1]).abs() <= 1e-12 * l[n + 1]);
    }
}

/// The closed and open ends of Eq. 8 exactly, at the first bands, whose edges the oracle
/// computes with the very operations Eq. 8 prints (u_1 = u_min exactly, so u_min/(1+ε) and
/// u_min/(1−ε) are one IEEE division each on both sides).
#[test]
fn the_first_band_ends_are_closed_above_and_open_below() {
    let (u_min, eps): (Real, Real) = (0.02, 0.1);
    let above = |x: Real| Real::from_bits(x.to_bits() + 1);
    let below = |x: Real| Real::from_bits(x.to_bits() - 1);
    let u1 = u_min;
    let u1e = u_min * (1.0 + eps);
    // rising: 0 holds on [0, u_min] (closed), u_1 holds up to u_1/(1−ε) (closed)
    let mut q = Hysteresis::new(u_min, eps, 0.0).unwrap();
    assert_eq!(q.quantize(u_min), 0.0);
    assert_eq!(q.quantize(above(u_min)), u1);
    let e = u1 / (1.0 - eps);
    assert_eq!(q.quantize(e), u1);
    assert_eq!(q.quantize(above(e)), u1e);
    // falling: u_1(1+ε) holds while |u| > u_1 (open), u_1 while |u| > u_1/(1+ε) (open)
    assert_eq!(q.quantize(above(u1)), u1e);
    assert_eq!(q.quantize(u1), u1);
    let e = u_min / (1.0 + eps);
    assert_eq!(q.quantize(above(e)), u1);
    assert_eq!(q.quantize(e), 0.0);
    // and rising again from 0 the dead zone holds up to u_min, not to u_min/(1+ε)
    assert_eq!(q.quantize(below(u_min)), 0.0);
    assert_eq!(q.level(), 0.0);
}
