//! CDR decoding of the ROS 2 message types that `forcefuse import` reads.
//!
//! A ROS 2 message on the wire (and in a rosbag2, sqlite3 or MCAP) is an encapsulation header of
//! four bytes, `00 01` (little endian, `CDR_LE`) or `00 00` (big endian, `CDR_BE`) then two
//! option bytes, followed by the message in classic CDR (XCDR1 as ROS 2 uses it): every
//! primitive is aligned to its own size (8 bytes for `float64`), counted from the end of the
//! encapsulation header; a string is a `uint32` length that includes the terminating NUL, then
//! the bytes and the NUL; a sequence is a `uint32` count, then its elements; a fixed-size array
//! is its elements alone. Up to three padding bytes may follow the message (a writer pads the
//! payload to a multiple of four).

use std::fmt;

/// What is wrong with a serialized message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CdrError {
    /// Byte offset (from the start of the serialized data, header included) where decoding
    /// stopped.
    pub offset: usize,
    /// What was expected or found there.
    pub reason: String,
}

impl fmt::Display for CdrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "CDR byte {}: {}", self.offset, self.reason)
    }
}

impl std::error::Error for CdrError {}

/// A cursor over one serialized message.
pub struct CdrReader<'a> {
    buf: &'a [u8],
    /// Position in `buf`.
    pos: usize,
    little_endian: bool,
}

/// Length of the encapsulation header; alignment counts from its end.
const HEADER_LEN: usize = 4;

impl<'a> CdrReader<'a> {
    /// Reads the encapsulation header; only plain CDR (XCDR1, either byte order) is accepted.
    pub fn new(buf: &'a [u8]) -> Result<Self, CdrError> {
        if buf.len() < HEADER_LEN {
            return Err(CdrError {
                offset: 0,
                reason: format!(
                    "{} bytes, shorter than the 4-byte encapsulation header",
                    buf.len()
                ),
            });
        }
        let little_endian = match (buf[0], buf[1]) {
            (0x00, 0x01) => true,
            (0x00, 0x00) => false,
            (a, b) => {
                return Err(CdrError {
                    offset: 0,
                    reason: format!(
                        "encapsulation {a:02x} {b:02x} is not plain CDR (00 00 big endian or \
                         00 01 little endian); XCDR2 and parameter lists are not read"
                    ),
                });
            }
        };
        Ok(CdrReader {
            buf,
            pos: HEADER_LEN,
            little_endian,
        })
    }

    /// Whether the payload is little endian.
    pub fn little_endian(&self) -> bool {
        self.little_endian
    }

    fn error(&self, reason: impl Into<String>) -> CdrError {
        CdrError {
            offset: self.pos,
            reason: reason.into(),
        }
    }

    fn align(&mut self, n: usize) {
        let rel = self.pos - HEADER_LEN;
        self.pos += (n - rel % n) % n;
    }

    fn take<const N: usize>(&mut self, what: &str) -> Result<[u8; N], CdrError> {
        self.align(N);
        let end = self.pos + N;
        let Some(bytes) = self.buf.get(self.pos..end) else {
            return Err(self.error(format!(
                "message ends ({} bytes) inside {what}",
                self.buf.len()
            )));
        };
        let out: [u8; N] = bytes.try_into().expect("slice of length N");
        self.pos = end;
        Ok(out)
    }

    /// An `int32`.
    pub fn i32(&mut self, what: &str) -> Result<i32, CdrError> {
        let b = self.take::<4>(what)?;
        Ok(if self.little_endian {
            i32::from_le_bytes(b)
        } else {
            i32::from_be_bytes(b)
        })
    }

