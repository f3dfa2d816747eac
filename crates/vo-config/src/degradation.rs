//! Image degradations as configured: the paper's (Budzan et al., Sensors 2025, Section 3.1.3)
//! and the ones a dose-response study adds; applied by `vo-harness`'s `degrade`. The lowest
//! module of the bench configuration: [`crate::dose`] and [`crate::bench`] use it.

use serde::{Deserialize, Serialize};

use crate::{Validate, Validator};

/// Salt-and-pepper noise: fraction of pixels replaced (Budzan et al. 2025, Section 3.1.3:
/// "Additive impulsive salt and pepper noise, 30%").
pub const PAPER_SALT_PEPPER_FRACTION: f64 = 0.30;
/// Gaussian blur σ (px). The paper (Section 3.1.3) names blurring without a strength; its
/// Table 5 shows blur removing almost all FAST/ORB/BRISK keypoints, which takes a strong blur.
pub const DEFAULT_BLUR_SIGMA: f64 = 3.0;
/// Barrel distortion coefficients on the radius normalised by the half diagonal (the paper
/// gives none).
pub const DEFAULT_BARREL_K1: f64 = 0.2;
/// See [`DEFAULT_BARREL_K1`].
pub const DEFAULT_BARREL_K2: f64 = 0.05;
/// Contrast gain about the image mean for "brightened" (contrast up) and "darkened"
/// (contrast down), Section 3.1.3 "contrast enhancement and reduction".
pub const DEFAULT_CONTRAST_UP_GAIN: f64 = 1.5;
/// See [`DEFAULT_CONTRAST_UP_GAIN`].
pub const DEFAULT_CONTRAST_DOWN_GAIN: f64 = 0.5;
/// Salt-and-pepper noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SaltPepperParams {
    /// Fraction of pixels replaced, half by 0 (pepper), half by 255 (salt).
    pub fraction: f64,
}

impl Default for SaltPepperParams {
    fn default() -> Self {
        Self {
            fraction: PAPER_SALT_PEPPER_FRACTION,
        }
    }
}

/// Gaussian blur.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BlurParams {
    /// Standard deviation (pixels).
    pub sigma: f64,
    /// Odd kernel width; 0: 2·⌈3σ⌉ + 1.
    pub kernel_size: u32,
}

impl Default for BlurParams {
    fn default() -> Self {
        Self {
            sigma: DEFAULT_BLUR_SIGMA,
            kernel_size: 0,
        }
    }
}

/// Radial barrel distortion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BarrelParams {
    /// r_src = r·(1 + k1·r² + k2·r⁴), r normalised by the half diagonal, about the centre.
    pub k1: f64,
    /// Coefficient of r⁴ (see `k1`).
    pub k2: f64,
}

impl Default for BarrelParams {
    fn default() -> Self {
        Self {
            k1: DEFAULT_BARREL_K1,
            k2: DEFAULT_BARREL_K2,
        }
    }
}

/// Contrast change about the image mean.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContrastParams {
    /// v' = mean + gain·(v − mean) + offset, clamped to [0, 255]; mean = the image's mean.
    #[serde(default)]
    pub gain: Option<f64>,
    /// Added after the gain (grey levels).
    #[serde(default)]
    pub offset: f64,
}

/// An image degradation (paper Section 3.1.3), applied with the same parameters and seed to the
/// left and the right image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Degradation {
    /// The original image ("Original" in Table 5).
    None,
    /// Salt-and-pepper noise ("noisy" in Table 5).
    SaltPepper(SaltPepperParams),
    /// Gaussian blur ("blurred").
    Blur(BlurParams),
    /// Barrel distortion ("distorted").
    Barrel(BarrelParams),
    /// "Brightened": contrast enhanced (default gain 1.5 about the mean).
    ContrastUp(ContrastParams),
    /// "Darkened": contrast reduced (default gain 0.5 about the mean).
    ContrastDown(ContrastParams),
    /// Additive Gaussian noise, independent per pixel and camera (not in the paper).
    GaussianNoise(GaussianNoiseParams),
    /// Horizontal motion blur: a box of `length_px` pixels along the rows, the smear a camera
    /// panning or driving past close structure gives (not in the paper).
    MotionBlur(MotionBlurParams),
    /// A gamma curve, v' = 255·(v / 255)^γ: γ > 1 darkens the mid-tones as an underexposed or
    /// badly tone-mapped camera does (not in the paper).
    Gamma(GammaParams),
    /// Contrast divided by `factor` about the image mean (a dose-response's contrast axis; the
    /// paper's "darkened" is a gain of 0.5).
    LowContrast(LowContrastParams),
    /// Shrunk by `factor` (an area average) and enlarged back to the image's size (bilinear):
    /// the detail a lower-resolution sensor loses, at the same calibration (not in the paper).
    Downscale(DownscaleParams),
    /// Encoded as a baseline JPEG at `quality` and decoded again: the 8 × 8 blocking and lost
    /// high frequencies of a compressed stream (not in the paper).
    Jpeg(JpegParams),
}

/// A JPEG round trip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JpegParams {
    /// The encoder's quality, 1 (worst) to 100 (libjpeg's scale).
    pub quality: u32,
}

/// A gamma curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GammaParams {
    /// The exponent (1 leaves the image as it is).
    pub gamma: f64,
}

/// Contrast reduced about the mean.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LowContrastParams {
    /// v' = mean + (v − mean) / factor, rounded; at least 1 (1 leaves the image as it is).
    pub factor: f64,
}

