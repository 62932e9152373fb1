//! The iRobot Create Open Interface (OI) as a small codec: the commands the robot task
//! needs, encoded to bytes and decoded from a byte stream, and the sensor packets it reads.
//!
//! Commands are an opcode byte and data bytes; 16-bit values are big-endian two's
//! complement. [`Command::Drive`]'s radius has special values: `32767` or `-32768`
//! (`0x7FFF`, `0x8000`) drive straight, `1` turns in place counter-clockwise and `-1`
//! (`0xFFFF`) clockwise ([`Radius`]). The Sensors command (142) asks for one packet; the
//! Query List command (149) for several, replied back to back.
//!
//! ```
//! use pp_envs::create::oi::{Command, Radius};
//! // The specification's example: reverse at 200 mm/s on a 500 mm radius.
//! let drive = Command::drive(-200, Radius::Mm(500))?;
//! assert_eq!(drive.encode(), vec![137, 255, 56, 1, 244]);
//! assert_eq!(Command::decode(&[137, 255, 56, 1, 244])?, Some((drive, 5)));
//! # Ok::<(), pp_envs::create::oi::OiError>(())
//! ```
//!
//! ## Reference
//! iRobot Create Open Interface Specification (2006), pp. 6-9 (commands) and 16-22 (sensor
//! packets).
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Opcode of Start: the OI starts in Passive mode.
pub const START: u8 = 128;
/// Opcode of Safe: full control, except that the robot stops on a cliff or wheel drop.
pub const SAFE: u8 = 131;
/// Opcode of Full: full control, safety features off.
pub const FULL: u8 = 132;
/// Opcode of Drive: velocity (mm/s) and radius (mm), each a big-endian `i16`.
pub const DRIVE: u8 = 137;
/// Opcode of Sensors: one packet id; the robot replies with that packet.
pub const SENSORS: u8 = 142;
/// Opcode of Query List: a count and that many packet ids; the robot replies with them in order.
pub const QUERY_LIST: u8 = 149;
/// Packet 7, Bumps and Wheel Drops (1 byte).
pub const PACKET_BUMPS_WHEEL_DROPS: u8 = 7;
/// Packet 19, Distance: mm driven since it was last read (signed 2 bytes).
pub const PACKET_DISTANCE: u8 = 19;
/// Packet 20, Angle: degrees turned counter-clockwise since it was last read (signed 2 bytes).
pub const PACKET_ANGLE: u8 = 20;
/// The fastest velocity Drive accepts, mm/s.
pub const MAX_VELOCITY: i16 = 500;
/// The largest radius Drive accepts (apart from the special values), mm.
pub const MAX_RADIUS: i16 = 2000;

/// What can be wrong with a command or a reply.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum OiError {
    /// A velocity outside `[-500, 500]` mm/s.
    #[error("velocity {0} mm/s is outside the Open Interface's range -500..=500")]
    Velocity(i32),
    /// A radius outside `[-2000, 2000]` mm that is not one of the special values.
    #[error("radius {0} mm is outside -2000..=2000 and not a special value (straight, turn in place)")]
    Radius(i32),
    /// A byte that is not the opcode of a command this codec knows.
    #[error("byte {0} is not an opcode this codec knows (128, 131, 132, 137, 142, 149)")]
    UnknownOpcode(u8),
    /// A sensor packet id this codec does not know.
    #[error("sensor packet {0} is not one this codec knows (7, 19, 20)")]
    UnknownPacket(u8),
    /// The Bumps and Wheel Drops byte has a reserved bit (5 to 7) set: the reply is corrupt.
    #[error("bumps and wheel drops byte {0:#010b} has reserved bits set (bits 5-7 must be 0): the reply is corrupt")]
    ReservedBits(u8),
    /// A Query List asks for no packets or more than 255.
    #[error("a query list must ask for 1 to 255 packets, not {0}")]
    QueryLength(usize),
}

/// The radius of a Drive command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Radius {
    /// Drive straight (sent as `0x8000`; `0x7FFF` decodes to this too).
    Straight,
    /// Turn in place counter-clockwise (to the left), sent as `1`.
    TurnLeft,
    /// Turn in place clockwise (to the right), sent as `-1` (`0xFFFF`).
    TurnRight,
    /// Drive along a circle of this radius, mm, in `[-2000, 2000]`; positive turns left.
    Mm(i16),
}

