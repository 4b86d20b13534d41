//! NumPy `.npy` reader and writer (format versions 1.0, 2.0 and 3.0).
//!
//! Our own small reader rather than a crate: the service feeds it untrusted HTTP bodies, so every
//! length is checked before it is used and every failure names what is wrong.

use rustfft::num_complex::{Complex32, Complex64};
use std::fmt;

const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// Header dictionaries longer than this are rejected before parsing (numpy itself caps at 10 kB).
const MAX_HEADER_LEN: usize = 1 << 16;

/// Element data of a decoded array, always in C (row-major) order, native endianness.
#[derive(Debug, Clone, PartialEq)]
pub enum NpyData {
    I16(Vec<i16>),
    I32(Vec<i32>),
    F32(Vec<f32>),
    F64(Vec<f64>),
    C64(Vec<Complex32>),
    C128(Vec<Complex64>),
}

impl NpyData {
    pub fn len(&self) -> usize {
        match self {
            NpyData::I16(v) => v.len(),
            NpyData::I32(v) => v.len(),
            NpyData::F32(v) => v.len(),
            NpyData::F64(v) => v.len(),
            NpyData::C64(v) => v.len(),
            NpyData::C128(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The numpy `descr` of this data when written little-endian.
    pub fn descr(&self) -> &'static str {
        match self {
            NpyData::I16(_) => "<i2",
            NpyData::I32(_) => "<i4",
            NpyData::F32(_) => "<f4",
            NpyData::F64(_) => "<f8",
            NpyData::C64(_) => "<c8",
            NpyData::C128(_) => "<c16",
        }
    }

    pub fn dtype_name(&self) -> &'static str {
        match self {
            NpyData::I16(_) => "int16",
            NpyData::I32(_) => "int32",
            NpyData::F32(_) => "float32",
            NpyData::F64(_) => "float64",
            NpyData::C64(_) => "complex64",
            NpyData::C128(_) => "complex128",
        }
    }
}

/// A decoded `.npy` array.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: NpyData,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NpyError {
    #[error("not a .npy file: missing the \\x93NUMPY magic")]
    BadMagic,
    #[error(".npy truncated: {0}")]
    Truncated(String),
    #[error("unsupported .npy format version {0}.{1} (1.0, 2.0 and 3.0 are supported)")]
    UnsupportedVersion(u8, u8),
    #[error(".npy header is {0} bytes, more than the {MAX_HEADER_LEN} allowed")]
    HeaderTooLong(usize),
    #[error("malformed .npy header: {0}")]
    BadHeader(String),
    #[error(
        "unsupported .npy dtype '{0}' (int16, int32, float32, float64, complex64, complex128 are supported)"
    )]
    UnsupportedDtype(String),
    #[error(".npy shape {shape:?} holds {elements} elements, more than the {limit} allowed")]
    TooLarge {
        shape: Vec<usize>,
        elements: u128,
        limit: usize,
    },
    #[error("no memory for {0} bytes of .npy data")]
    OutOfMemory(usize),
    #[error(".npy data is {actual} bytes but shape {shape:?} of {dtype} needs {expected}")]
    LengthMismatch {
        shape: Vec<usize>,
        dtype: String,
        expected: usize,
        actual: usize,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    I16,
    I32,
    F32,
    F64,
    C64,
    C128,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::I16 => "int16",
            Kind::I32 => "int32",
            Kind::F32 => "float32",
            Kind::F64 => "float64",
            Kind::C64 => "complex64",
            Kind::C128 => "complex128",
        }
    }

    fn item_size(self) -> usize {
        match self {
            Kind::I16 => 2,
            Kind::I32 | Kind::F32 => 4,
            Kind::F64 | Kind::C64 => 8,
            Kind::C128 => 16,
        }
    }
}

/// Limits applied while decoding; the default admits arrays up to 2^28 elements (1 GiB of f32).
#[derive(Debug, Clone, Copy)]
pub struct ReadLimits {
    pub max_elements: usize,
}

impl Default for ReadLimits {
    fn default() -> Self {
        ReadLimits {
            max_elements: 1 << 28,
        }
    }
}

/// Decodes a whole `.npy` file held in memory.
pub fn read(bytes: &[u8]) -> Result<NpyArray, NpyError> {
    read_with_limits(bytes, ReadLimits::default())
}

