//! The BCH CRC (TS 36.212 5.1.1, gCRC16(D) = D^16 + D^12 + D^5 + 1) and its antenna-port masks
//! (TS 36.212 table 5.3.1.1-1), by which a receiver learns the port count.

/// gCRC16 without its D^16 term, MSB = D^15.
const POLY: u16 = 0x1021;
/// CRC masks x_ant for 1, 2 and 4 ports (TS 36.212 table 5.3.1.1-1), bit 15 = x_ant,0.
pub const PORT_MASKS: [(u8, u16); 3] = [(1, 0x0000), (2, 0xFFFF), (4, 0x5555)];

/// The CRC-16 parity of `bits` (one bit per byte), p_0 in bit 15 (TS 36.212 5.1.1: zero initial state).
pub fn crc16(bits: &[u8]) -> u16 {
    let mut r: u16 = 0;
    for &b in bits {
        let fb = ((r >> 15) as u8 ^ (b & 1)) == 1;
        r <<= 1;
        if fb {
            r ^= POLY;
        }
    }
    r
}

/// The mask for `ports` (1, 2 or 4), None otherwise.
pub fn port_mask(ports: u8) -> Option<u16> {
    PORT_MASKS
        .iter()
        .find(|(p, _)| *p == ports)
        .map(|(_, m)| *m)
}

/// The port count whose mask turns `crc` into `received`, if any.
pub fn ports_from_mask(crc: u16, received: u16) -> Option<u8> {
    PORT_MASKS
        .iter()
        .find(|(_, m)| crc ^ m == received)
        .map(|(p, _)| *p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_of_a_message_with_its_parity_is_zero() {
        let msg: Vec<u8> = (0..24).map(|i| ((i * 7 + 3) % 5 == 0) as u8).collect();
        let p = crc16(&msg);
        let mut all = msg.clone();
        all.extend((0..16).map(|i| ((p >> (15 - i)) & 1) as u8));
        assert_eq!(crc16(&all), 0);
        assert_ne!(p, 0);
    }

    #[test]
    fn known_value() {
        // CRC-16/XMODEM (same polynomial, zero init, no reflection) of ASCII "123456789" is 0x31C3.
        let bits: Vec<u8> = b"123456789"
            .iter()
            .flat_map(|&c| (0..8).map(move |i| (c >> (7 - i)) & 1))
            .collect();
        assert_eq!(crc16(&bits), 0x31C3);
    }

    #[test]
    fn masks_identify_ports() {
        for (p, m) in PORT_MASKS {
            assert_eq!(ports_from_mask(0x1234, 0x1234 ^ m), Some(p));
        }
        assert_eq!(ports_from_mask(0x1234, 0x1235), None);
    }
}