impl Radius {
    /// The 16-bit value sent.
    pub fn to_raw(self) -> i16 {
        match self {
            Radius::Straight => i16::MIN,
            Radius::TurnLeft => 1,
            Radius::TurnRight => -1,
            Radius::Mm(r) => r,
        }
    }

    /// The radius a 16-bit value means. Errors for values outside `[-2000, 2000]` that are
    /// not special.
    pub fn from_raw(raw: i16) -> Result<Self, OiError> {
        Ok(match raw {
            i16::MIN | i16::MAX => Radius::Straight,
            1 => Radius::TurnLeft,
            -1 => Radius::TurnRight,
            r if (-MAX_RADIUS..=MAX_RADIUS).contains(&r) => Radius::Mm(r),
            r => return Err(OiError::Radius(i32::from(r))),
        })
    }
}

/// A command to the robot.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Command {
    /// Start the OI (Passive mode). Must come first.
    Start,
    /// Safe mode: the robot obeys Drive and stops on cliffs and wheel drops.
    Safe,
    /// Full mode.
    Full,
    /// Drive at `velocity` mm/s (negative: backwards) along `radius`.
    Drive {
        /// Velocity, mm/s, in `[-500, 500]`.
        velocity: i16,
        /// Radius.
        radius: Radius,
    },
    /// Ask for one sensor packet.
    Sensors {
        /// The packet id.
        packet: u8,
    },
    /// Ask for several sensor packets.
    QueryList {
        /// The packet ids, 1 to 255 of them.
        packets: Vec<u8>,
    },
}

fn be(v: i16) -> [u8; 2] {
    v.to_be_bytes()
}

impl Command {
    /// A Drive command, checking the ranges.
    ///
    /// ```
    /// use pp_envs::create::oi::{Command, Radius};
    /// assert_eq!(Command::drive(200, Radius::Straight)?.encode(), vec![137, 0, 200, 128, 0]);
    /// assert_eq!(Command::drive(100, Radius::TurnRight)?.encode(), vec![137, 0, 100, 255, 255]);
    /// assert!(Command::drive(501, Radius::Straight).is_err());
    /// assert!(Command::drive(0, Radius::Mm(2001)).is_err());
    /// # Ok::<(), pp_envs::create::oi::OiError>(())
    /// ```
    pub fn drive(velocity: i16, radius: Radius) -> Result<Self, OiError> {
        if !(-MAX_VELOCITY..=MAX_VELOCITY).contains(&velocity) {
            return Err(OiError::Velocity(i32::from(velocity)));
        }
        if let Radius::Mm(r) = radius {
            // 1 and -1 are the turn-in-place codes: say Radius::TurnLeft / TurnRight.
            if !(-MAX_RADIUS..=MAX_RADIUS).contains(&r) || r == 1 || r == -1 {
                return Err(OiError::Radius(i32::from(r)));
            }
        }
        Ok(Command::Drive { velocity, radius })
    }

    /// Stop: Drive with velocity 0, straight.
    pub fn stop() -> Self {
        Command::Drive { velocity: 0, radius: Radius::Straight }
    }

    /// The bytes sent for this command.
    ///
    /// ```
    /// use pp_envs::create::oi::Command;
    /// assert_eq!(Command::Start.encode(), vec![128]);
    /// assert_eq!(Command::Safe.encode(), vec![131]);
    /// assert_eq!(Command::Sensors { packet: 7 }.encode(), vec![142, 7]);
    /// assert_eq!(Command::QueryList { packets: vec![7, 19, 20] }.encode(), vec![149, 3, 7, 19, 20]);
    /// ```
    pub fn encode(&self) -> Vec<u8> {
        match self {
            Command::Start => vec![START],
            Command::Safe => vec![SAFE],
            Command::Full => vec![FULL],
            Command::Drive { velocity, radius } => {
                let (v, r) = (be(*velocity), be(radius.to_raw()));
                vec![DRIVE, v[0], v[1], r[0], r[1]]
            }
            Command::Sensors { packet } => vec![SENSORS, *packet],
            Command::QueryList { packets } => {
                let mut out = vec![QUERY_LIST, packets.len().min(255) as u8];
                out.extend(packets.iter().take(255));
                out
            }
        }
    }