pub fn read_with_limits(bytes: &[u8], limits: ReadLimits) -> Result<NpyArray, NpyError> {
    let mut r = NpyReader::new(limits);
    r.push(bytes)?;
    r.finish()
}

/// What a `.npy` header announces.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyHeader {
    pub shape: Vec<usize>,
    /// The dtype's name (`int16`, `float32`, ...).
    pub dtype: &'static str,
    /// Bytes of payload the shape and dtype need.
    pub payload_bytes: usize,
    kind: Kind,
    big_endian: bool,
    fortran_order: bool,
    descr: String,
}

/// Decodes a `.npy` stream chunk by chunk, straight into the array's own storage: the header
/// is parsed as soon as its bytes are in, so a caller can check the shape and dtype (and
/// reserve memory) before the payload arrives, and the payload is never held twice.
pub struct NpyReader {
    limits: ReadLimits,
    /// Header bytes until the header is complete; then the bytes of a partial item.
    pending: Vec<u8>,
    payload: Option<Payload>,
}

struct Payload {
    header: NpyHeader,
    data: NpyData,
    received: usize,
}

impl NpyReader {
    pub fn new(limits: ReadLimits) -> NpyReader {
        NpyReader {
            limits,
            pending: Vec::new(),
            payload: None,
        }
    }

    /// A reader for headerless little-endian samples of a known shape and dtype (a raw
    /// frame), decoded as they arrive like a `.npy` payload.
    pub fn raw(shape: Vec<usize>, dtype: &str, limits: ReadLimits) -> Result<NpyReader, NpyError> {
        let kind = match dtype {
            "int16" => Kind::I16,
            "int32" => Kind::I32,
            "float32" => Kind::F32,
            "float64" => Kind::F64,
            "complex64" => Kind::C64,
            "complex128" => Kind::C128,
            other => return Err(NpyError::UnsupportedDtype(other.to_string())),
        };
        let elements = shape
            .iter()
            .try_fold(1u128, |acc, &d| acc.checked_mul(d as u128))
            .unwrap_or(u128::MAX);
        if elements > limits.max_elements as u128 {
            return Err(NpyError::TooLarge {
                shape,
                elements,
                limit: limits.max_elements,
            });
        }
        let payload_bytes = elements as usize * kind.item_size();
        let header = NpyHeader {
            shape,
            dtype: kind.name(),
            payload_bytes,
            kind,
            big_endian: false,
            fortran_order: false,
            descr: kind.name().to_string(),
        };
        Ok(NpyReader {
            limits,
            pending: Vec::new(),
            payload: Some(Payload {
                data: NpyData::empty(kind),
                header,
                received: 0,
            }),
        })
    }

    /// The header, once its bytes have arrived.
    pub fn header(&self) -> Option<&NpyHeader> {
        self.payload.as_ref().map(|p| &p.header)
    }

    /// Allocates the whole payload the header announces at once, for a caller that has checked
    /// the header and holds a budget for it; otherwise storage grows only as bytes arrive, so a
    /// header that lies about its size costs nothing.
    pub fn reserve(&mut self) -> Result<(), NpyError> {
        match self.payload.as_mut() {
            Some(p) => {
                let total = p.header.payload_bytes / p.header.kind.item_size();
                p.data.grow(total - p.data.len().min(total), total)
            }
            None => Ok(()),
        }
    }

    pub fn push(&mut self, mut chunk: &[u8]) -> Result<(), NpyError> {
        if self.payload.is_none() {
            let take = chunk
                .len()
                .min((MAX_HEADER_LEN + 12).saturating_sub(self.pending.len()));
            self.pending.extend_from_slice(&chunk[..take]);
            chunk = &chunk[take..];
            let Some((header, end)) = preamble(&self.pending, self.limits, false)? else {
                return Ok(());
            };
            let rest = self.pending.split_off(end);
            self.pending.clear();
            self.payload = Some(Payload {
                data: NpyData::empty(header.kind),
                header,
                received: 0,
            });
            self.feed(&rest)?;
        }
        self.feed(chunk)
    }

