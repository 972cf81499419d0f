//! Value parsers for numeric options, so that a range is the option's and holds whatever
//! else the command does with it: each refuses NaN, the infinities and what lies outside
//! the range, saying the range.

/// A probability or rate in `[0, 1)` (`--fault-rate`, `--late-rate`, `--speed-jitter`).
pub fn fraction(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if (0.0..1.0).contains(&v) => Ok(v),
        _ => Err(format!("{s}: expected a number p with 0 <= p < 1")),
    }
}

/// A finite number above 0 (`--demand`, `--hours`).
pub fn positive(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("{s}: expected a finite number above 0")),
    }
}

/// A relative residual a solve must reach, in `(0, 1)` (`--tol`).
pub fn tolerance(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v > 0.0 && v < 1.0 => Ok(v),
        _ => Err(format!(
            "{s}: expected a relative residual r with 0 < r < 1"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_infinities_and_out_of_range_are_refused() {
        for bad in ["nan", "NaN", "inf", "-inf", "-1", "1", "-0.5", "x", ""] {
            assert!(fraction(bad).is_err(), "{bad}");
        }
        assert_eq!(fraction("0"), Ok(0.0));
        assert_eq!(fraction("0.25"), Ok(0.25));
        for bad in ["nan", "inf", "0", "-1", "-0", "1e999"] {
            assert!(positive(bad).is_err(), "{bad}");
        }
        assert_eq!(positive("1e-3"), Ok(1e-3));
        for bad in ["nan", "0", "1", "-1e-8", "inf"] {
            assert!(tolerance(bad).is_err(), "{bad}");
        }
        assert_eq!(tolerance("1e-8"), Ok(1e-8));
    }
}