/// Detail lost to a smaller image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DownscaleParams {
    /// How many times smaller the intermediate image is, per axis; at least 1.
    pub factor: f64,
}

/// Additive Gaussian noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaussianNoiseParams {
    /// Standard deviation (grey levels); the result is rounded and clamped to [0, 255].
    pub sigma: f64,
}

/// Horizontal motion blur.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionBlurParams {
    /// The box's length (pixels, odd, centred on the pixel; 1 leaves the image as it is).
    pub length_px: u32,
}

impl Degradation {
    /// The label of the undegraded images (`Degradation::None`), Table 5's first column.
    pub const ORIGINAL_LABEL: &'static str = "original";

    /// The paper's Table 5 column name.
    pub fn label(&self) -> &'static str {
        match self {
            Self::None => Self::ORIGINAL_LABEL,
            Self::SaltPepper(_) => "noisy",
            Self::Blur(_) => "blurred",
            Self::Barrel(_) => "distorted",
            Self::ContrastUp(_) => "brightened",
            Self::ContrastDown(_) => "darkened",
            Self::GaussianNoise(_) => "gaussian_noise",
            Self::MotionBlur(_) => "motion_blurred",
            Self::Gamma(_) => "gamma",
            Self::LowContrast(_) => "low_contrast",
            Self::Downscale(_) => "downscaled",
            Self::Jpeg(_) => "jpeg",
        }
    }

    /// Whether the degradation draws random numbers (its images then depend on the seed it is
    /// applied with, and so on the trial).
    pub fn is_random(&self) -> bool {
        matches!(self, Self::SaltPepper(_) | Self::GaussianNoise(_))
    }

    /// The contrast gain in effect (the variant's default when not given).
    pub fn contrast_gain(&self) -> Option<f64> {
        match self {
            Self::ContrastUp(p) => Some(p.gain.unwrap_or(DEFAULT_CONTRAST_UP_GAIN)),
            Self::ContrastDown(p) => Some(p.gain.unwrap_or(DEFAULT_CONTRAST_DOWN_GAIN)),
            _ => None,
        }
    }

    /// The original plus the five degradations of Section 3.1.3 with the defaults above.
    pub fn paper_set() -> Vec<Degradation> {
        vec![
            Self::None,
            Self::SaltPepper(SaltPepperParams::default()),
            Self::Blur(BlurParams::default()),
            Self::Barrel(BarrelParams::default()),
            Self::ContrastUp(ContrastParams {
                gain: Some(DEFAULT_CONTRAST_UP_GAIN),
                offset: 0.0,
            }),
            Self::ContrastDown(ContrastParams {
                gain: Some(DEFAULT_CONTRAST_DOWN_GAIN),
                offset: 0.0,
            }),
        ]
    }
}

impl Validate for Degradation {
    fn validate(&self, v: &mut Validator) {
        match self {
            Self::None => {}
            Self::SaltPepper(p) => v.range("fraction", p.fraction, 0.0, 1.0),
            Self::Blur(p) => {
                v.range("sigma", p.sigma, 0.05, 100.0);
                if p.kernel_size != 0 && (p.kernel_size % 2 == 0 || p.kernel_size > 601) {
                    v.error(
                        "kernel_size",
                        format!("{} must be 0 or odd ≤ 601", p.kernel_size),
                    );
                }
            }
            Self::Barrel(p) => {
                v.range("k1", p.k1, -0.5, 2.0);
                v.range("k2", p.k2, -0.5, 2.0);
                // r(1 + k1 r² + k2 r⁴) must grow with r on [0, 1] to be invertible.
                let monotone = (0..=100).all(|i| {
                    let r = f64::from(i) / 100.0;
                    1.0 + 3.0 * p.k1 * r * r + 5.0 * p.k2 * r.powi(4) > 0.0
                });
                if !monotone {
                    v.error(
                        "k1",
                        "the radial map is not monotone on [0, 1] with this k1, k2",
                    );
                }
            }
            Self::ContrastUp(p) => {
                if let Some(g) = p.gain {
                    v.range("gain", g, 1.0, 20.0);
                }
                v.range("offset", p.offset, -255.0, 255.0);
            }
            Self::ContrastDown(p) => {
                if let Some(g) = p.gain {
                    v.range("gain", g, 0.0, 1.0);
                }
                v.range("offset", p.offset, -255.0, 255.0);
            }
            Self::GaussianNoise(p) => v.range("sigma", p.sigma, 0.0, 255.0),
            Self::MotionBlur(p) => {
                if p.length_px % 2 == 0 || p.length_px > MAX_MOTION_BLUR_PX {
                    v.error(
                        "length_px",
                        format!(
                            "{} must be odd and at most {MAX_MOTION_BLUR_PX}",
                            p.length_px
                        ),
                    );
                }
            }
            Self::Gamma(p) => v.range("gamma", p.gamma, 0.05, 20.0),
            Self::LowContrast(p) => v.range("factor", p.factor, 1.0, 255.0),
            Self::Downscale(p) => v.range("factor", p.factor, 1.0, MAX_DOWNSCALE_FACTOR),
            Self::Jpeg(p) => {
                if !(1..=100).contains(&p.quality) {
                    v.error(
                        "quality",
                        format!("{} must be a whole number from 1 to 100", p.quality),
                    );
                }
            }
        }
    }
}

/// The largest downscale factor: a KITTI image becomes 78 × 24 pixels.
pub const MAX_DOWNSCALE_FACTOR: f64 = 16.0;

/// The longest horizontal motion blur (px): a fifth of a KITTI image's width.
pub const MAX_MOTION_BLUR_PX: u32 = 249;
