//! Field-level wire forms: integers, fixed-point SI quantities and escaped text, both directions.

use super::error::DecodeError;

/// A fixed-point wire quantity: the SI value times `per_si` is sent as a decimal integer.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fixed {
    /// Field name as it appears in error messages and `docs/PROTOCOL.md`.
    pub(crate) name: &'static str,
    /// Wire units per SI unit (e.g. 1e9 for nrad/s against rad/s).
    pub(crate) per_si: f64,
    /// Smallest accepted wire integer.
    pub(crate) min: i64,
    /// Largest accepted wire integer.
    pub(crate) max: i64,
}

/// Gyro rate, nrad/s, |rate| <= 10 rad/s.
pub(crate) const GYRO_NRAD_S: Fixed =
    Fixed { name: "gyro_nrad_s", per_si: 1e9, min: -10_000_000_000, max: 10_000_000_000 };
/// Specific force, nm/s², |f| <= 200 m/s² (about 20 g).
pub(crate) const ACCEL_X_NM_S2: Fixed =
    Fixed { name: "accel_x_nm_s2", per_si: 1e9, min: -200_000_000_000, max: 200_000_000_000 };
/// Specific force, nm/s², |f| <= 200 m/s² (about 20 g).
pub(crate) const ACCEL_Y_NM_S2: Fixed = Fixed { name: "accel_y_nm_s2", ..ACCEL_X_NM_S2 };
/// Board temperature, m°C, from absolute zero to 1000 °C.
pub(crate) const TEMPERATURE_MC: Fixed =
    Fixed { name: "temperature_mc", per_si: 1e3, min: -273_150, max: 1_000_000 };
/// Measured board angle, nrad, |angle| <= 10 rad.
pub(crate) const ANGLE_NRAD: Fixed =
    Fixed { name: "angle_nrad", per_si: 1e9, min: -10_000_000_000, max: 10_000_000_000 };

/// Longest encoded identity string (model, serial, firmware), bytes after escaping.
pub(crate) const IDENT_TEXT_MAX: usize = 40;
/// Longest encoded free text (NAK reason, fault, error text), bytes after escaping.
pub(crate) const FREE_TEXT_MAX: usize = 96;

/// Walks the comma-separated fields of one sentence body, naming what is missing or extra.
pub(crate) struct Fields<'a> {
    sentence: &'a [u8],
    rest: Option<&'a [u8]>,
}

impl<'a> Fields<'a> {
    /// Splits `body` into its sentence id and the fields after it.
    pub(crate) fn new(body: &'a [u8]) -> Self {
        match body.iter().position(|&b| b == b',') {
            Some(i) => Self { sentence: &body[..i], rest: Some(&body[i + 1..]) },
            None => Self { sentence: body, rest: None },
        }
    }

    /// The sentence id (the characters before the first comma).
    pub(crate) fn sentence(&self) -> &'a [u8] {
        self.sentence
    }

    /// The next raw field; `name` is used in the error when there is none.
    pub(crate) fn next(&mut self, name: &str) -> Result<&'a [u8], DecodeError> {
        let Some(rest) = self.rest else {
            return Err(self.malformed(name, "missing field"));
        };
        match rest.iter().position(|&b| b == b',') {
            Some(i) => {
                self.rest = Some(&rest[i + 1..]);
                Ok(&rest[..i])
            }
            None => {
                self.rest = None;
                Ok(rest)
            }
        }
    }

    /// Fails if any field is left over.
    pub(crate) fn finish(self) -> Result<(), DecodeError> {
        match self.rest {
            None => Ok(()),
            Some(_) => Err(self.malformed("end", "too many fields")),
        }
    }

    /// The next field as an unsigned integer no larger than `max`.
    pub(crate) fn unsigned(&mut self, name: &str, max: u64) -> Result<u64, DecodeError> {
        let raw = self.next(name)?;
        match parse_unsigned(raw) {
            Some(v) if v <= max => Ok(v),
            Some(_) => Err(self.malformed(name, &format!("out of range 0..={max}"))),
            None => Err(self.malformed(name, "not an unsigned decimal integer")),
        }
    }

    /// The next field as a fixed-point quantity, returned in SI units.
    pub(crate) fn fixed(&mut self, spec: Fixed) -> Result<f64, DecodeError> {
        let raw = self.next(spec.name)?;
        match parse_signed(raw) {
            Some(v) if (spec.min..=spec.max).contains(&v) => Ok(v as f64 / spec.per_si),
            Some(_) => {
                Err(self.malformed(spec.name, &format!("out of range {}..={}", spec.min, spec.max)))
            }
            None => Err(self.malformed(spec.name, "not a decimal integer")),
        }
    }

    /// The next field as escaped text.
    pub(crate) fn text(&mut self, name: &str) -> Result<String, DecodeError> {
        let raw = self.next(name)?;
        unescape(raw).map_err(|why| self.malformed(name, why))
    }

    /// A `Malformed` error naming this sentence and `field`.
    pub(crate) fn malformed(&self, field: &str, why: &str) -> DecodeError {
        DecodeError::Malformed {
            what: format!("{} {field}: {why}", String::from_utf8_lossy(self.sentence)),
        }
    }
}

