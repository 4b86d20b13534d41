//! PCD v0.7 point clouds (ascii, binary, binary_compressed), read by field name at any
//! position, with any `COUNT`, padding fields and `VIEWPOINT`. Bodies are untrusted: every
//! length is checked before use.

use std::fmt::Write as _;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PcdError {
    #[error("PCD header: {0}")]
    Header(String),
    #[error("PCD field '{0}' is missing (x, y and z are required)")]
    MissingField(String),
    #[error("PCD data truncated: {0}")]
    Truncated(String),
    #[error("PCD ascii data, line {line}: {detail}")]
    Ascii { line: usize, detail: String },
    #[error("PCD binary_compressed data is corrupt: {0}")]
    Compressed(String),
    #[error("PCD declares {points} points, more than the {limit} allowed")]
    TooLarge { points: u64, limit: usize },
}

/// Points decoded from a PCD file: xyz and, when present, intensity.
#[derive(Debug, Clone, PartialEq)]
pub struct PcdCloud {
    pub xyz: Vec<[f64; 3]>,
    pub intensity: Option<Vec<f64>>,
    /// tx ty tz qw qx qy qz, as declared (identity when absent).
    pub viewpoint: [f64; 7],
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Ascii,
    Binary,
    BinaryCompressed,
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    kind: u8,
    count: usize,
}

pub const MAX_POINTS: usize = 50_000_000;

/// What a file may make the reader allocate, checked from its header before any of it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    pub max_points: usize,
    /// Bytes a binary_compressed block may declare it expands to.
    pub max_decompressed_bytes: usize,
}

impl Default for ReadLimits {
    fn default() -> Self {
        ReadLimits {
            max_points: MAX_POINTS,
            max_decompressed_bytes: 2 << 30,
        }
    }
}

/// An LZF stream yields at most 88 bytes per input byte (a 3-byte back-reference copies 264).
const LZF_MAX_RATIO: usize = 88;

pub fn read(bytes: &[u8]) -> Result<PcdCloud, PcdError> {
    read_with_limits(bytes, ReadLimits::default())
}

pub fn read_with_limits(bytes: &[u8], limits: ReadLimits) -> Result<PcdCloud, PcdError> {
    let (h, pos) = Header::parse(bytes)?;
    let fields = h.fields()?;
    let n = h.point_count()?;
    if n > limits.max_points {
        return Err(PcdError::TooLarge {
            points: n as u64,
            limit: limits.max_points,
        });
    }
    let find = |name: &str| fields.iter().position(|f| f.name == name);
    let ix = find("x").ok_or_else(|| PcdError::MissingField("x".into()))?;
    let iy = find("y").ok_or_else(|| PcdError::MissingField("y".into()))?;
    let iz = find("z").ok_or_else(|| PcdError::MissingField("z".into()))?;
    let ii = find("intensity");
    let wanted: Vec<usize> = [ix, iy, iz].into_iter().chain(ii).collect();
    let data = &bytes[pos..];
    let columns: Vec<Vec<f64>> = match h.encoding {
        Encoding::Ascii => read_ascii(data, &fields, n, &[ix, iy, iz], ii)?,
        Encoding::Binary => read_binary(data, &fields, n, &wanted)?,
        Encoding::BinaryCompressed => read_compressed(data, &fields, n, &wanted, limits)?,
    };
    let xyz = (0..n)
        .map(|p| [columns[0][p], columns[1][p], columns[2][p]])
        .collect();
    Ok(PcdCloud {
        xyz,
        intensity: columns.get(3).cloned(),
        viewpoint: h.viewpoint,
    })
}

/// The header lines as written, before they are checked against each other.
struct Header {
    names: Vec<String>,
    sizes: Option<Vec<usize>>,
    types: Option<Vec<u8>>,
    counts: Option<Vec<usize>>,
    width: Option<usize>,
    height: Option<usize>,
    points: Option<usize>,
    viewpoint: [f64; 7],
    encoding: Encoding,
}