    fn feed(&mut self, mut chunk: &[u8]) -> Result<(), NpyError> {
        let p = self.payload.as_mut().expect("header parsed");
        if chunk.is_empty() {
            return Ok(());
        }
        if p.received + chunk.len() > p.header.payload_bytes {
            return Err(p.header.length_mismatch(p.received + chunk.len()));
        }
        p.received += chunk.len();
        let item = p.header.kind.item_size();
        let total = p.header.payload_bytes / item;
        if !self.pending.is_empty() {
            let take = (item - self.pending.len()).min(chunk.len());
            self.pending.extend_from_slice(&chunk[..take]);
            chunk = &chunk[take..];
            if self.pending.len() < item {
                return Ok(());
            }
            p.data.grow(1, total)?;
            p.data
                .append(p.header.kind, p.header.big_endian, &self.pending);
            self.pending.clear();
        }
        let whole = chunk.len() / item * item;
        p.data.grow(whole / item, total)?;
        p.data
            .append(p.header.kind, p.header.big_endian, &chunk[..whole]);
        self.pending.extend_from_slice(&chunk[whole..]);
        Ok(())
    }

    /// The array, once every byte the header announced has arrived (and no more).
    pub fn finish(self) -> Result<NpyArray, NpyError> {
        let Some(p) = self.payload else {
            return Err(match preamble(&self.pending, self.limits, true) {
                Err(e) => e,
                Ok(_) => NpyError::Truncated("header".into()),
            });
        };
        if p.received != p.header.payload_bytes {
            return Err(p.header.length_mismatch(p.received));
        }
        let mut data = p.data;
        if p.header.fortran_order && p.header.shape.len() > 1 {
            data = fortran_to_c(data, &p.header.shape);
        }
        Ok(NpyArray {
            shape: p.header.shape,
            data,
        })
    }
}

impl NpyHeader {
    fn length_mismatch(&self, actual: usize) -> NpyError {
        NpyError::LengthMismatch {
            shape: self.shape.clone(),
            dtype: self.descr.clone(),
            expected: self.payload_bytes,
            actual,
        }
    }
}

/// Parses the magic, version, length field and header dict from the start of a file.
/// `Ok(None)` means more bytes are needed; with `complete` the bytes are all there are, and a
/// short file is a `Truncated` error instead.
fn preamble(
    bytes: &[u8],
    limits: ReadLimits,
    complete: bool,
) -> Result<Option<(NpyHeader, usize)>, NpyError> {
    let short = |what: String| {
        if complete {
            Err(NpyError::Truncated(what))
        } else {
            Ok(None)
        }
    };
    let m = MAGIC.len().min(bytes.len());
    if bytes[..m] != MAGIC[..m] {
        return Err(NpyError::BadMagic);
    }
    if bytes.len() < 8 {
        return short(format!(
            "{} bytes, shorter than the 8-byte preamble",
            bytes.len()
        ));
    }
    let (major, minor) = (bytes[6], bytes[7]);
    let (header_len, header_start) = match major {
        1 => {
            if bytes.len() < 10 {
                return short("header length field".into());
            }
            (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10)
        }
        2 | 3 => {
            if bytes.len() < 12 {
                return short("header length field".into());
            }
            (
                u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
                12,
            )
        }
        _ => return Err(NpyError::UnsupportedVersion(major, minor)),
    };
    if minor != 0 {
        return Err(NpyError::UnsupportedVersion(major, minor));
    }
    if header_len > MAX_HEADER_LEN {
        return Err(NpyError::HeaderTooLong(header_len));
    }
    let header_end = header_start + header_len;
    if bytes.len() < header_end {
        return short(format!(
            "header announces {header_len} bytes, {} present",
            bytes.len() - header_start
        ));
    }
    let header = std::str::from_utf8(&bytes[header_start..header_end])
        .map_err(|_| NpyError::BadHeader("header is not valid text".into()))?;
    if (major == 1 || major == 2) && !header.is_ascii() {
        return Err(NpyError::BadHeader(
            "header of a version 1/2 file must be ASCII".into(),
        ));
    }
    let dict = parse_header(header)?;
    let (kind, big_endian) = parse_descr(&dict.descr)?;
    let elements = dict
        .shape
        .iter()
        .try_fold(1u128, |acc, &d| acc.checked_mul(d as u128))
        .unwrap_or(u128::MAX);
    if elements > limits.max_elements as u128 {
        return Err(NpyError::TooLarge {
            shape: dict.shape.clone(),
            elements,
            limit: limits.max_elements,
        });
    }
    let payload_bytes = elements as usize * kind.item_size();
    Ok(Some((
        NpyHeader {
            shape: dict.shape,
            dtype: kind.name(),
            payload_bytes,
            kind,
            big_endian,
            fortran_order: dict.fortran_order,
            descr: dict.descr,
        },
        header_end,
    )))
}

