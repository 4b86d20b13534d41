//! `sensor_msgs/msg/PointCloud2` in OMG CDR, as ROS 2 publishes it (rmw_zenoh,
//! zenoh-bridge-ros2dds): a 4-byte encapsulation header (`00 00` big endian or `00 01` little
//! endian, then two option bytes), then the message with every primitive aligned to its size
//! counted from the end of that header.
//!
//! Untrusted bytes: every length is checked against what is left before it is used, and the
//! cloud's geometry (fields inside a point, points inside a row, rows inside the data) is
//! checked before a single point is read, so a truncated or lying message is an error naming
//! what is wrong, never a panic or an outsized allocation.

/// PointField datatypes (sensor_msgs/msg/PointField).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Datatype {
    Int8 = 1,
    Uint8 = 2,
    Int16 = 3,
    Uint16 = 4,
    Int32 = 5,
    Uint32 = 6,
    Float32 = 7,
    Float64 = 8,
}

impl Datatype {
    pub fn from_u8(v: u8) -> Option<Datatype> {
        Some(match v {
            1 => Datatype::Int8,
            2 => Datatype::Uint8,
            3 => Datatype::Int16,
            4 => Datatype::Uint16,
            5 => Datatype::Int32,
            6 => Datatype::Uint32,
            7 => Datatype::Float32,
            8 => Datatype::Float64,
            _ => return None,
        })
    }

    pub fn size(self) -> usize {
        match self {
            Datatype::Int8 | Datatype::Uint8 => 1,
            Datatype::Int16 | Datatype::Uint16 => 2,
            Datatype::Int32 | Datatype::Uint32 | Datatype::Float32 => 4,
            Datatype::Float64 => 8,
        }
    }

