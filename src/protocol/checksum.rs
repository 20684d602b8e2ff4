//! The frame checksum: CRC-16/CCITT-FALSE over the bytes between `$` and `*`.

/// Generator polynomial x^16 + x^12 + x^5 + 1 (CCITT), MSB first.
const POLY: u16 = 0x1021;
/// Initial register value of the CCITT-FALSE variant.
const INIT: u16 = 0xFFFF;

/// Byte-at-a-time lookup table, built at compile time.
const TABLE: [u16; 256] = build_table();

const fn build_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut byte = 0;
    while byte < 256 {
        let mut crc = (byte as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ POLY } else { crc << 1 };
            bit += 1;
        }
        table[byte] = crc;
        byte += 1;
    }
    table
}

/// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR) of `bytes`.
pub(crate) fn crc16(bytes: &[u8]) -> u16 {
    bytes.iter().fold(INIT, |crc, &b| (crc << 8) ^ TABLE[usize::from((crc >> 8) as u8 ^ b)])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bit-serial definition, independent of the table.
    fn crc16_bitwise(bytes: &[u8]) -> u16 {
        let mut crc = INIT;
        for &b in bytes {
            crc ^= u16::from(b) << 8;
            for _ in 0..8 {
                crc = if crc & 0x8000 != 0 { (crc << 1) ^ POLY } else { crc << 1 };
            }
        }
        crc
    }

    #[test]
    fn matches_the_published_check_value() {
        // The catalogue check value of CRC-16/CCITT-FALSE (a.k.a. CRC-16/IBM-3740).
        assert_eq!(crc16(b"123456789"), 0x29B1);
        assert_eq!(crc16(b""), 0xFFFF);
    }

    #[test]
    fn table_matches_bitwise_definition() {
        let data: Vec<u8> = (0..=255u8).chain((0..=255u8).rev()).collect();
        for len in [0, 1, 2, 7, 64, 300, data.len()] {
            assert_eq!(crc16(&data[..len]), crc16_bitwise(&data[..len]));
        }
    }

    #[test]
    fn detects_every_single_and_double_bit_error_in_a_long_line() {
        // CRC-16/CCITT detects all 1- and 2-bit errors in messages far longer than a frame.
        let line = b"NFSMP,4294967295,18446744073709551615,-72921150,9806650000,-1234567,25000";
        let good = crc16(line);
        let nbits = line.len() * 8;
        let mut buf = line.to_vec();
        for i in 0..nbits {
            buf[i / 8] ^= 1 << (i % 8);
            assert_ne!(crc16(&buf), good, "single bit {i}");
            for j in (i + 1)..nbits {
                buf[j / 8] ^= 1 << (j % 8);
                assert_ne!(crc16(&buf), good, "bits {i},{j}");
                buf[j / 8] ^= 1 << (j % 8);
            }
            buf[i / 8] ^= 1 << (i % 8);
        }
    }
}