    /// Decodes the command at the start of `bytes`: `Ok(Some((command, length)))`, or
    /// `Ok(None)` if `bytes` holds only the beginning of one. Errors for an unknown opcode or
    /// out-of-range values.
    pub fn decode(bytes: &[u8]) -> Result<Option<(Command, usize)>, OiError> {
        let Some(&op) = bytes.first() else { return Ok(None) };
        let need = |n: usize| bytes.len() >= n;
        Ok(match op {
            START => Some((Command::Start, 1)),
            SAFE => Some((Command::Safe, 1)),
            FULL => Some((Command::Full, 1)),
            DRIVE if need(5) => {
                let velocity = i16::from_be_bytes([bytes[1], bytes[2]]);
                let radius = Radius::from_raw(i16::from_be_bytes([bytes[3], bytes[4]]))?;
                if !(-MAX_VELOCITY..=MAX_VELOCITY).contains(&velocity) {
                    return Err(OiError::Velocity(i32::from(velocity)));
                }
                Some((Command::Drive { velocity, radius }, 5))
            }
            SENSORS if need(2) => Some((Command::Sensors { packet: bytes[1] }, 2)),
            QUERY_LIST if need(2) => {
                let n = usize::from(bytes[1]);
                if n == 0 {
                    return Err(OiError::QueryLength(0));
                }
                need(2 + n).then(|| (Command::QueryList { packets: bytes[2..2 + n].to_vec() }, 2 + n))
            }
            DRIVE | SENSORS | QUERY_LIST => None,
            other => return Err(OiError::UnknownOpcode(other)),
        })
    }
}

/// The length in bytes of a sensor packet this codec knows.
///
/// ```
/// use pp_envs::create::oi::packet_len;
/// assert_eq!((packet_len(7), packet_len(19), packet_len(20)), (Ok(1), Ok(2), Ok(2)));
/// assert!(packet_len(99).is_err());
/// ```
pub fn packet_len(packet: u8) -> Result<usize, OiError> {
    match packet {
        PACKET_BUMPS_WHEEL_DROPS => Ok(1),
        PACKET_DISTANCE | PACKET_ANGLE => Ok(2),
        other => Err(OiError::UnknownPacket(other)),
    }
}

/// Packet 7: the bumpers and wheel-drop switches.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BumpsWheelDrops {
    /// Bit 0: the right bumper is pressed.
    pub bump_right: bool,
    /// Bit 1: the left bumper is pressed.
    pub bump_left: bool,
    /// Bit 2: the right wheel has dropped.
    pub wheel_drop_right: bool,
    /// Bit 3: the left wheel has dropped.
    pub wheel_drop_left: bool,
    /// Bit 4: the caster wheel has dropped.
    pub wheel_drop_caster: bool,
}

impl BumpsWheelDrops {
    /// Decodes the packet's byte. Errors if a reserved bit (5 to 7) is set.
    ///
    /// ```
    /// use pp_envs::create::oi::BumpsWheelDrops;
    /// let b = BumpsWheelDrops::from_byte(0b0000_0011)?;
    /// assert!(b.bump_left && b.bump_right && b.bumped() && !b.wheel_dropped());
    /// assert_eq!(b.to_byte(), 3);
    /// assert!(BumpsWheelDrops::from_byte(0b0010_0000).is_err());
    /// # Ok::<(), pp_envs::create::oi::OiError>(())
    /// ```
    pub fn from_byte(b: u8) -> Result<Self, OiError> {
        if b & 0b1110_0000 != 0 {
            return Err(OiError::ReservedBits(b));
        }
        let bit = |k: u8| b & (1 << k) != 0;
        Ok(Self {
            bump_right: bit(0),
            bump_left: bit(1),
            wheel_drop_right: bit(2),
            wheel_drop_left: bit(3),
            wheel_drop_caster: bit(4),
        })
    }