    /// One value at the start of `b` (which holds at least `size()` bytes).
    fn read(self, b: &[u8], big_endian: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = b[..$n].try_into().expect("length checked");
                if big_endian {
                    <$t>::from_be_bytes(a) as f64
                } else {
                    <$t>::from_le_bytes(a) as f64
                }
            }};
        }
        match self {
            Datatype::Int8 => b[0] as i8 as f64,
            Datatype::Uint8 => b[0] as f64,
            Datatype::Int16 => get!(i16, 2),
            Datatype::Uint16 => get!(u16, 2),
            Datatype::Int32 => get!(i32, 4),
            Datatype::Uint32 => get!(u32, 4),
            Datatype::Float32 => get!(f32, 4),
            Datatype::Float64 => get!(f64, 8),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct PointField {
    pub name: String,
    pub offset: u32,
    pub datatype: u8,
    pub count: u32,
}

/// A decoded message; `data` borrows nothing, so it outlives the payload.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud2 {
    pub stamp_sec: i32,
    pub stamp_nanosec: u32,
    pub frame_id: String,
    pub height: u32,
    pub width: u32,
    pub fields: Vec<PointField>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    pub data: Vec<u8>,
    pub is_dense: bool,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CdrError {
    #[error("CDR message truncated: {what} needs {need} bytes at offset {at}, {have} left")]
    Truncated {
        what: &'static str,
        at: usize,
        need: usize,
        have: usize,
    },
    #[error("unknown CDR encapsulation {0:#06x} (0x0000 CDR_BE or 0x0001 CDR_LE expected)")]
    Encapsulation(u16),
    #[error("PointCloud2 {0} is not valid UTF-8")]
    Utf8(&'static str),
    #[error("PointCloud2 has {0} fields; at most 64 are accepted")]
    TooManyFields(u32),
    #[error("PointCloud2 field `{name}` has unknown datatype {datatype}")]
    Datatype { name: String, datatype: u8 },
    #[error(
        "PointCloud2 field `{name}` ends at byte {end} of a point, past point_step {point_step}"
    )]
    FieldOutsidePoint {
        name: String,
        end: u64,
        point_step: u32,
    },
    #[error("PointCloud2 row_step {row_step} is less than width {width} × point_step {point_step}")]
    RowStep {
        row_step: u32,
        width: u32,
        point_step: u32,
    },
    #[error("PointCloud2 declares {height} rows of {row_step} bytes, but data holds {len} bytes")]
    DataLength {
        height: u32,
        row_step: u32,
        len: usize,
    },
    #[error("PointCloud2 has no `{0}` field")]
    MissingField(&'static str),
    #[error("PointCloud2 holds {0} points; at most {MAX_POINTS} are accepted")]
    TooManyPoints(u64),
    #[error("PointCloud2 point_step is 0")]
    ZeroPointStep,
    #[error("MultiArray has {0} dimensions; at most 8 are accepted")]
    TooManyDims(u32),
    #[error("MultiArray holds {0} values; at most {MAX_ARRAY_VALUES} are accepted")]
    TooManyValues(u64),
    #[error("MultiArray layout: {0}")]
    Layout(String),
}

/// Largest radar cube a MultiArray may carry, as the detector accepts (antennas × chirps ×
/// samples, the radar config's `MAX_CUBE_SAMPLES`), complex samples counted as two.
pub const MAX_ARRAY_VALUES: u64 = 2 << 26;

/// A decoded `std_msgs/msg/Int16MultiArray` or `Float32MultiArray`.
#[derive(Debug, Clone, PartialEq)]
pub struct MultiArray {
    /// (label, size, stride) of each dimension, outermost first.
    pub dims: Vec<(String, u32, u32)>,
    pub data_offset: u32,
    pub data: ArrayValues,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ArrayValues {
    I16(Vec<i16>),
    F32(Vec<f32>),
}

/// Which MultiArray a payload is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArrayKind {
    Int16,
    Float32,
}

impl ArrayKind {
    /// The kind a ROS 2 type name names (`std_msgs/msg/Int16MultiArray`, …).
    pub fn of_type(name: &str) -> Option<ArrayKind> {
        match name {
            "std_msgs/msg/Int16MultiArray" | "std_msgs/Int16MultiArray" => Some(ArrayKind::Int16),
            "std_msgs/msg/Float32MultiArray" | "std_msgs/Float32MultiArray" => {
                Some(ArrayKind::Float32)
            }
            _ => None,
        }
    }
}

/// Decodes a MultiArray message (CDR, either byte order), its size checked before the data is
/// copied.
pub fn decode_multiarray(b: &[u8], kind: ArrayKind) -> Result<MultiArray, CdrError> {
    let mut r = Reader::after_header(b)?;
    let big = r.big;
    let n_dims = r.u32("layout.dim length")?;
    if n_dims > 8 {
        return Err(CdrError::TooManyDims(n_dims));
    }
    let mut dims = Vec::with_capacity(n_dims as usize);
    for _ in 0..n_dims {
        let label = r.string("dim label")?;
        let size = r.u32("dim size")?;
        let stride = r.u32("dim stride")?;
        dims.push((label, size, stride));
    }
    let data_offset = r.u32("layout.data_offset")?;
    let n = r.u32("data length")? as u64;
    if n > MAX_ARRAY_VALUES {
        return Err(CdrError::TooManyValues(n));
    }
    let n = n as usize;
    let data = match kind {
        ArrayKind::Int16 => {
            r.align(2, "data")?;
            let raw = r.take(n * 2, "data")?;
            ArrayValues::I16(
                raw.chunks_exact(2)
                    .map(|c| {
                        let a = [c[0], c[1]];
                        if big {
                            i16::from_be_bytes(a)
                        } else {
                            i16::from_le_bytes(a)
                        }
                    })
                    .collect(),
            )
        }
        ArrayKind::Float32 => {
            r.align(4, "data")?;
            let raw = r.take(n * 4, "data")?;
            ArrayValues::F32(
                raw.chunks_exact(4)
                    .map(|c| {
                        let a = [c[0], c[1], c[2], c[3]];
                        if big {
                            f32::from_be_bytes(a)
                        } else {
                            f32::from_le_bytes(a)
                        }
                    })
                    .collect(),
            )
        }
    };
    Ok(MultiArray {
        dims,
        data_offset,
        data,
    })
}

/// Encodes an `Int16MultiArray` (little-endian CDR), packed row-major over `dims`
/// ((label, size) outermost first): what a radar driver publishing this convention sends.
pub fn encode_int16_multiarray(dims: &[(&str, u32)], data: &[i16]) -> Vec<u8> {
    let mut b = vec![0x00, 0x01, 0x00, 0x00];
    let align = |b: &mut Vec<u8>, n: usize| {
        while !(b.len() - 4).is_multiple_of(n) {
            b.push(0);
        }
    };
    let u32le = |b: &mut Vec<u8>, v: u32| {
        align(b, 4);
        b.extend_from_slice(&v.to_le_bytes());
    };
    u32le(&mut b, dims.len() as u32);
    let mut stride: u32 = dims.iter().map(|d| d.1).product();
    for (label, size) in dims {
        u32le(&mut b, label.len() as u32 + 1);
        b.extend_from_slice(label.as_bytes());
        b.push(0);
        u32le(&mut b, *size);
        u32le(&mut b, stride);
        stride /= (*size).max(1);
    }
    u32le(&mut b, 0);
    u32le(&mut b, data.len() as u32);
    align(&mut b, 2);
    for v in data {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b
}

impl MultiArray {
    /// The radar cube this array holds, as (antennas, chirps, samples) whatever the order of
    /// its dimensions, which must be labelled `antennas`, `chirps` and `samples` (real
    /// samples), or those and a last `iq` of size 2 (complex: I then Q), with the packed row-
    /// major strides ROS's layout convention gives and no data offset.
    pub fn to_cube_array(&self) -> Result<crate::formats::npy::NpyArray, CdrError> {
        use crate::formats::npy::{NpyArray, NpyData};
        let bad = |m: String| CdrError::Layout(m);
        if self.data_offset != 0 {
            return Err(bad(format!(
                "data_offset {} (0 expected)",
                self.data_offset
            )));
        }
        let labels: Vec<&str> = self.dims.iter().map(|d| d.0.as_str()).collect();
        let complex = labels.last() == Some(&"iq");
        let axes = if complex {
            &self.dims[..self.dims.len() - 1]
        } else {
            &self.dims[..]
        };
        if complex && self.dims.last().map(|d| d.1) != Some(2) {
            return Err(bad("dimension `iq` must have size 2".into()));
        }
        let want = ["antennas", "chirps", "samples"];
        let mut order = [usize::MAX; 3];
        for (i, d) in axes.iter().enumerate() {
            match want.iter().position(|w| *w == d.0) {
                Some(k) if order[k] == usize::MAX => order[k] = i,
                _ => {
                    return Err(bad(format!(
                        "dimensions labelled {labels:?}; `antennas`, `chirps`, `samples` (and a last `iq` for complex) expected"
                    )));
                }
            }
        }
        if axes.len() != 3 || order.contains(&usize::MAX) {
            return Err(bad(format!(
                "dimensions labelled {labels:?}; `antennas`, `chirps`, `samples` (and a last `iq` for complex) expected"
            )));
        }
        // Packed row-major: each stride the product of its own and the inner sizes.
        let mut expect = 1u64;
        for d in self.dims.iter().rev() {
            expect *= d.1 as u64;
            if d.2 as u64 != expect {
                return Err(bad(format!(
                    "dimension `{}` has stride {}, packed row-major needs {expect}",
                    d.0, d.2
                )));
            }
        }
        let len = match &self.data {
            ArrayValues::I16(v) => v.len(),
            ArrayValues::F32(v) => v.len(),
        } as u64;
        if len != expect {
            return Err(bad(format!("{len} values for a layout of {expect}")));
        }
        let sizes: Vec<usize> = axes.iter().map(|d| d.1 as usize).collect();
        let shape = [sizes[order[0]], sizes[order[1]], sizes[order[2]]];
        // ROS's `stride` of a dimension spans it and everything inside it, so one step along
        // dimension k moves by the next dimension's stride (1 past the last).
        let steps: Vec<usize> = (0..3)
            .map(|k| self.dims.get(k + 1).map_or(1, |d| d.2 as usize))
            .collect();
        let index = |a: usize, c: usize, s: usize| {
            let mut pos = [0usize; 3];
            pos[order[0]] = a;
            pos[order[1]] = c;
            pos[order[2]] = s;
            pos[0] * steps[0] + pos[1] * steps[1] + pos[2] * steps[2]
        };
        // Every (antenna, chirp, sample) in the detector's order, as a value index.
        let order_out = (0..shape[0]).flat_map(|a| {
            (0..shape[1]).flat_map(move |c| (0..shape[2]).map(move |s| index(a, c, s)))
        });
        let data = match (&self.data, complex) {
            (ArrayValues::I16(v), false) => NpyData::I16(order_out.map(|i| v[i]).collect()),
            (ArrayValues::F32(v), false) => NpyData::F32(order_out.map(|i| v[i]).collect()),
            (values, true) => {
                let get = |i: usize| match values {
                    ArrayValues::I16(v) => v[i] as f32,
                    ArrayValues::F32(v) => v[i],
                };
                NpyData::C64(
                    order_out
                        .map(|i| rustfft::num_complex::Complex32::new(get(i), get(i + 1)))
                        .collect(),
                )
            }
        };
        Ok(NpyArray {
            shape: shape.to_vec(),
            data,
        })
    }
}

/// More than any LiDAR's scan (an OS1-128 at 2048 columns has 262 144 points).
pub const MAX_POINTS: u64 = 8 << 20;

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
    big: bool,
}

impl<'a> Reader<'a> {
    /// A reader past the 4-byte encapsulation header, in the byte order it names.
    fn after_header(b: &'a [u8]) -> Result<Reader<'a>, CdrError> {
        if b.len() < 4 {
            return Err(CdrError::Truncated {
                what: "encapsulation header",
                at: 0,
                need: 4,
                have: b.len(),
            });
        }
        let big = match u16::from_be_bytes([b[0], b[1]]) {
            0x0000 => true,
            0x0001 => false,
            other => return Err(CdrError::Encapsulation(other)),
        };
        Ok(Reader { b, pos: 4, big })
    }

    fn align(&mut self, n: usize, what: &'static str) -> Result<(), CdrError> {
        // Offsets count from the end of the 4-byte encapsulation header.
        let rel = self.pos - 4;
        let pad = (n - rel % n) % n;
        self.take(pad, what).map(|_| ())
    }

    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], CdrError> {
        let have = self.b.len() - self.pos;
        if n > have {
            return Err(CdrError::Truncated {
                what,
                at: self.pos,
                need: n,
                have,
            });
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn u8(&mut self, what: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(1, what)?[0])
    }

    fn u32(&mut self, what: &'static str) -> Result<u32, CdrError> {
        self.align(4, what)?;
        let a: [u8; 4] = self.take(4, what)?.try_into().expect("4 bytes");
        Ok(if self.big {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        })
    }

    fn string(&mut self, what: &'static str) -> Result<String, CdrError> {
        let n = self.u32(what)? as usize;
        let bytes = self.take(n, what)?;
        // The length counts a terminating NUL; tolerate writers that omit it.
        let bytes = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        String::from_utf8(bytes.to_vec()).map_err(|_| CdrError::Utf8(what))
    }
}

pub fn decode_pointcloud2(b: &[u8]) -> Result<PointCloud2, CdrError> {
    let mut r = Reader::after_header(b)?;
    let stamp_sec = r.u32("header.stamp.sec")? as i32;
    let stamp_nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    let n_fields = r.u32("fields length")?;
    if n_fields > 64 {
        return Err(CdrError::TooManyFields(n_fields));
    }
    let mut fields = Vec::with_capacity(n_fields as usize);
    for _ in 0..n_fields {
        let name = r.string("field name")?;
        let offset = r.u32("field offset")?;
        let datatype = r.u8("field datatype")?;
        let count = r.u32("field count")?;
        fields.push(PointField {
            name,
            offset,
            datatype,
            count,
        });
    }
    let is_bigendian = r.u8("is_bigendian")? != 0;
    let point_step = r.u32("point_step")?;
    let row_step = r.u32("row_step")?;
    let len = r.u32("data length")? as usize;
    let data = r.take(len, "data")?.to_vec();
    let is_dense = r.u8("is_dense")? != 0;
    let msg = PointCloud2 {
        stamp_sec,
        stamp_nanosec,
        frame_id,
        height,
        width,
        fields,
        is_bigendian,
        point_step,
        row_step,
        data,
        is_dense,
    };
    msg.check()?;
    Ok(msg)
}

/// The coordinates (and intensity when present) of every point, by field name.
#[derive(Debug, Clone, PartialEq)]
pub struct Points {
    pub xyz: Vec<[f64; 3]>,
    pub intensity: Option<Vec<f64>>,
}

impl PointCloud2 {
    fn check(&self) -> Result<(), CdrError> {
        for f in &self.fields {
            let dt = Datatype::from_u8(f.datatype).ok_or_else(|| CdrError::Datatype {
                name: f.name.clone(),
                datatype: f.datatype,
            })?;
            let end = f.offset as u64 + dt.size() as u64 * f.count.max(1) as u64;
            if end > self.point_step as u64 {
                return Err(CdrError::FieldOutsidePoint {
                    name: f.name.clone(),
                    end,
                    point_step: self.point_step,
                });
            }
        }
        let points = self.width as u64 * self.height as u64;
        if points > MAX_POINTS {
            return Err(CdrError::TooManyPoints(points));
        }
        if points > 0 && self.point_step == 0 {
            return Err(CdrError::ZeroPointStep);
        }
        if (self.row_step as u64) < self.width as u64 * self.point_step as u64 {
            return Err(CdrError::RowStep {
                row_step: self.row_step,
                width: self.width,
                point_step: self.point_step,
            });
        }
        if self.row_step as u64 * self.height as u64 > self.data.len() as u64 {
            return Err(CdrError::DataLength {
                height: self.height,
                row_step: self.row_step,
                len: self.data.len(),
            });
        }
        Ok(())
    }

    fn field(&self, name: &str) -> Option<(usize, Datatype)> {
        self.fields.iter().find(|f| f.name == name).map(|f| {
            (
                f.offset as usize,
                Datatype::from_u8(f.datatype).expect("checked on decode"),
            )
        })
    }

    /// Reads x, y, z (required) and intensity (optional) of every point; the geometry was
    /// checked on decode, so every read is in bounds.
    pub fn points(&self) -> Result<Points, CdrError> {
        let x = self.field("x").ok_or(CdrError::MissingField("x"))?;
        let y = self.field("y").ok_or(CdrError::MissingField("y"))?;
        let z = self.field("z").ok_or(CdrError::MissingField("z"))?;
        let intensity = self.field("intensity");
        let n = self.width as usize * self.height as usize;
        let mut xyz = Vec::with_capacity(n);
        let mut inten = intensity.map(|_| Vec::with_capacity(n));
        let big = self.is_bigendian;
        for row in 0..self.height as usize {
            let row_start = row * self.row_step as usize;
            for col in 0..self.width as usize {
                let p = &self.data[row_start + col * self.point_step as usize..];
                let get = |(off, dt): (usize, Datatype)| dt.read(&p[off..], big);
                xyz.push([get(x), get(y), get(z)]);
                if let (Some(out), Some(f)) = (inten.as_mut(), intensity) {
                    out.push(get(f));
                }
            }
        }
        Ok(Points {
            xyz,
            intensity: inten,
        })
    }
}

/// Encodes a message (for tests and the simulator's publishers); `big_endian` picks CDR_BE.
pub fn encode_pointcloud2(m: &PointCloud2, big_endian: bool) -> Vec<u8> {
    struct W {
        b: Vec<u8>,
        big: bool,
    }
    impl W {
        fn align(&mut self, n: usize) {
            while !(self.b.len() - 4).is_multiple_of(n) {
                self.b.push(0);
            }
        }
        fn u32(&mut self, v: u32) {
            self.align(4);
            let a = if self.big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            };
            self.b.extend_from_slice(&a);
        }
        fn string(&mut self, s: &str) {
            self.u32(s.len() as u32 + 1);
            self.b.extend_from_slice(s.as_bytes());
            self.b.push(0);
        }
    }
    let mut w = W {
        b: vec![0, if big_endian { 0 } else { 1 }, 0, 0],
        big: big_endian,
    };
    w.u32(m.stamp_sec as u32);
    w.u32(m.stamp_nanosec);
    w.string(&m.frame_id);
    w.u32(m.height);
    w.u32(m.width);
    w.u32(m.fields.len() as u32);
    for f in &m.fields {
        w.string(&f.name);
        w.u32(f.offset);
        w.b.push(f.datatype);
        w.u32(f.count);
    }
    w.b.push(m.is_bigendian as u8);
    w.u32(m.point_step);
    w.u32(m.row_step);
    w.u32(m.data.len() as u32);
    w.b.extend_from_slice(&m.data);
    w.b.push(m.is_dense as u8);
    w.b
}

/// A dense (height 1) cloud of float32 x, y, z[, intensity] with the given point layout
/// (`point_step` ≥ 12, or 16 with intensity), for tests and the simulator.
pub fn cloud_message(
    xyz: &[[f64; 3]],
    intensity: Option<&[f64]>,
    point_step: u32,
    big_endian_points: bool,
) -> PointCloud2 {
    let mut fields: Vec<PointField> = ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(k, n)| PointField {
            name: n.to_string(),
            offset: 4 * k as u32,
            datatype: Datatype::Float32 as u8,
            count: 1,
        })
        .collect();
    if intensity.is_some() {
        fields.push(PointField {
            name: "intensity".into(),
            offset: 12,
            datatype: Datatype::Float32 as u8,
            count: 1,
        });
    }
    let mut data = vec![0u8; xyz.len() * point_step as usize];
    for (k, p) in xyz.iter().enumerate() {
        let base = k * point_step as usize;
        let mut put = |off: usize, v: f64| {
            let b = if big_endian_points {
                (v as f32).to_be_bytes()
            } else {
                (v as f32).to_le_bytes()
            };
            data[base + off..base + off + 4].copy_from_slice(&b);
        };
        put(0, p[0]);
        put(4, p[1]);
        put(8, p[2]);
        if let Some(i) = intensity {
            put(12, i[k]);
        }
    }
    PointCloud2 {
        stamp_sec: 0,
        stamp_nanosec: 0,
        frame_id: "lidar".into(),
        height: 1,
        width: xyz.len() as u32,
        fields,
        is_bigendian: big_endian_points,
        point_step,
        row_step: point_step * xyz.len() as u32,
        data,
        is_dense: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_multiarray_cube_reads_in_any_dimension_order() {
        // (samples, antennas, chirps) = (3, 2, 2); value = 100·antenna + 10·chirp + sample.
        let dims = [("samples", 3u32), ("antennas", 2), ("chirps", 2)];
        let mut data = Vec::new();
        for s in 0..3i16 {
            for a in 0..2i16 {
                for c in 0..2i16 {
                    data.push(100 * a + 10 * c + s);
                }
            }
        }
        let b = encode_int16_multiarray(&dims, &data);
        let m = decode_multiarray(&b, ArrayKind::Int16).unwrap();
        assert_eq!(m.dims[0], ("samples".to_string(), 3, 12));
        let cube = m.to_cube_array().unwrap();
        assert_eq!(cube.shape, vec![2, 2, 3]);
        let crate::formats::npy::NpyData::I16(v) = cube.data else {
            panic!("int16 expected")
        };
        for a in 0..2 {
            for c in 0..2 {
                for s in 0..3 {
                    assert_eq!(v[(a * 2 + c) * 3 + s], (100 * a + 10 * c + s) as i16);
                }
            }
        }
        for cut in [0, 3, 7, b.len() - 1] {
            assert!(
                decode_multiarray(&b[..cut], ArrayKind::Int16).is_err(),
                "{cut}"
            );
        }
        let wrong = encode_int16_multiarray(&[("x", 2), ("chirps", 2), ("samples", 3)], &data);
        let e = decode_multiarray(&wrong, ArrayKind::Int16)
            .unwrap()
            .to_cube_array()
            .unwrap_err()
            .to_string();
        assert!(e.contains("antennas"), "{e}");
        let short = encode_int16_multiarray(&dims, &data[..11]);
        let e = decode_multiarray(&short, ArrayKind::Int16)
            .unwrap()
            .to_cube_array()
            .unwrap_err()
            .to_string();
        assert!(e.contains("11 values"), "{e}");
    }

    #[test]
    fn round_trips_in_both_endiannesses_with_padding() {
        let xyz = [[1.0, -2.0, 0.5], [f64::NAN, 0.0, 0.0], [3.25, 4.5, -1.0]];
        let inten = [10.0, 20.0, 30.0];
        for cdr_big in [false, true] {
            for points_big in [false, true] {
                let m = cloud_message(&xyz, Some(&inten), 32, points_big);
                let bytes = encode_pointcloud2(&m, cdr_big);
                let d = decode_pointcloud2(&bytes).unwrap();
                assert_eq!(d, m);
                let p = d.points().unwrap();
                assert_eq!(p.xyz[0], [1.0, -2.0, 0.5]);
                assert!(p.xyz[1][0].is_nan());
                assert_eq!(p.intensity.unwrap(), inten);
            }
        }
    }

    #[test]
    fn fields_are_found_by_name_at_any_offset_and_type() {
        // Out of order and of mixed types: x int16 at 0, z uint8 at 2, y float64 at 8.
        let fields = vec![
            PointField {
                name: "y".into(),
                offset: 8,
                datatype: Datatype::Float64 as u8,
                count: 1,
            },
            PointField {
                name: "x".into(),
                offset: 0,
                datatype: Datatype::Int16 as u8,
                count: 1,
            },
            PointField {
                name: "z".into(),
                offset: 2,
                datatype: Datatype::Uint8 as u8,
                count: 1,
            },
        ];
        let mut data = vec![0u8; 16];
        data[0..2].copy_from_slice(&(-7i16).to_le_bytes());
        data[2] = 200;
        data[8..16].copy_from_slice(&0.125f64.to_le_bytes());
        let m = PointCloud2 {
            stamp_sec: 1,
            stamp_nanosec: 2,
            frame_id: "os_sensor".into(),
            height: 1,
            width: 1,
            fields,
            is_bigendian: false,
            point_step: 16,
            row_step: 16,
            data,
            is_dense: true,
        };
        let d = decode_pointcloud2(&encode_pointcloud2(&m, false)).unwrap();
        assert_eq!(d.points().unwrap().xyz, vec![[-7.0, 0.125, 200.0]]);
        assert_eq!(d.points().unwrap().intensity, None);
    }

    #[test]
    fn lying_geometry_is_refused_before_any_point_is_read() {
        let xyz = vec![[1.0, 2.0, 3.0]; 10];
        let good = cloud_message(&xyz, None, 16, false);
        let mut m = good.clone();
        m.row_step = 100;
        assert!(matches!(
            decode_pointcloud2(&encode_pointcloud2(&m, false)),
            Err(CdrError::RowStep { .. })
        ));
        let mut m = good.clone();
        m.height = 2;
        assert!(matches!(
            decode_pointcloud2(&encode_pointcloud2(&m, false)),
            Err(CdrError::DataLength { .. })
        ));
        let mut m = good.clone();
        m.point_step = 8;
        m.row_step = 80;
        assert!(matches!(
            decode_pointcloud2(&encode_pointcloud2(&m, false)),
            Err(CdrError::FieldOutsidePoint { .. })
        ));
        let mut m = good.clone();
        m.fields[2].datatype = 9;
        assert!(matches!(
            decode_pointcloud2(&encode_pointcloud2(&m, false)),
            Err(CdrError::Datatype { .. })
        ));
        let mut m = good.clone();
        m.fields.remove(1);
        let d = decode_pointcloud2(&encode_pointcloud2(&m, false)).unwrap();
        assert_eq!(d.points(), Err(CdrError::MissingField("y")));
        let bytes = encode_pointcloud2(&good, false);
        for cut in [0, 3, 7, 20, bytes.len() - 1] {
            assert!(
                matches!(
                    decode_pointcloud2(&bytes[..cut]),
                    Err(CdrError::Truncated { .. })
                ),
                "cut at {cut}"
            );
        }
        let mut bad = bytes.clone();
        bad[1] = 7;
        assert_eq!(
            decode_pointcloud2(&bad),
            Err(CdrError::Encapsulation(0x0007))
        );
    }
}
