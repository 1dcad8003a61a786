//! Angles on the circle: yaws compared and turned through the short way.

use std::f64::consts::{PI, TAU};

/// An angle wrapped into `(-pi, pi]` \[rad\].
pub fn wrap(angle: f64) -> f64 {
    let a = angle.rem_euclid(TAU);
    if a > PI {
        a - TAU
    } else {
        a
    }
}

/// The unsigned angle between two directions, the short way round, in
/// `[0, pi]` \[rad\].
pub fn gap(a: f64, b: f64) -> f64 {
    wrap(a - b).abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_stays_in_range_and_keeps_the_direction() {
        for k in -20..20 {
            let x = f64::from(k) * 0.7;
            let a = wrap(x);
            assert!(a > -PI - 1e-12 && a <= PI, "{x} -> {a}");
            assert!((a.sin() - x.sin()).abs() < 1e-9 && (a.cos() - x.cos()).abs() < 1e-9, "{x} -> {a}");
        }
        assert_eq!(wrap(PI), PI);
        assert!((wrap(-PI) - PI).abs() < 1e-12);
    }

    #[test]
    fn the_gap_goes_the_short_way_round() {
        assert!((gap(0.1, TAU - 0.1) - 0.2).abs() < 1e-12);
        assert!((gap(-3.0, 3.0) - (TAU - 6.0)).abs() < 1e-12);
        assert!((gap(1.0, 1.0)).abs() < 1e-12);
        assert!((gap(0.0, PI) - PI).abs() < 1e-12);
    }
}