/// `[0-9]{1,20}` as a u64, `None` on anything else or overflow.
fn parse_unsigned(raw: &[u8]) -> Option<u64> {
    if raw.is_empty() || raw.len() > 20 {
        return None;
    }
    let mut value: u64 = 0;
    for &b in raw {
        let digit = b.wrapping_sub(b'0');
        if digit > 9 {
            return None;
        }
        value = value.checked_mul(10)?.checked_add(u64::from(digit))?;
    }
    Some(value)
}

/// `-?[0-9]{1,19}` as an i64, `None` on anything else or overflow.
fn parse_signed(raw: &[u8]) -> Option<i64> {
    let (negative, digits) = match raw.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, raw),
    };
    let magnitude = i64::try_from(parse_unsigned(digits)?).ok()?;
    Some(if negative { -magnitude } else { magnitude })
}

/// Appends `value` in decimal.
pub(crate) fn put_unsigned(out: &mut Vec<u8>, mut value: u64) {
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    loop {
        i -= 1;
        digits[i] = b'0' + (value % 10) as u8;
        value /= 10;
        if value == 0 {
            break;
        }
    }
    out.extend_from_slice(&digits[i..]);
}

/// Appends `value` in decimal with a leading `-` when negative.
fn put_signed(out: &mut Vec<u8>, value: i64) {
    if value < 0 {
        out.push(b'-');
    }
    put_unsigned(out, value.unsigned_abs());
}

/// Appends `value_si` in the fixed-point units of `spec`, rounded to the nearest wire unit.
///
/// A value the wire cannot carry (NaN, infinite, outside the range) is written as an empty
/// field, which every receiver rejects: the frame is lost visibly instead of carrying a
/// saturated or invented number.
pub(crate) fn put_fixed(out: &mut Vec<u8>, spec: Fixed, value_si: f64) {
    let scaled = (value_si * spec.per_si).round();
    // The comparison is false for NaN, so NaN falls through to the empty field.
    if scaled >= spec.min as f64 && scaled <= spec.max as f64 {
        put_signed(out, scaled as i64);
    }
}

/// Whether `b` may appear unescaped inside a text field.
fn is_plain_text_byte(b: u8) -> bool {
    (0x20..=0x7E).contains(&b) && !matches!(b, b'$' | b'*' | b',' | b'%')
}

const HEX_UPPER: &[u8; 16] = b"0123456789ABCDEF";

/// Appends `text` escaped (`%HH` for every byte outside printable ASCII and for `$ * , %`),
/// cut at a character boundary so that the escaped form is at most `max_len` bytes.
pub(crate) fn put_text(out: &mut Vec<u8>, text: &str, max_len: usize) {
    let mut written = 0;
    let mut utf8 = [0u8; 4];
    for c in text.chars() {
        let bytes = c.encode_utf8(&mut utf8).as_bytes();
        let cost: usize = bytes.iter().map(|&b| if is_plain_text_byte(b) { 1 } else { 3 }).sum();
        if written + cost > max_len {
            break;
        }
        written += cost;
        for &b in bytes.iter() {
            if is_plain_text_byte(b) {
                out.push(b);
            } else {
                out.extend_from_slice(&[
                    b'%',
                    HEX_UPPER[usize::from(b >> 4)],
                    HEX_UPPER[usize::from(b & 0xF)],
                ]);
            }
        }
    }
}