    /// The packet's byte.
    pub fn to_byte(self) -> u8 {
        [self.bump_right, self.bump_left, self.wheel_drop_right, self.wheel_drop_left, self.wheel_drop_caster]
            .iter()
            .enumerate()
            .map(|(k, &on)| u8::from(on) << k)
            .sum()
    }

    /// Either bumper is pressed.
    pub fn bumped(self) -> bool {
        self.bump_left || self.bump_right
    }

    /// Any wheel has dropped (the robot was lifted or drove off an edge; Safe mode stops it).
    pub fn wheel_dropped(self) -> bool {
        self.wheel_drop_left || self.wheel_drop_right || self.wheel_drop_caster
    }
}

/// Decodes a signed 2-byte packet (Distance, Angle).
pub fn decode_i16(bytes: [u8; 2]) -> i16 {
    i16::from_be_bytes(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_specification_examples_encode() {
        // Spec p. 9: "drive in reverse at a velocity of -200 mm/s while turning at a radius
        // of 500 mm": [137] [255] [56] [1] [244].
        assert_eq!(Command::drive(-200, Radius::Mm(500)).unwrap().encode(), [137, 255, 56, 1, 244]);
        // Special radii.
        assert_eq!(Command::drive(500, Radius::TurnLeft).unwrap().encode(), [137, 1, 244, 0, 1]);
        assert_eq!(Command::drive(-500, Radius::TurnRight).unwrap().encode(), [137, 254, 12, 255, 255]);
        assert_eq!(Command::stop().encode(), [137, 0, 0, 128, 0]);
    }

    #[test]
    fn both_straight_values_decode_to_straight() {
        for raw in [[0x7f, 0xff], [0x80, 0x00]] {
            let bytes = [137, 0, 100, raw[0], raw[1]];
            let (cmd, n) = Command::decode(&bytes).unwrap().unwrap();
            assert_eq!((cmd, n), (Command::Drive { velocity: 100, radius: Radius::Straight }, 5));
        }
    }

    #[test]
    fn every_command_round_trips() {
        let commands = [
            Command::Start,
            Command::Safe,
            Command::Full,
            Command::drive(-500, Radius::Mm(-2000)).unwrap(),
            Command::drive(123, Radius::TurnRight).unwrap(),
            Command::Sensors { packet: 7 },
            Command::QueryList { packets: vec![7, 19, 20] },
        ];
        let stream: Vec<u8> = commands.iter().flat_map(Command::encode).collect();
        let mut at = 0;
        for c in &commands {
            let (decoded, n) = Command::decode(&stream[at..]).unwrap().unwrap();
            assert_eq!(&decoded, c);
            at += n;
        }
        assert_eq!(at, stream.len());
    }

    #[test]
    fn partial_commands_wait_and_bad_bytes_are_errors() {
        assert_eq!(Command::decode(&[137, 0, 100]).unwrap(), None);
        assert_eq!(Command::decode(&[149, 3, 7]).unwrap(), None);
        assert_eq!(Command::decode(&[]).unwrap(), None);
        assert_eq!(Command::decode(&[7]), Err(OiError::UnknownOpcode(7)));
        assert_eq!(Command::decode(&[137, 0x02, 0x00, 0, 0]), Err(OiError::Velocity(512)));
        assert_eq!(Command::decode(&[137, 0, 0, 0x07, 0xd1]), Err(OiError::Radius(2001)));
        assert_eq!(Command::decode(&[149, 0]), Err(OiError::QueryLength(0)));
    }

    #[test]
    fn bumps_and_wheel_drops_bits() {
        for b in 0..32u8 {
            assert_eq!(BumpsWheelDrops::from_byte(b).unwrap().to_byte(), b);
        }
        let drop = BumpsWheelDrops::from_byte(0b1_0000).unwrap();
        assert!(drop.wheel_drop_caster && drop.wheel_dropped() && !drop.bumped());
        for b in [0x20, 0x40, 0x80, 0xff] {
            assert_eq!(BumpsWheelDrops::from_byte(b), Err(OiError::ReservedBits(b)));
        }
        assert_eq!(decode_i16([0xff, 0x38]), -200);
    }
}
