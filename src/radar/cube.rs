//! A radar frame: samples indexed (antenna, chirp, sample) in C order.

use super::config::{RadarConfig, Sampling};
use crate::formats::npy::{NpyArray, NpyData};
use rustfft::num_complex::Complex32;

/// Sample storage. int16 ADC samples stay int16 (half the memory traffic of f32; the range
/// FFT converts them while windowing); float64 is converted to f32 once, on load: f32 keeps
/// 24 bits of mantissa, far below any ADC's noise floor.
#[derive(Debug, Clone, PartialEq)]
pub enum Samples {
    /// Real sampling, raw ADC codes.
    Int16(Vec<i16>),
    Real(Vec<f32>),
    Complex(Vec<Complex32>),
}

/// A real sample type the kernels read directly.
pub(crate) trait RealSample: Copy {
    fn to_f32(self) -> f32;
}

impl RealSample for f32 {
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self
    }
}

impl RealSample for i16 {
    #[inline(always)]
    fn to_f32(self) -> f32 {
        f32::from(self)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Cube {
    pub antennas: usize,
    pub chirps: usize,
    pub samples: usize,
    pub data: Samples,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CubeError {
    #[error("cube is empty")]
    Empty,
    #[error("cube has {got} dimensions {shape:?}; expected 3 (antennas, chirps, samples)")]
    Rank { got: usize, shape: Vec<usize> },
    #[error(
        "cube shape {got:?} does not match the config's (antennas, chirps, samples) = {expected:?}"
    )]
    Shape {
        got: Vec<usize>,
        expected: [usize; 3],
    },
    #[error(
        "cube dtype {dtype} is not valid for {sampling} sampling (real: int16, float32, float64; complex: complex64, complex128)"
    )]
    Dtype { dtype: String, sampling: String },
    #[error("cube sample {index:?} (antenna, chirp, sample) is not finite")]
    NonFinite { index: [usize; 3] },
    #[error("cube buffer holds {got} values; shape needs {expected}")]
    Length { got: usize, expected: usize },
}

impl Cube {
    /// Builds a cube from a decoded `.npy` array, checked against the radar config.
    pub fn from_npy(array: NpyArray, config: &RadarConfig) -> Result<Cube, CubeError> {
        if array.data.is_empty() {
            return Err(CubeError::Empty);
        }
        Cube::check_shape(&array.shape, config)?;
        let expected = config.cube_shape();
        let dtype_err = |d: &NpyData| CubeError::Dtype {
            dtype: d.dtype_name().to_string(),
            sampling: format!("{:?}", config.sampling).to_lowercase(),
        };
        let data = match (config.sampling, array.data) {
            (Sampling::Real, NpyData::I16(v)) => Samples::Int16(v),
            (Sampling::Real, NpyData::F32(v)) => Samples::Real(v),
            (Sampling::Real, NpyData::F64(v)) => {
                Samples::Real(v.into_iter().map(|x| x as f32).collect())
            }
            (Sampling::Complex, NpyData::C64(v)) => Samples::Complex(v),
            (Sampling::Complex, NpyData::C128(v)) => Samples::Complex(
                v.into_iter()
                    .map(|z| Complex32::new(z.re as f32, z.im as f32))
                    .collect(),
            ),
            (_, d) => return Err(dtype_err(&d)),
        };
        Cube::new(expected, data)
    }

    /// Wraps a buffer, checking its length and that every sample is finite.
    pub fn new(shape: [usize; 3], data: Samples) -> Result<Cube, CubeError> {
        let expected = shape[0] * shape[1] * shape[2];
        if expected == 0 {
            return Err(CubeError::Empty);
        }
        let (len, bad) = match &data {
            Samples::Int16(v) => (v.len(), None),
            Samples::Real(v) => (v.len(), v.iter().position(|x| !x.is_finite())),
            Samples::Complex(v) => (
                v.len(),
                v.iter()
                    .position(|z| !(z.re.is_finite() && z.im.is_finite())),
            ),
        };
        if len != expected {
            return Err(CubeError::Length { got: len, expected });
        }
        if let Some(i) = bad {
            let per_antenna = shape[1] * shape[2];
            return Err(CubeError::NonFinite {
                index: [i / per_antenna, (i % per_antenna) / shape[2], i % shape[2]],
            });
        }
        Ok(Cube {
            antennas: shape[0],
            chirps: shape[1],
            samples: shape[2],
            data,
        })
    }