/// What `put_text` makes of `text`: the longest prefix whose escaped form fits `max_len`.
pub(crate) fn truncated_text(text: &str, max_len: usize) -> &str {
    let mut written = 0;
    for (i, c) in text.char_indices() {
        let mut utf8 = [0u8; 4];
        let cost: usize = c
            .encode_utf8(&mut utf8)
            .bytes()
            .map(|b| if is_plain_text_byte(b) { 1 } else { 3 })
            .sum();
        if written + cost > max_len {
            return &text[..i];
        }
        written += cost;
    }
    text
}

/// Value of one upper-case hex digit.
pub(crate) fn hex_digit(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

/// Undoes `put_text`: `%HH` (upper-case hex) escapes, plain bytes otherwise, UTF-8 result.
fn unescape(raw: &[u8]) -> Result<String, &'static str> {
    let mut bytes = Vec::with_capacity(raw.len());
    let mut i = 0;
    while i < raw.len() {
        let b = raw[i];
        if b == b'%' {
            let (Some(hi), Some(lo)) = (
                raw.get(i + 1).copied().and_then(hex_digit),
                raw.get(i + 2).copied().and_then(hex_digit),
            ) else {
                return Err("'%' not followed by two upper-case hex digits");
            };
            bytes.push(hi << 4 | lo);
            i += 3;
        } else if is_plain_text_byte(b) {
            bytes.push(b);
            i += 1;
        } else {
            return Err("byte outside printable ASCII must be %-escaped");
        }
    }
    String::from_utf8(bytes).map_err(|_| "escaped bytes are not valid UTF-8")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers_parse_strictly() {
        assert_eq!(parse_unsigned(b"0"), Some(0));
        assert_eq!(parse_unsigned(b"18446744073709551615"), Some(u64::MAX));
        assert_eq!(parse_unsigned(b"18446744073709551616"), None);
        assert_eq!(parse_unsigned(b""), None);
        assert_eq!(parse_unsigned(b"+1"), None);
        assert_eq!(parse_unsigned(b"1 "), None);
        assert_eq!(parse_unsigned(b"1e3"), None);
        assert_eq!(parse_signed(b"-9223372036854775807"), Some(-i64::MAX));
        assert_eq!(parse_signed(b"9223372036854775808"), None);
        assert_eq!(parse_signed(b"-"), None);
        assert_eq!(parse_signed(b"--1"), None);
        assert_eq!(parse_signed(b"nan"), None);
        assert_eq!(parse_signed(b"inf"), None);
    }

    #[test]
    fn integers_print_in_decimal() {
        for v in [0i64, 7, -7, 1_000_000, i64::MAX, -i64::MAX] {
            let mut out = Vec::new();
            put_signed(&mut out, v);
            assert_eq!(out, v.to_string().as_bytes());
        }
    }

    #[test]
    fn fixed_rounds_to_the_wire_unit_and_refuses_what_it_cannot_carry() {
        let mut out = Vec::new();
        put_fixed(&mut out, GYRO_NRAD_S, 7.292_115e-5);
        assert_eq!(out, b"72921");
        for bad in [f64::NAN, f64::INFINITY, -f64::INFINITY, 10.000_000_001, 1e300] {
            let mut out = Vec::new();
            put_fixed(&mut out, GYRO_NRAD_S, bad);
            assert!(out.is_empty(), "{bad}");
        }
    }

    #[test]
    fn text_escapes_framing_and_non_ascii() {
        let mut out = Vec::new();
        put_text(&mut out, "a,b*c$d%e\r\nµ", 100);
        assert_eq!(out, b"a%2Cb%2Ac%24d%25e%0D%0A%C2%B5");
        assert_eq!(unescape(&out).unwrap(), "a,b*c$d%e\r\nµ");
    }

    #[test]
    fn text_is_cut_at_a_character_boundary() {
        let mut out = Vec::new();
        // "µ" costs 6 escaped bytes; it does not fit after "ab" in 7.
        put_text(&mut out, "abµc", 7);
        assert_eq!(out, b"ab");
        assert_eq!(truncated_text("abµc", 7), "ab");
        assert_eq!(truncated_text("abµc", 8), "abµ");
    }

    #[test]
    fn unescape_rejects_bad_escapes_and_raw_bytes() {
        assert!(unescape(b"%2").is_err());
        assert!(unescape(b"%2c").is_err());
        assert!(unescape(b"%G0").is_err());
        assert!(unescape(b"a\tb").is_err());
        assert!(unescape(b"%FF").is_err());
        assert_eq!(unescape(b"").unwrap(), "");
    }
}