impl Header {
    /// Reads the header up to its DATA line (at most 64 KiB); returns it and where the data
    /// starts.
    fn parse(bytes: &[u8]) -> Result<(Header, usize), PcdError> {
        let mut pos = 0;
        let mut h = Header {
            names: Vec::new(),
            sizes: None,
            types: None,
            counts: None,
            width: None,
            height: None,
            points: None,
            viewpoint: [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            encoding: Encoding::Ascii,
        };
        loop {
            if pos >= bytes.len() {
                return Err(PcdError::Header("ended before the DATA line".into()));
            }
            if pos > 1 << 16 {
                return Err(PcdError::Header("longer than 64 KiB".into()));
            }
            let end = bytes[pos..]
                .iter()
                .position(|&b| b == b'\n')
                .map_or(bytes.len(), |e| pos + e);
            let line = std::str::from_utf8(&bytes[pos..end])
                .map_err(|_| PcdError::Header("not text".into()))?
                .trim();
            pos = (end + 1).min(bytes.len());
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let mut parts = line.split_whitespace();
            let key = parts.next().unwrap_or("").to_ascii_uppercase();
            let vals: Vec<&str> = parts.collect();
            let ints = |what: &str| -> Result<Vec<usize>, PcdError> {
                vals.iter()
                    .map(|v| {
                        v.parse::<usize>().map_err(|_| {
                            PcdError::Header(format!("{what} value '{v}' is not a count"))
                        })
                    })
                    .collect()
            };
            match key.as_str() {
                "VERSION" => {}
                "FIELDS" | "COLUMNS" => h.names = vals.iter().map(|n| n.to_string()).collect(),
                "SIZE" => h.sizes = Some(ints("SIZE")?),
                "TYPE" => {
                    h.types = Some(
                        vals.iter()
                            .map(|v| {
                                v.as_bytes()
                                    .first()
                                    .copied()
                                    .unwrap_or(b'?')
                                    .to_ascii_uppercase()
                            })
                            .collect::<Vec<u8>>(),
                    )
                }
                "COUNT" => h.counts = Some(ints("COUNT")?),
                "WIDTH" => {
                    h.width = Some(
                        ints("WIDTH")?
                            .first()
                            .copied()
                            .ok_or_else(|| PcdError::Header("WIDTH needs a value".into()))?,
                    )
                }
                "HEIGHT" => {
                    h.height = Some(
                        ints("HEIGHT")?
                            .first()
                            .copied()
                            .ok_or_else(|| PcdError::Header("HEIGHT needs a value".into()))?,
                    )
                }
                "POINTS" => {
                    h.points = Some(
                        ints("POINTS")?
                            .first()
                            .copied()
                            .ok_or_else(|| PcdError::Header("POINTS needs a value".into()))?,
                    )
                }
                "VIEWPOINT" => {
                    if vals.len() != 7 {
                        return Err(PcdError::Header("VIEWPOINT needs 7 numbers".into()));
                    }
                    for (v, s) in h.viewpoint.iter_mut().zip(&vals) {
                        *v = s.parse().map_err(|_| {
                            PcdError::Header(format!("VIEWPOINT value '{s}' is not a number"))
                        })?;
                    }
                }
                "DATA" => {
                    h.encoding = match vals.first().map(|s| s.to_ascii_lowercase()).as_deref() {
                        Some("ascii") => Encoding::Ascii,
                        Some("binary") => Encoding::Binary,
                        Some("binary_compressed") => Encoding::BinaryCompressed,
                        other => {
                            return Err(PcdError::Header(format!(
                                "unknown DATA encoding {other:?}"
                            )));
                        }
                    };
                    return Ok((h, pos));
                }
                other => return Err(PcdError::Header(format!("unknown line '{other}'"))),
            }
        }
    }

    /// The fields with their sizes, types and counts, each a kind this reader decodes.
    fn fields(&self) -> Result<Vec<Field>, PcdError> {
        if self.names.is_empty() {
            return Err(PcdError::Header("no FIELDS line".into()));
        }
        let sizes = self
            .sizes
            .clone()
            .ok_or_else(|| PcdError::Header("no SIZE line".into()))?;
        let types = self
            .types
            .clone()
            .ok_or_else(|| PcdError::Header("no TYPE line".into()))?;
        let counts = self
            .counts
            .clone()
            .unwrap_or_else(|| vec![1; self.names.len()]);
        if sizes.len() != self.names.len()
            || types.len() != self.names.len()
            || counts.len() != self.names.len()
        {
            return Err(PcdError::Header(format!(
                "{} FIELDS but {} SIZE, {} TYPE, {} COUNT entries",
                self.names.len(),
                sizes.len(),
                types.len(),
                counts.len()
            )));
        }
        let mut fields = Vec::with_capacity(self.names.len());
        for (i, name) in self.names.iter().enumerate() {
            let f = Field {
                name: name.clone(),
                size: sizes[i],
                kind: types[i],
                count: counts[i],
            };
            let ok = match f.kind {
                b'F' => matches!(f.size, 4 | 8),
                b'I' | b'U' => matches!(f.size, 1 | 2 | 4 | 8),
                _ => false,
            };
            if !ok || f.count == 0 || f.count > 4096 {
                return Err(PcdError::Header(format!(
                    "field '{}' has unsupported TYPE {} SIZE {} COUNT {}",
                    f.name, f.kind as char, f.size, f.count
                )));
            }
            fields.push(f);
        }
        Ok(fields)
    }

    /// POINTS, or WIDTH × HEIGHT, which must agree when both are given.
    fn point_count(&self) -> Result<usize, PcdError> {
        let n = match (self.points, self.width, self.height) {
            (Some(p), _, _) => p,
            (None, Some(w), Some(h)) => w
                .checked_mul(h)
                .ok_or_else(|| PcdError::Header("WIDTH × HEIGHT overflows".into()))?,
            _ => {
                return Err(PcdError::Header(
                    "neither POINTS nor WIDTH and HEIGHT".into(),
                ));
            }
        };
        if let (Some(w), Some(h)) = (self.width, self.height)
            && w.checked_mul(h) != Some(n)
        {
            return Err(PcdError::Header(format!(
                "WIDTH × HEIGHT = {w} × {h} disagrees with POINTS {n}"
            )));
        }
        Ok(n)
    }
}

/// `DATA binary`: point after point, each field's values in turn.
fn read_binary(
    data: &[u8],
    fields: &[Field],
    n: usize,
    wanted: &[usize],
) -> Result<Vec<Vec<f64>>, PcdError> {
    let step: usize = fields.iter().map(|f| f.size * f.count).sum();
    let need = step
        .checked_mul(n)
        .ok_or_else(|| PcdError::Truncated("size overflows".into()))?;
    if data.len() < need {
        return Err(PcdError::Truncated(format!(
            "{} bytes for {n} points of {step} bytes",
            data.len()
        )));
    }
    let offsets = field_offsets(fields);
    let pick = |fi: usize| -> Vec<f64> {
        (0..n)
            .map(|p| decode(&data[p * step + offsets[fi]..], &fields[fi]))
            .collect()
    };
    Ok(wanted.iter().map(|&i| pick(i)).collect())
}

/// `DATA binary_compressed`: the two sizes, then one LZF block of every field's values for all
/// points, field after field; the declared expansion is checked against the points, the limit
/// and what LZF can yield before anything is decompressed.
fn read_compressed(
    data: &[u8],
    fields: &[Field],
    n: usize,
    wanted: &[usize],
    limits: ReadLimits,
) -> Result<Vec<Vec<f64>>, PcdError> {
    if data.len() < 8 {
        return Err(PcdError::Truncated(
            "missing the compressed/uncompressed sizes".into(),
        ));
    }
    let csize = u32::from_le_bytes(data[0..4].try_into().expect("4 bytes")) as usize;
    let usize_ = u32::from_le_bytes(data[4..8].try_into().expect("4 bytes")) as usize;
    let step: usize = fields.iter().map(|f| f.size * f.count).sum();
    let need = step
        .checked_mul(n)
        .ok_or_else(|| PcdError::Truncated("size overflows".into()))?;
    if usize_ != need {
        return Err(PcdError::Compressed(format!(
            "uncompressed size {usize_} but {n} points need {need}"
        )));
    }
    if usize_ > limits.max_decompressed_bytes {
        return Err(PcdError::Compressed(format!(
            "the block expands to {usize_} bytes, more than the {} allowed",
            limits.max_decompressed_bytes
        )));
    }
    if usize_ > csize.saturating_mul(LZF_MAX_RATIO).saturating_add(32) {
        return Err(PcdError::Compressed(format!(
            "{csize} compressed bytes cannot expand to the {usize_} declared"
        )));
    }
    if data.len() < 8 + csize {
        return Err(PcdError::Truncated(format!(
            "compressed block of {csize} bytes, {} present",
            data.len() - 8
        )));
    }
    let raw = lzf_decompress(&data[8..8 + csize], usize_)?;
    // Column-major: every field's values for all points, one field after another.
    let mut starts = Vec::with_capacity(fields.len());
    let mut off = 0;
    for f in fields {
        starts.push(off);
        off += f.size * f.count * n;
    }
    let pick = |fi: usize| -> Vec<f64> {
        let f = &fields[fi];
        (0..n)
            .map(|p| decode(&raw[starts[fi] + p * f.size * f.count..], f))
            .collect()
    };
    Ok(wanted.iter().map(|&i| pick(i)).collect())
}

fn field_offsets(fields: &[Field]) -> Vec<usize> {
    let mut off = 0;
    fields
        .iter()
        .map(|f| {
            let o = off;
            off += f.size * f.count;
            o
        })
        .collect()
}

fn decode(b: &[u8], f: &Field) -> f64 {
    macro_rules! le {
        ($t:ty, $n:expr) => {
            <$t>::from_le_bytes(b[..$n].try_into().expect("checked length")) as f64
        };
    }
    match (f.kind, f.size) {
        (b'F', 4) => le!(f32, 4),
        (b'F', 8) => le!(f64, 8),
        (b'I', 1) => le!(i8, 1),
        (b'I', 2) => le!(i16, 2),
        (b'I', 4) => le!(i32, 4),
        (b'I', 8) => le!(i64, 8),
        (b'U', 1) => le!(u8, 1),
        (b'U', 2) => le!(u16, 2),
        (b'U', 4) => le!(u32, 4),
        (b'U', 8) => le!(u64, 8),
        _ => f64::NAN,
    }
}

fn read_ascii(
    data: &[u8],
    fields: &[Field],
    n: usize,
    xyz: &[usize; 3],
    ii: Option<usize>,
) -> Result<Vec<Vec<f64>>, PcdError> {
    let text = std::str::from_utf8(data).map_err(|_| PcdError::Ascii {
        line: 0,
        detail: "not text".into(),
    })?;
    let mut starts = Vec::new();
    let mut off = 0;
    for f in fields {
        starts.push(off);
        off += f.count;
    }
    let per_point = off;
    let wanted: Vec<usize> = xyz.iter().copied().chain(ii).collect();
    let mut cols = vec![Vec::with_capacity(n); wanted.len()];
    let mut count = 0;
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if count == n {
            break;
        }
        let vals: Vec<&str> = line.split_whitespace().collect();
        if vals.len() != per_point {
            return Err(PcdError::Ascii {
                line: ln + 1,
                detail: format!("{} values, {per_point} expected", vals.len()),
            });
        }
        for (c, &fi) in wanted.iter().enumerate() {
            let s = vals[starts[fi]];
            let v = s.parse::<f64>().map_err(|_| PcdError::Ascii {
                line: ln + 1,
                detail: format!("'{s}' is not a number"),
            })?;
            // The value the declared type holds, as PCL reads it: a writer printing more digits
            // than a float32 has (pypcd4 prints ten) means the float32 nearest them.
            let f = &fields[fi];
            cols[c].push(if f.kind == b'F' && f.size == 4 {
                f64::from(v as f32)
            } else {
                v
            });
        }
        count += 1;
    }
    if count < n {
        return Err(PcdError::Truncated(format!("{count} ascii points of {n}")));
    }
    Ok(cols)
}