struct HeaderDict {
    descr: String,
    fortran_order: bool,
    shape: Vec<usize>,
}

fn parse_header(header: &str) -> Result<HeaderDict, NpyError> {
    let body = header.trim_end_matches(['\n', ' ', '\0']).trim();
    let inner = body
        .strip_prefix('{')
        .and_then(|s| s.strip_suffix('}'))
        .ok_or_else(|| NpyError::BadHeader("header is not a {...} dictionary".into()))?;
    let mut descr = None;
    let mut fortran = None;
    let mut shape = None;
    let mut rest = inner.trim();
    while !rest.is_empty() {
        let (key, after) = take_quoted(rest)
            .ok_or_else(|| NpyError::BadHeader(format!("expected a quoted key at '{rest}'")))?;
        let after = after.trim_start();
        let after = after
            .strip_prefix(':')
            .ok_or_else(|| NpyError::BadHeader(format!("expected ':' after key '{key}'")))?
            .trim_start();
        let consumed = match key.as_str() {
            "descr" => {
                let (v, a) = take_quoted(after)
                    .ok_or_else(|| NpyError::BadHeader("'descr' must be a quoted string".into()))?;
                descr = Some(v);
                a
            }
            "fortran_order" => {
                if let Some(a) = after.strip_prefix("True") {
                    fortran = Some(true);
                    a
                } else if let Some(a) = after.strip_prefix("False") {
                    fortran = Some(false);
                    a
                } else {
                    return Err(NpyError::BadHeader(
                        "'fortran_order' must be True or False".into(),
                    ));
                }
            }
            "shape" => {
                let (v, a) = take_shape(after)?;
                shape = Some(v);
                a
            }
            other => return Err(NpyError::BadHeader(format!("unexpected key '{other}'"))),
        };
        rest = consumed.trim_start();
        if let Some(r) = rest.strip_prefix(',') {
            rest = r.trim_start();
        } else if !rest.is_empty() {
            return Err(NpyError::BadHeader(format!("expected ',' at '{rest}'")));
        }
    }
    Ok(HeaderDict {
        descr: descr.ok_or_else(|| NpyError::BadHeader("missing 'descr'".into()))?,
        fortran_order: fortran
            .ok_or_else(|| NpyError::BadHeader("missing 'fortran_order'".into()))?,
        shape: shape.ok_or_else(|| NpyError::BadHeader("missing 'shape'".into()))?,
    })
}

fn take_quoted(s: &str) -> Option<(String, &str)> {
    let quote = s.chars().next().filter(|c| *c == '\'' || *c == '"')?;
    let body = &s[1..];
    let end = body.find(quote)?;
    Some((body[..end].to_string(), &body[end + 1..]))
}

fn take_shape(s: &str) -> Result<(Vec<usize>, &str), NpyError> {
    let inner_start = s
        .strip_prefix('(')
        .ok_or_else(|| NpyError::BadHeader("'shape' must be a tuple".into()))?;
    let end = inner_start
        .find(')')
        .ok_or_else(|| NpyError::BadHeader("unterminated 'shape' tuple".into()))?;
    let mut dims = Vec::new();
    for part in inner_start[..end].split(',') {
        let p = part.trim().trim_end_matches('L');
        if p.is_empty() {
            continue;
        }
        let d = p
            .parse::<usize>()
            .map_err(|_| NpyError::BadHeader(format!("shape entry '{p}' is not a size")))?;
        dims.push(d);
    }
    Ok((dims, &inner_start[end + 1..]))
}