    /// A `uint32`.
    pub fn u32(&mut self, what: &str) -> Result<u32, CdrError> {
        let b = self.take::<4>(what)?;
        Ok(if self.little_endian {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    /// A `float64`.
    pub fn f64(&mut self, what: &str) -> Result<f64, CdrError> {
        let b = self.take::<8>(what)?;
        Ok(if self.little_endian {
            f64::from_le_bytes(b)
        } else {
            f64::from_be_bytes(b)
        })
    }

    /// `N` consecutive `float64` (a fixed-size array or a struct of doubles).
    pub fn f64s<const N: usize>(&mut self, what: &str) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(what)?;
        }
        Ok(out)
    }

    /// A sequence length, checked against the bytes left (each element at least `min_size`
    /// bytes), so that a corrupt count cannot ask for a huge allocation.
    fn sequence_len(&mut self, what: &str, min_size: usize) -> Result<usize, CdrError> {
        let n = self.u32(what)? as usize;
        let left = self.buf.len() - self.pos;
        if n.saturating_mul(min_size.max(1)) > left {
            return Err(self.error(format!(
                "{what}: {n} elements announced but only {left} bytes left"
            )));
        }
        Ok(n)
    }

    /// A `string`: length with the NUL, the bytes, the NUL; UTF-8.
    pub fn string(&mut self, what: &str) -> Result<String, CdrError> {
        let n = self.sequence_len(what, 1)?;
        if n == 0 {
            // Some writers encode the empty string as length 0 (no NUL).
            return Ok(String::new());
        }
        let start = self.pos;
        let bytes = &self.buf[start..start + n];
        if bytes[n - 1] != 0 {
            return Err(self.error(format!("{what}: string is not NUL-terminated")));
        }
        let text = std::str::from_utf8(&bytes[..n - 1])
            .map_err(|_| self.error(format!("{what}: string is not UTF-8")))?;
        self.pos += n;
        Ok(text.to_string())
    }

    /// A `sequence<float64>`.
    pub fn f64_sequence(&mut self, what: &str) -> Result<Vec<f64>, CdrError> {
        let n = self.sequence_len(what, 8)?;
        (0..n).map(|_| self.f64(what)).collect()
    }

    /// Ends decoding: at most three padding bytes may be left.
    pub fn finish(self, message: &str) -> Result<(), CdrError> {
        let left = self.buf.len() - self.pos;
        if left > 3 {
            return Err(self.error(format!(
                "{left} bytes left after the end of a {message}: the data is not a {message}"
            )));
        }
        Ok(())
    }
}

/// `std_msgs/msg/Header`: the stamp, as integer nanoseconds since the epoch, and the frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// `stamp.sec · 10⁹ + stamp.nanosec`, ns.
    pub stamp_ns: i64,
    /// `frame_id`.
    pub frame_id: String,
}

impl Header {
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let sec = r.i32("header.stamp.sec")?;
        let nanosec = r.u32("header.stamp.nanosec")?;
        if nanosec >= 1_000_000_000 {
            return Err(r.error(format!("header.stamp.nanosec = {nanosec} is not below 10⁹")));
        }
        let frame_id = r.string("header.frame_id")?;
        Ok(Header {
            stamp_ns: i64::from(sec) * 1_000_000_000 + i64::from(nanosec),
            frame_id,
        })
    }
}

/// `geometry_msgs/msg/WrenchStamped`.
#[derive(Clone, Debug, PartialEq)]
pub struct WrenchStamped {
    pub header: Header,
    /// `wrench.force`, N.
    pub force: [f64; 3],
    /// `wrench.torque`, N·m.
    pub torque: [f64; 3],
}

impl WrenchStamped {
    /// Type name as a rosbag2 stores it.
    pub const TYPE: &'static str = "geometry_msgs/msg/WrenchStamped";

    /// Decodes one serialized message.
    pub fn decode(data: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(data)?;
        let header = Header::read(&mut r)?;
        let force = r.f64s::<3>("wrench.force")?;
        let torque = r.f64s::<3>("wrench.torque")?;
        r.finish("WrenchStamped")?;
        Ok(WrenchStamped {
            header,
            force,
            torque,
        })
    }
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseStamped {
    pub header: Header,
    /// `pose.position`, m.
    pub position: [f64; 3],
    /// `pose.orientation` in the message's order `x y z w`.
    pub orientation_xyzw: [f64; 4],
}

impl PoseStamped {
    /// Type name as a rosbag2 stores it.
    pub const TYPE: &'static str = "geometry_msgs/msg/PoseStamped";

    /// Decodes one serialized message.
    pub fn decode(data: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(data)?;
        let header = Header::read(&mut r)?;
        let position = r.f64s::<3>("pose.position")?;
        let orientation_xyzw = r.f64s::<4>("pose.orientation")?;
        r.finish("PoseStamped")?;
        Ok(PoseStamped {
            header,
            position,
            orientation_xyzw,
        })
    }
}

/// `std_msgs/msg/Float64MultiArray` (the layout is read and checked, then dropped).
#[derive(Clone, Debug, PartialEq)]
pub struct Float64MultiArray {
    /// `data`.
    pub data: Vec<f64>,
}

impl Float64MultiArray {
    /// Type name as a rosbag2 stores it.
    pub const TYPE: &'static str = "std_msgs/msg/Float64MultiArray";