/// The bytes a binary_compressed file's block declares it expands to, read off the header
/// without decoding anything: a caller's memory budget can count them before the work starts.
/// `None` for other encodings or a header that does not say.
pub fn declared_expansion(bytes: &[u8]) -> Option<usize> {
    let head = &bytes[..bytes.len().min(1 << 16)];
    let mut pos = 0;
    while pos < head.len() {
        let end = head[pos..].iter().position(|&b| b == b'\n')? + pos;
        let line = std::str::from_utf8(&head[pos..end]).ok()?.trim();
        if let Some(rest) = line.strip_prefix("DATA") {
            if !rest.trim().eq_ignore_ascii_case("binary_compressed") {
                return None;
            }
            let sizes = bytes.get(end + 1..end + 9)?;
            return Some(u32::from_le_bytes(sizes[4..8].try_into().ok()?) as usize);
        }
        pos = end + 1;
    }
    None
}

/// LZF decompression (liblzf's format, as PCL writes it), bounded by `expected` output bytes.
pub fn lzf_decompress(input: &[u8], expected: usize) -> Result<Vec<u8>, PcdError> {
    let mut out = Vec::with_capacity(expected);
    let mut ip = 0;
    let err = |s: &str| PcdError::Compressed(s.to_string());
    while ip < input.len() {
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            let len = ctrl + 1;
            if ip + len > input.len() {
                return Err(err("literal run past the end of the input"));
            }
            if out.len() + len > expected {
                return Err(err("output larger than declared"));
            }
            out.extend_from_slice(&input[ip..ip + len]);
            ip += len;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                let b = *input
                    .get(ip)
                    .ok_or_else(|| err("back-reference length past the end"))?;
                len += b as usize;
                ip += 1;
            }
            len += 2;
            let lo = *input
                .get(ip)
                .ok_or_else(|| err("back-reference offset past the end"))?
                as usize;
            ip += 1;
            let back = ((ctrl & 0x1f) << 8) + lo + 1;
            if back > out.len() {
                return Err(err("back-reference before the start of the output"));
            }
            if out.len() + len > expected {
                return Err(err("output larger than declared"));
            }
            let start = out.len() - back;
            for k in 0..len {
                let b = out[start + k];
                out.push(b);
            }
        }
    }
    if out.len() != expected {
        return Err(err(&format!(
            "{} bytes decompressed, {expected} declared",
            out.len()
        )));
    }
    Ok(out)
}

