//! How a number is written in a message: plain when of ordinary size, in exponent form when
//! huge or tiny, so a refused 1e300 does not print as a 301-digit decimal.

/// `value` for a message: `{}` when 1e-4 ≤ |value| < 1e9 (or 0, or not finite), else `{:e}`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Readable(pub(crate) f64);

impl std::fmt::Display for Readable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        if v == 0.0 || !v.is_finite() || (1e-4..1e9).contains(&v.abs()) {
            write!(f, "{v}")
        } else {
            write!(f, "{v:e}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Readable;

    #[test]
    fn huge_and_tiny_numbers_are_written_with_an_exponent() {
        let cases = [
            (1e300, "1e300"),
            (-2.5e-300, "-2.5e-300"),
            (1e9, "1e9"),
            (999_999_999.0, "999999999"),
            (1e-4, "0.0001"),
            (9e-5, "9e-5"),
            (0.0, "0"),
            (12.5, "12.5"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
        ];
        for (value, want) in cases {
            assert_eq!(Readable(value).to_string(), want);
        }
    }
}