fn parse_descr(descr: &str) -> Result<(Kind, bool), NpyError> {
    let unsupported = || NpyError::UnsupportedDtype(descr.to_string());
    let (order, code) = match descr.chars().next() {
        Some(c @ ('<' | '>' | '|' | '=')) => (c, &descr[1..]),
        _ => ('=', descr),
    };
    let kind = match code {
        "i2" => Kind::I16,
        "i4" => Kind::I32,
        "f4" => Kind::F32,
        "f8" => Kind::F64,
        "c8" => Kind::C64,
        "c16" => Kind::C128,
        _ => return Err(unsupported()),
    };
    let big = match order {
        '>' => true,
        '<' => false,
        '=' => cfg!(target_endian = "big"),
        _ => return Err(unsupported()),
    };
    Ok((kind, big))
}

impl NpyData {
    fn empty(kind: Kind) -> NpyData {
        match kind {
            Kind::I16 => NpyData::I16(Vec::new()),
            Kind::I32 => NpyData::I32(Vec::new()),
            Kind::F32 => NpyData::F32(Vec::new()),
            Kind::F64 => NpyData::F64(Vec::new()),
            Kind::C64 => NpyData::C64(Vec::new()),
            Kind::C128 => NpyData::C128(Vec::new()),
        }
    }

    /// Room for `more` items, growing geometrically up to the `total` the header announced (so a
    /// stream of small chunks reallocates O(log n) times and never beyond the payload), with
    /// allocation failure an error, not an abort.
    fn grow(&mut self, more: usize, total: usize) -> Result<(), NpyError> {
        fn grow<T>(v: &mut Vec<T>, more: usize, total: usize) -> Result<(), NpyError> {
            let need = v.len() + more;
            if need <= v.capacity() {
                return Ok(());
            }
            let target = (2 * v.capacity()).max(4096).min(total).max(need);
            v.try_reserve_exact(target - v.len())
                .map_err(|_| NpyError::OutOfMemory(target * std::mem::size_of::<T>()))
        }
        match self {
            NpyData::I16(v) => grow(v, more, total),
            NpyData::I32(v) => grow(v, more, total),
            NpyData::F32(v) => grow(v, more, total),
            NpyData::F64(v) => grow(v, more, total),
            NpyData::C64(v) => grow(v, more, total),
            NpyData::C128(v) => grow(v, more, total),
        }
    }

    /// Appends whole items decoded from `p` (a multiple of the item size).
    fn append(&mut self, kind: Kind, big: bool, p: &[u8]) {
        macro_rules! words {
            ($t:ty, $n:expr) => {
                p.chunks_exact($n).map(|c| {
                    let a: [u8; $n] = c.try_into().expect("chunk size");
                    if big {
                        <$t>::from_be_bytes(a)
                    } else {
                        <$t>::from_le_bytes(a)
                    }
                })
            };
        }
        match (kind, self) {
            (Kind::I16, NpyData::I16(v)) => v.extend(words!(i16, 2)),
            (Kind::I32, NpyData::I32(v)) => v.extend(words!(i32, 4)),
            (Kind::F32, NpyData::F32(v)) => v.extend(words!(f32, 4)),
            (Kind::F64, NpyData::F64(v)) => v.extend(words!(f64, 8)),
            (Kind::C64, NpyData::C64(v)) => {
                let w: Vec<f32> = words!(f32, 4).collect();
                v.extend(w.chunks_exact(2).map(|c| Complex32::new(c[0], c[1])));
            }
            (Kind::C128, NpyData::C128(v)) => {
                let w: Vec<f64> = words!(f64, 8).collect();
                v.extend(w.chunks_exact(2).map(|c| Complex64::new(c[0], c[1])));
            }
            _ => unreachable!("storage is made for its kind"),
        }
    }
}

fn fortran_to_c(data: NpyData, shape: &[usize]) -> NpyData {
    fn permute<T: Copy>(v: &[T], shape: &[usize]) -> Vec<T> {
        let n = v.len();
        let mut out = Vec::with_capacity(n);
        let mut idx = vec![0usize; shape.len()];
        let mut fstrides = vec![1usize; shape.len()];
        for k in 1..shape.len() {
            fstrides[k] = fstrides[k - 1] * shape[k - 1];
        }
        for _ in 0..n {
            let off: usize = idx.iter().zip(&fstrides).map(|(i, s)| i * s).sum();
            out.push(v[off]);
            for k in (0..shape.len()).rev() {
                idx[k] += 1;
                if idx[k] < shape[k] {
                    break;
                }
                idx[k] = 0;
            }
        }
        out
    }
    match data {
        NpyData::I16(v) => NpyData::I16(permute(&v, shape)),
        NpyData::I32(v) => NpyData::I32(permute(&v, shape)),
        NpyData::F32(v) => NpyData::F32(permute(&v, shape)),
        NpyData::F64(v) => NpyData::F64(permute(&v, shape)),
        NpyData::C64(v) => NpyData::C64(permute(&v, shape)),
        NpyData::C128(v) => NpyData::C128(permute(&v, shape)),
    }
}