    /// Decodes one serialized message.
    pub fn decode(data: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(data)?;
        // layout.dim: sequence<MultiArrayDimension{string label, uint32 size, uint32 stride}>;
        // each element is at least 12 bytes.
        let dims = r.sequence_len("layout.dim", 12)?;
        for _ in 0..dims {
            r.string("layout.dim.label")?;
            r.u32("layout.dim.size")?;
            r.u32("layout.dim.stride")?;
        }
        r.u32("layout.data_offset")?;
        let values = r.f64_sequence("data")?;
        r.finish("Float64MultiArray")?;
        Ok(Float64MultiArray { data: values })
    }
}

/// `sensor_msgs/msg/Imu` (every field is read; the import uses `linear_acceleration`).
#[derive(Clone, Debug, PartialEq)]
pub struct Imu {
    pub header: Header,
    /// `orientation`, `x y z w`.
    pub orientation_xyzw: [f64; 4],
    /// `angular_velocity`, rad/s.
    pub angular_velocity: [f64; 3],
    /// `linear_acceleration`, m/s² (the specific force: gravity included).
    pub linear_acceleration: [f64; 3],
}

impl Imu {
    /// Type name as a rosbag2 stores it.
    pub const TYPE: &'static str = "sensor_msgs/msg/Imu";

    /// Decodes one serialized message.
    pub fn decode(data: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(data)?;
        let header = Header::read(&mut r)?;
        let orientation_xyzw = r.f64s::<4>("orientation")?;
        r.f64s::<9>("orientation_covariance")?;
        let angular_velocity = r.f64s::<3>("angular_velocity")?;
        r.f64s::<9>("angular_velocity_covariance")?;
        let linear_acceleration = r.f64s::<3>("linear_acceleration")?;
        r.f64s::<9>("linear_acceleration_covariance")?;
        r.finish("Imu")?;
        Ok(Imu {
            header,
            orientation_xyzw,
            angular_velocity,
            linear_acceleration,
        })
    }
}

/// `std_msgs/msg/String`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StringMessage {
    /// `data`.
    pub data: String,
}

impl StringMessage {
    /// Type name as a rosbag2 stores it.
    pub const TYPE: &'static str = "std_msgs/msg/String";