/// LZF compression (liblzf's format): each position's next three bytes are hashed, and a
/// match with the last position of the same hash within 8 KiB becomes a back-reference of up
/// to 264 bytes; the rest goes out as literal runs of at most 32.
pub fn lzf_compress(input: &[u8]) -> Vec<u8> {
    const HASH_BITS: u32 = 14;
    const MAX_OFFSET: usize = 1 << 13;
    const MAX_MATCH: usize = (1 << 8) + (1 << 3);
    let hash = |i: usize| -> usize {
        let v = u32::from(input[i]) << 16 | u32::from(input[i + 1]) << 8 | u32::from(input[i + 2]);
        (v.wrapping_mul(2_654_435_761) >> (32 - HASH_BITS)) as usize
    };
    let literals = |out: &mut Vec<u8>, run: &[u8]| {
        for chunk in run.chunks(32) {
            out.push((chunk.len() - 1) as u8);
            out.extend_from_slice(chunk);
        }
    };
    let n = input.len();
    let mut out = Vec::with_capacity(n + n / 32 + 1);
    let mut last = vec![usize::MAX; 1 << HASH_BITS];
    let (mut i, mut pending) = (0, 0);
    while i + 2 < n {
        let h = hash(i);
        let r = last[h];
        last[h] = i;
        if r == usize::MAX || i - r > MAX_OFFSET || input[r..r + 3] != input[i..i + 3] {
            i += 1;
            continue;
        }
        let most = MAX_MATCH.min(n - i);
        let mut len = 3;
        while len < most && input[r + len] == input[i + len] {
            len += 1;
        }
        literals(&mut out, &input[pending..i]);
        let (offset, extra) = (i - r - 1, len - 2);
        let high = (offset >> 8) as u8;
        if extra < 7 {
            out.push((extra as u8) << 5 | high);
        } else {
            out.push(7 << 5 | high);
            out.push((extra - 7) as u8);
        }
        out.push(offset as u8);
        for k in i + 1..(i + len).min(n.saturating_sub(2)) {
            last[hash(k)] = k;
        }
        i += len;
        pending = i;
    }
    literals(&mut out, &input[pending..]);
    out
}