/// Encodes an array as a version 1.0 `.npy` file, little-endian, C order.
pub fn write(array: &NpyArray) -> Vec<u8> {
    let shape = match array.shape.len() {
        1 => format!("({},)", array.shape[0]),
        _ => format!(
            "({})",
            array
                .shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}",
        array.data.descr(),
        shape
    );
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + array.data.len() * 16);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    match &array.data {
        NpyData::I16(v) => v
            .iter()
            .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
        NpyData::I32(v) => v
            .iter()
            .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
        NpyData::F32(v) => v
            .iter()
            .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
        NpyData::F64(v) => v
            .iter()
            .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
        NpyData::C64(v) => v.iter().for_each(|x| {
            out.extend_from_slice(&x.re.to_le_bytes());
            out.extend_from_slice(&x.im.to_le_bytes());
        }),
        NpyData::C128(v) => v.iter().for_each(|x| {
            out.extend_from_slice(&x.re.to_le_bytes());
            out.extend_from_slice(&x.im.to_le_bytes());
        }),
    }
    out
}

impl fmt::Display for NpyArray {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} array of shape {:?}",
            self.data.dtype_name(),
            self.shape
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_header(version: u8, header: &str, payload: &[u8]) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        out.extend_from_slice(&[version, 0]);
        if version == 1 {
            out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        } else {
            out.extend_from_slice(&(header.len() as u32).to_le_bytes());
        }
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(payload);
        out
    }

    #[test]
    fn round_trip_every_dtype() {
        let cases = vec![
            NpyData::I16(vec![1, -2, 3, i16::MIN, i16::MAX, 0]),
            NpyData::I32(vec![1, -2, 3, 4, 5, 6]),
            NpyData::F32(vec![1.5, -2.0, 3.0, 4.0, 5.0, 6.25]),
            NpyData::F64(vec![1.5, -2.0, 3.0, 4.0, 5.0, 6.25]),
            NpyData::C64(
                (0..6)
                    .map(|i| Complex32::new(i as f32, -(i as f32)))
                    .collect(),
            ),
            NpyData::C128((0..6).map(|i| Complex64::new(i as f64, 0.5)).collect()),
        ];
        for data in cases {
            let a = NpyArray {
                shape: vec![2, 3],
                data,
            };
            let bytes = write(&a);
            assert_eq!(
                (bytes.len()
                    - a.data.len()
                        * match &a.data {
                            NpyData::I16(_) => 2,
                            NpyData::I32(_) | NpyData::F32(_) => 4,
                            NpyData::F64(_) | NpyData::C64(_) => 8,
                            NpyData::C128(_) => 16,
                        })
                    % 64,
                0,
                "header padded to 64 bytes"
            );
            assert_eq!(read(&bytes).unwrap(), a);
        }
    }

    #[test]
    fn big_endian_fortran_v2_and_v3() {
        // 2x3 array [[0,1,2],[3,4,5]] stored column-major big-endian int16.
        let f_order: [i16; 6] = [0, 3, 1, 4, 2, 5];
        let payload: Vec<u8> = f_order.iter().flat_map(|x| x.to_be_bytes()).collect();
        for v in [1u8, 2, 3] {
            let bytes = with_header(
                v,
                "{'descr': '>i2', 'fortran_order': True, 'shape': (2, 3), }          \n",
                &payload,
            );
            let a = read(&bytes).unwrap();
            assert_eq!(a.shape, vec![2, 3]);
            assert_eq!(a.data, NpyData::I16(vec![0, 1, 2, 3, 4, 5]));
        }
    }

    #[test]
    fn scalar_and_one_dimensional_shapes() {
        let b = with_header(
            1,
            "{'descr': '<f8', 'fortran_order': False, 'shape': (), }\n",
            &2.5f64.to_le_bytes(),
        );
        let a = read(&b).unwrap();
        assert!(a.shape.is_empty());
        assert_eq!(a.data, NpyData::F64(vec![2.5]));
        let b = with_header(
            1,
            "{'descr': '<f4', 'fortran_order': False, 'shape': (1,), }\n",
            &1f32.to_le_bytes(),
        );
        assert_eq!(read(&b).unwrap().shape, vec![1]);
    }

    #[test]
    fn streaming_in_any_chunking_equals_reading_whole() {
        let arrays = [
            NpyArray {
                shape: vec![2, 3, 5],
                data: NpyData::I16((0..30).map(|i| i * 1000 - 15000).collect()),
            },
            NpyArray {
                shape: vec![4, 3],
                data: NpyData::C128((0..12).map(|i| Complex64::new(i as f64, -0.5)).collect()),
            },
        ];
        for a in arrays {
            let bytes = write(&a);
            for chunk in [1, 2, 3, 7, 64, 1000] {
                let mut r = NpyReader::new(ReadLimits::default());
                for c in bytes.chunks(chunk) {
                    r.push(c).unwrap();
                }
                assert_eq!(r.header().unwrap().shape, a.shape);
                assert_eq!(r.finish().unwrap(), a, "chunks of {chunk}");
            }
            // Short or long payloads are refused, the header alone is known early.
            let mut r = NpyReader::new(ReadLimits::default());
            r.push(&bytes[..bytes.len() - 1]).unwrap();
            assert!(r.header().is_some());
            assert!(matches!(r.finish(), Err(NpyError::LengthMismatch { .. })));
            let mut r = NpyReader::new(ReadLimits::default());
            r.push(&bytes).unwrap();
            assert!(matches!(r.push(&[0]), Err(NpyError::LengthMismatch { .. })));
        }
    }

    #[test]
    fn errors_name_the_problem() {
        assert_eq!(read(b"hello world!"), Err(NpyError::BadMagic));
        assert!(matches!(read(b"\x93NUM"), Err(NpyError::Truncated(_))));
        let good = write(&NpyArray {
            shape: vec![4],
            data: NpyData::F32(vec![0.0; 4]),
        });
        let e = read(&good[..good.len() - 3]).unwrap_err();
        assert!(
            matches!(
                e,
                NpyError::LengthMismatch {
                    expected: 16,
                    actual: 13,
                    ..
                }
            ),
            "{e}"
        );
        let mut v4 = good.clone();
        v4[6] = 4;
        assert_eq!(read(&v4), Err(NpyError::UnsupportedVersion(4, 0)));
        let b = with_header(
            1,
            "{'descr': '<u8', 'fortran_order': False, 'shape': (1,), }\n",
            &[0; 8],
        );
        assert!(matches!(read(&b), Err(NpyError::UnsupportedDtype(d)) if d == "<u8"));
        let b = with_header(
            1,
            "{'descr': '<f4', 'fortran_order': False, 'shape': (100000, 100000, 100000), }\n",
            &[],
        );
        assert!(matches!(read(&b), Err(NpyError::TooLarge { .. })));
        let b = with_header(1, "{'descr': '<f4', 'shape': (1,), }\n", &[0; 4]);
        assert!(matches!(read(&b), Err(NpyError::BadHeader(m)) if m.contains("fortran_order")));
        let b = with_header(
            1,
            "{'descr': '<f4', 'fortran_order': Maybe, 'shape': (1,), }\n",
            &[0; 4],
        );
        assert!(matches!(read(&b), Err(NpyError::BadHeader(_))));
        let b = with_header(
            1,
            "{'descr': '<f4', 'fortran_order': False, 'shape': (-1,), }\n",
            &[0; 4],
        );
        assert!(matches!(read(&b), Err(NpyError::BadHeader(_))));
    }

    #[test]
    fn absurd_header_length_is_rejected_without_reading() {
        let mut b = MAGIC.to_vec();
        b.extend_from_slice(&[2, 0]);
        b.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(read(&b), Err(NpyError::HeaderTooLong(_))));
    }
}