    /// Decodes one serialized message.
    pub fn decode(data: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(data)?;
        let text = r.string("data")?;
        r.finish("String")?;
        Ok(StringMessage { data: text })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A CDR writer for the tests, written from the rules above (independent of the reader's
    /// code paths: it tracks its own alignment).
    struct Writer {
        buf: Vec<u8>,
        le: bool,
    }

    impl Writer {
        fn new(le: bool) -> Self {
            Writer {
                buf: vec![0, u8::from(le), 0, 0],
                le,
            }
        }
        fn pad(&mut self, n: usize) {
            while !(self.buf.len() - 4).is_multiple_of(n) {
                self.buf.push(0);
            }
        }
        fn u32(&mut self, v: u32) {
            self.pad(4);
            let b = if self.le {
                v.to_le_bytes()
            } else {
                v.to_be_bytes()
            };
            self.buf.extend_from_slice(&b);
        }
        fn i32(&mut self, v: i32) {
            self.u32(v as u32);
        }
        fn f64(&mut self, v: f64) {
            self.pad(8);
            let b = if self.le {
                v.to_le_bytes()
            } else {
                v.to_be_bytes()
            };
            self.buf.extend_from_slice(&b);
        }
        fn string(&mut self, s: &str) {
            self.u32(s.len() as u32 + 1);
            self.buf.extend_from_slice(s.as_bytes());
            self.buf.push(0);
        }
        fn header(&mut self, sec: i32, nanosec: u32, frame: &str) {
            self.i32(sec);
            self.u32(nanosec);
            self.string(frame);
        }
        fn done(mut self) -> Vec<u8> {
            while !self.buf.len().is_multiple_of(4) {
                self.buf.push(0);
            }
            self.buf
        }
    }

    #[test]
    fn wrench_stamped_both_byte_orders() {
        for le in [true, false] {
            // A frame name of odd length puts the doubles after padding.
            let mut w = Writer::new(le);
            w.header(1_700_000_000, 123_456_789, "ft");
            for v in [1.5, -2.25, 119.5, 0.1, -0.2, 0.3] {
                w.f64(v);
            }
            let data = w.done();
            // 4 header + 8 stamp + 4 length + 3 "ft\0" = 19 bytes; the doubles start at 20
            // (16 after the header, a multiple of 8); 20 + 48 = 68.
            assert_eq!(data.len(), 68);
            let m = WrenchStamped::decode(&data).unwrap();
            assert_eq!(m.header.stamp_ns, 1_700_000_000_123_456_789);
            assert_eq!(m.header.frame_id, "ft");
            assert_eq!(m.force, [1.5, -2.25, 119.5]);
            assert_eq!(m.torque, [0.1, -0.2, 0.3]);
        }
    }

    #[test]
    fn pose_stamped_both_byte_orders_and_frame_lengths() {
        for le in [true, false] {
            for frame in ["", "w", "world", "base_link_1"] {
                let mut w = Writer::new(le);
                w.header(-1, 999_999_999, frame);
                for v in [0.8, 0.0, 0.6, 0.0, 1.0, 0.0, 0.0] {
                    w.f64(v);
                }
                let m = PoseStamped::decode(&w.done()).unwrap();
                assert_eq!(m.header.stamp_ns, -1);
                assert_eq!(m.header.frame_id, frame);
                assert_eq!(m.position, [0.8, 0.0, 0.6]);
                assert_eq!(m.orientation_xyzw, [0.0, 1.0, 0.0, 0.0]);
            }
        }
    }

    #[test]
    fn float64_multi_array_with_and_without_layout() {
        for le in [true, false] {
            for dims in [0, 1, 2] {
                let mut w = Writer::new(le);
                w.u32(dims);
                for d in 0..dims {
                    w.string(if d == 0 { "axis" } else { "x" });
                    w.u32(3);
                    w.u32(3);
                }
                w.u32(0);
                w.u32(3);
                for v in [2.5, 2.49, 2.01] {
                    w.f64(v);
                }
                let m = Float64MultiArray::decode(&w.done()).unwrap();
                assert_eq!(m.data, vec![2.5, 2.49, 2.01]);
            }
        }
    }

    #[test]
    fn imu_both_byte_orders() {
        for le in [true, false] {
            let mut w = Writer::new(le);
            w.header(5, 6, "imu_link");
            for v in [0.0, 0.0, 0.0, 1.0] {
                w.f64(v);
            }
            for _ in 0..9 {
                w.f64(-1.0);
            }
            for v in [0.01, 0.02, 0.03] {
                w.f64(v);
            }
            for _ in 0..9 {
                w.f64(0.0);
            }
            for v in [0.1, -0.2, 9.81] {
                w.f64(v);
            }
            for _ in 0..9 {
                w.f64(0.0);
            }
            let m = Imu::decode(&w.done()).unwrap();
            assert_eq!(m.header.stamp_ns, 5_000_000_006);
            assert_eq!(m.orientation_xyzw, [0.0, 0.0, 0.0, 1.0]);
            assert_eq!(m.angular_velocity, [0.01, 0.02, 0.03]);
            assert_eq!(m.linear_acceleration, [0.1, -0.2, 9.81]);
        }
    }

    #[test]
    fn string_both_byte_orders() {
        for le in [true, false] {
            let mut w = Writer::new(le);
            w.string("contact_x");
            let m = StringMessage::decode(&w.done()).unwrap();
            assert_eq!(m.data, "contact_x");
        }
    }

    #[test]
    fn malformed_messages_are_errors_that_say_where() {
        // Too short for the encapsulation header.
        let e = StringMessage::decode(&[0, 1]).unwrap_err();
        assert!(e.reason.contains("encapsulation"), "{e}");
        // XCDR2 little endian.
        let e = StringMessage::decode(&[0, 7, 0, 0, 1, 0, 0, 0, 0]).unwrap_err();
        assert!(e.reason.contains("not plain CDR"), "{e}");
        // Truncated wrench: the last double is cut.
        let mut w = Writer::new(true);
        w.header(1, 2, "ft");
        for v in [1.0; 6] {
            w.f64(v);
        }
        let mut data = w.done();
        data.truncate(data.len() - 4);
        let e = WrenchStamped::decode(&data).unwrap_err();
        assert!(e.reason.contains("wrench.torque"), "{e}");
        // A huge sequence count is refused before any allocation.
        let mut w = Writer::new(true);
        w.u32(0);
        w.u32(0);
        w.u32(u32::MAX);
        let e = Float64MultiArray::decode(&w.done()).unwrap_err();
        assert!(e.reason.contains("elements announced"), "{e}");
        // A string without its NUL.
        let data = [0u8, 1, 0, 0, 3, 0, 0, 0, b'a', b'b', b'c'];
        let e = StringMessage::decode(&data).unwrap_err();
        assert!(e.reason.contains("NUL"), "{e}");
        // nanosec out of range.
        let mut w = Writer::new(true);
        w.header(1, 1_000_000_000, "");
        for v in [1.0; 7] {
            w.f64(v);
        }
        let e = PoseStamped::decode(&w.done()).unwrap_err();
        assert!(e.reason.contains("nanosec"), "{e}");
    }

    #[test]
    fn a_message_of_another_type_is_refused() {
        // A PoseStamped is longer than a WrenchStamped: decoding it as one leaves 8 bytes.
        let mut w = Writer::new(true);
        w.header(1, 2, "tool");
        for v in [0.0; 7] {
            w.f64(v);
        }
        let e = WrenchStamped::decode(&w.done()).unwrap_err();
        assert!(e.reason.contains("not a WrenchStamped"), "{e}");
        // A WrenchStamped is too short for an Imu.
        let mut w = Writer::new(true);
        w.header(1, 2, "tool");
        for v in [0.0; 6] {
            w.f64(v);
        }
        assert!(Imu::decode(&w.done()).is_err());
    }
}
