//! Linux input event codes (`linux/input-event-codes.h`) for the axes and
//! buttons that wheels, pedals and gamepads report, by name and number.
//! Profiles name codes (`ABS_X`, `BTN_TRIGGER`); a bare number is accepted
//! for anything not in these tables.

/// Absolute-axis codes by name.
pub const ABS: [(&str, u16); 22] = [
    ("ABS_X", 0x00),
    ("ABS_Y", 0x01),
    ("ABS_Z", 0x02),
    ("ABS_RX", 0x03),
    ("ABS_RY", 0x04),
    ("ABS_RZ", 0x05),
    ("ABS_THROTTLE", 0x06),
    ("ABS_RUDDER", 0x07),
    ("ABS_WHEEL", 0x08),
    ("ABS_GAS", 0x09),
    ("ABS_BRAKE", 0x0a),
    ("ABS_HAT0X", 0x10),
    ("ABS_HAT0Y", 0x11),
    ("ABS_HAT1X", 0x12),
    ("ABS_HAT1Y", 0x13),
    ("ABS_HAT2X", 0x14),
    ("ABS_HAT2Y", 0x15),
    ("ABS_HAT3X", 0x16),
    ("ABS_HAT3Y", 0x17),
    ("ABS_PRESSURE", 0x18),
    ("ABS_DISTANCE", 0x19),
    ("ABS_MISC", 0x28),
];

/// Button (key) codes by name: joystick, gamepad and the "trigger happy"
/// range that wheels with many buttons use.
pub const BTN: [(&str, u16); 39] = [
    ("BTN_0", 0x100),
    ("BTN_1", 0x101),
    ("BTN_2", 0x102),
    ("BTN_3", 0x103),
    ("BTN_TRIGGER", 0x120),
    ("BTN_THUMB", 0x121),
    ("BTN_THUMB2", 0x122),
    ("BTN_TOP", 0x123),
    ("BTN_TOP2", 0x124),
    ("BTN_PINKIE", 0x125),
    ("BTN_BASE", 0x126),
    ("BTN_BASE2", 0x127),
    ("BTN_BASE3", 0x128),
    ("BTN_BASE4", 0x129),
    ("BTN_BASE5", 0x12a),
    ("BTN_BASE6", 0x12b),
    ("BTN_DEAD", 0x12f),
    ("BTN_SOUTH", 0x130),
    ("BTN_EAST", 0x131),
    ("BTN_C", 0x132),
    ("BTN_NORTH", 0x133),
    ("BTN_WEST", 0x134),
    ("BTN_Z", 0x135),
    ("BTN_TL", 0x136),
    ("BTN_TR", 0x137),
    ("BTN_TL2", 0x138),
    ("BTN_TR2", 0x139),
    ("BTN_SELECT", 0x13a),
    ("BTN_START", 0x13b),
    ("BTN_MODE", 0x13c),
    ("BTN_THUMBL", 0x13d),
    ("BTN_THUMBR", 0x13e),
    ("BTN_TRIGGER_HAPPY1", 0x2c0),
    ("BTN_TRIGGER_HAPPY2", 0x2c1),
    ("BTN_TRIGGER_HAPPY3", 0x2c2),
    ("BTN_TRIGGER_HAPPY4", 0x2c3),
    ("BTN_TRIGGER_HAPPY5", 0x2c4),
    ("BTN_TRIGGER_HAPPY6", 0x2c5),
    ("BTN_TRIGGER_HAPPY7", 0x2c6),
];

fn lookup(table: &[(&str, u16)], text: &str) -> Option<u16> {
    let t = text.trim();
    if let Some((_, c)) = table.iter().find(|(n, _)| n.eq_ignore_ascii_case(t)) {
        return Some(*c);
    }
    if let Some(hex) = t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        return u16::from_str_radix(hex, 16).ok();
    }
    t.parse().ok()
}

/// An axis code from its name (`ABS_Z`), or a decimal or `0x` number.
#[must_use]
pub fn abs_code(text: &str) -> Option<u16> {
    lookup(&ABS, text)
}

/// A button code from its name (`BTN_TRIGGER`), or a decimal or `0x` number.
#[must_use]
pub fn btn_code(text: &str) -> Option<u16> {
    lookup(&BTN, text)
}

/// The name of an axis code, or its number.
#[must_use]
pub fn abs_name(code: u16) -> String {
    ABS.iter().find(|(_, c)| *c == code).map_or_else(|| format!("{code}"), |(n, _)| (*n).to_owned())
}

/// The name of a button code, or its number.
#[must_use]
pub fn btn_name(code: u16) -> String {
    BTN.iter().find(|(_, c)| *c == code).map_or_else(|| format!("{code:#x}"), |(n, _)| (*n).to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_numbers_and_round_trips() {
        assert_eq!(abs_code("ABS_RZ"), Some(5));
        assert_eq!(abs_code("abs_x"), Some(0));
        assert_eq!(abs_code("0x0a"), Some(10));
        assert_eq!(abs_code("40"), Some(40));
        assert_eq!(abs_code("ABS_NOPE"), None);
        assert_eq!(btn_code("BTN_TRIGGER_HAPPY1"), Some(0x2c0));
        for (n, c) in ABS {
            assert_eq!(abs_name(c), n);
        }
        for (n, c) in BTN {
            assert_eq!(btn_name(c), n);
        }
        assert_eq!(abs_name(40), "ABS_MISC");
        assert_eq!(abs_name(41), "41");
    }
}