    /// Checks that a shape (as a `.npy` header gives it, before any sample is read) is the
    /// config's (antennas, chirps, samples).
    pub fn check_shape(shape: &[usize], config: &RadarConfig) -> Result<(), CubeError> {
        if shape.len() != 3 {
            return Err(CubeError::Rank {
                got: shape.len(),
                shape: shape.to_vec(),
            });
        }
        let expected = config.cube_shape();
        if shape != expected {
            return Err(CubeError::Shape {
                got: shape.to_vec(),
                expected,
            });
        }
        Ok(())
    }

    /// Checks that this cube fits a config (shape and sampling kind).
    pub fn check(&self, config: &RadarConfig) -> Result<(), CubeError> {
        Cube::check_shape(&[self.antennas, self.chirps, self.samples], config)?;
        let ok = matches!(
            (&self.data, config.sampling),
            (Samples::Int16(_) | Samples::Real(_), Sampling::Real)
                | (Samples::Complex(_), Sampling::Complex)
        );
        if !ok {
            return Err(CubeError::Dtype {
                dtype: match self.data {
                    Samples::Int16(_) => "int16".into(),
                    Samples::Real(_) => "float32".into(),
                    Samples::Complex(_) => "complex64".into(),
                },
                sampling: format!("{:?}", config.sampling).to_lowercase(),
            });
        }
        Ok(())
    }

    pub fn offset(&self, antenna: usize, chirp: usize) -> usize {
        (antenna * self.chirps + chirp) * self.samples
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small_config() -> RadarConfig {
        let mut c = RadarConfig::paper();
        c.rx_antennas = 2;
        c.chirps_per_frame = 4;
        c.samples_per_chirp = 16;
        c
    }

    #[test]
    fn shape_dtype_and_finiteness_are_checked() {
        let c = small_config();
        let ok = NpyArray {
            shape: vec![2, 4, 16],
            data: NpyData::I16(vec![0; 128]),
        };
        assert!(Cube::from_npy(ok, &c).is_ok());
        let wrong = NpyArray {
            shape: vec![2, 16, 4],
            data: NpyData::I16(vec![0; 128]),
        };
        assert!(matches!(
            Cube::from_npy(wrong, &c),
            Err(CubeError::Shape { .. })
        ));
        let flat = NpyArray {
            shape: vec![128],
            data: NpyData::I16(vec![0; 128]),
        };
        assert!(matches!(
            Cube::from_npy(flat, &c),
            Err(CubeError::Rank { got: 1, .. })
        ));
        let cplx = NpyArray {
            shape: vec![2, 4, 16],
            data: NpyData::C64(vec![Complex32::new(0.0, 0.0); 128]),
        };
        assert!(matches!(
            Cube::from_npy(cplx, &c),
            Err(CubeError::Dtype { .. })
        ));
        let mut v = vec![0f32; 128];
        v[16 * 4 + 16 + 3] = f32::NAN;
        let nan = NpyArray {
            shape: vec![2, 4, 16],
            data: NpyData::F32(v),
        };
        assert_eq!(
            Cube::from_npy(nan, &c),
            Err(CubeError::NonFinite { index: [1, 1, 3] })
        );
        let empty = NpyArray {
            shape: vec![0, 4, 16],
            data: NpyData::F32(vec![]),
        };
        assert_eq!(Cube::from_npy(empty, &c), Err(CubeError::Empty));
    }
}