/// Writes x y z intensity (float32) in the given encoding.
pub fn write(xyz: &[[f64; 3]], intensity: Option<&[f64]>, encoding: Encoding) -> Vec<u8> {
    let n = xyz.len();
    let with_i = intensity.is_some();
    let mut h = String::from("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n");
    let _ = writeln!(h, "FIELDS x y z{}", if with_i { " intensity" } else { "" });
    let _ = writeln!(h, "SIZE 4 4 4{}", if with_i { " 4" } else { "" });
    let _ = writeln!(h, "TYPE F F F{}", if with_i { " F" } else { "" });
    let _ = writeln!(h, "COUNT 1 1 1{}", if with_i { " 1" } else { "" });
    let _ = writeln!(
        h,
        "WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}"
    );
    let value = |p: usize, f: usize| -> f32 {
        if f < 3 {
            xyz[p][f] as f32
        } else {
            intensity.map_or(0.0, |i| i[p] as f32)
        }
    };
    let nf = if with_i { 4 } else { 3 };
    match encoding {
        Encoding::Ascii => {
            h.push_str("DATA ascii\n");
            for p in 0..n {
                let line: Vec<String> = (0..nf).map(|f| format!("{}", value(p, f))).collect();
                h.push_str(&line.join(" "));
                h.push('\n');
            }
            h.into_bytes()
        }
        Encoding::Binary => {
            h.push_str("DATA binary\n");
            let mut out = h.into_bytes();
            for p in 0..n {
                for f in 0..nf {
                    out.extend_from_slice(&value(p, f).to_le_bytes());
                }
            }
            out
        }
        Encoding::BinaryCompressed => {
            h.push_str("DATA binary_compressed\n");
            let mut raw = Vec::with_capacity(n * nf * 4);
            for f in 0..nf {
                for p in 0..n {
                    raw.extend_from_slice(&value(p, f).to_le_bytes());
                }
            }
            let c = lzf_compress(&raw);
            let mut out = h.into_bytes();
            out.extend_from_slice(&(c.len() as u32).to_le_bytes());
            out.extend_from_slice(&(raw.len() as u32).to_le_bytes());
            out.extend_from_slice(&c);
            out
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> Vec<[f64; 3]> {
        vec![[1.0, 2.0, 3.0], [-4.5, 0.25, 1.0], [7.0, -8.0, 0.5]]
    }

    #[test]
    fn round_trips_all_encodings() {
        let i = [10.0, 20.0, 30.0];
        for enc in [
            Encoding::Ascii,
            Encoding::Binary,
            Encoding::BinaryCompressed,
        ] {
            let c = read(&write(&cloud(), Some(&i), enc)).unwrap();
            assert_eq!(c.xyz, cloud(), "{enc:?}");
            assert_eq!(c.intensity.unwrap(), i.to_vec());
        }
    }

    #[test]
    fn any_field_order_count_and_padding() {
        // Fields: intensity (u16), padding "_" of 3 bytes, z, x, y as f64, a 3-count normal.
        let mut b = b"VERSION .7\nFIELDS intensity _ z x y normal\nSIZE 2 1 8 8 8 4\nTYPE U U F F F F\nCOUNT 1 3 1 1 1 3\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 1 2 3 1 0 0 0\nPOINTS 2\nDATA binary\n".to_vec();
        for (k, p) in cloud().iter().take(2).enumerate() {
            b.extend_from_slice(&(100u16 + k as u16).to_le_bytes());
            b.extend_from_slice(&[0, 0, 0]);
            b.extend_from_slice(&p[2].to_le_bytes());
            b.extend_from_slice(&p[0].to_le_bytes());
            b.extend_from_slice(&p[1].to_le_bytes());
            b.extend_from_slice(&[0u8; 12]);
        }
        let c = read(&b).unwrap();
        assert_eq!(c.xyz, cloud()[..2].to_vec());
        assert_eq!(c.intensity.unwrap(), vec![100.0, 101.0]);
        assert_eq!(c.viewpoint[..3], [1.0, 2.0, 3.0]);
    }

    #[test]
    fn lzf_compression_round_trips_and_compresses() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let random: Vec<u8> = (0..20_000).map(|_| rng.random()).collect();
        let runs: Vec<u8> = (0..20_000).map(|i| (i / 700) as u8).collect();
        let periodic: Vec<u8> = (0..20_000).map(|i| (i % 37) as u8).collect();
        // A scan as binary_compressed lays it out: each field's float32s in a row.
        let scan: Vec<u8> = (0..3)
            .flat_map(|f| {
                (0..5000).flat_map(move |p| {
                    let v = (p as f32 * 0.01).sin() * 10.0 + f as f32;
                    ((v * 200.0).round() / 200.0).to_le_bytes()
                })
            })
            .collect();
        for (name, data) in [
            ("empty", vec![]),
            ("one byte", vec![9]),
            ("two bytes", vec![9, 9]),
            ("zeros", vec![0; 10_000]),
            ("random", random.clone()),
            ("runs", runs),
            ("periodic", periodic.clone()),
            ("scan", scan.clone()),
        ] {
            let c = lzf_compress(&data);
            assert_eq!(lzf_decompress(&c, data.len()).unwrap(), data, "{name}");
        }
        // Incompressible data grows by a control byte per 32; repeats shrink.
        assert!(lzf_compress(&random).len() <= random.len() + random.len() / 32 + 1);
        assert!(lzf_compress(&vec![0; 10_000]).len() < 200);
        assert!(lzf_compress(&periodic).len() < periodic.len() / 20);
    }

    #[test]
    fn lzf_back_references_decode() {
        // "abcabcabcabc": literal "abc" then a back-reference of length 9 at distance 3.
        let stream = [2u8, b'a', b'b', b'c', (7 << 5) as u8, 0, 2];
        assert_eq!(lzf_decompress(&stream, 12).unwrap(), b"abcabcabcabc");
        assert!(lzf_decompress(&stream, 11).is_err());
        assert!(lzf_decompress(&[0x20, 0x05], 4).is_err());
    }

    #[test]
    fn malformed_files_are_typed_errors() {
        let good = write(&cloud(), None, Encoding::Binary);
        assert!(matches!(
            read(&good[..good.len() - 5]),
            Err(PcdError::Truncated(_))
        ));
        let text = String::from_utf8(write(&cloud(), None, Encoding::Ascii)).unwrap();
        assert!(
            matches!(read(text.replace("FIELDS x y z", "FIELDS a y z").as_bytes()), Err(PcdError::MissingField(f)) if f == "x")
        );
        assert!(matches!(
            read(text.replace("SIZE 4 4 4", "SIZE 4 4").as_bytes()),
            Err(PcdError::Header(_))
        ));
        assert!(matches!(
            read(text.replace("-4.5", "abc").as_bytes()),
            Err(PcdError::Ascii { .. })
        ));
        assert!(matches!(
            read(text.replace("POINTS 3", "POINTS 4").as_bytes()),
            Err(PcdError::Header(_))
        ));
        assert!(matches!(read(b"VERSION 0.7\n"), Err(PcdError::Header(_))));
        let mut c = write(&cloud(), None, Encoding::BinaryCompressed);
        let l = c.len();
        c[l - 1] ^= 0xff;
        c.truncate(l - 3);
        assert!(read(&c).is_err());
    }
}
