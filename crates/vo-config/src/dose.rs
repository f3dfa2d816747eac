//! Severity grids: one degradation at increasing strengths, each applied to whole VO runs, so
//! that a study measures each detector's accuracy against severity (its dose-response) rather
//! than at the one setting per degradation of the paper's Table 5.

use serde::{Deserialize, Serialize};

use crate::{
    BlurParams, Degradation, DownscaleParams, GammaParams, GaussianNoiseParams, JpegParams,
    LowContrastParams, MotionBlurParams, SaltPepperParams, Validate, Validator,
};

/// What a severity grid degrades, and what its levels measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SeverityKind {
    /// Gaussian blur; a level is σ (px).
    Blur,
    /// Salt-and-pepper noise; a level is the fraction of pixels replaced.
    SaltPepper,
    /// Additive Gaussian noise; a level is σ (grey levels).
    GaussianNoise,
    /// Horizontal motion blur; a level is the box's length (px, an odd whole number).
    MotionBlur,
    /// A gamma curve; a level is γ.
    Gamma,
    /// Reduced contrast; a level is the factor the contrast is divided by (≥ 1).
    Contrast,
    /// Detail lost to a smaller image; a level is the downscale factor (≥ 1).
    Downscale,
    /// A JPEG round trip; a level is the quality given up, 100 − quality (1–99), so that the
    /// severity increases as the quality falls: level 90 is quality 10.
    Jpeg,
}

impl SeverityKind {
    /// The name configs and tables use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Blur => "blur",
            Self::SaltPepper => "salt_pepper",
            Self::GaussianNoise => "gaussian_noise",
            Self::MotionBlur => "motion_blur",
            Self::Gamma => "gamma",
            Self::Contrast => "contrast",
            Self::Downscale => "downscale",
            Self::Jpeg => "jpeg",
        }
    }

    /// What a level is, with its unit, for tables and axes.
    pub fn level_name(self) -> &'static str {
        match self {
            Self::Blur => "σ (px)",
            Self::SaltPepper => "fraction of pixels",
            Self::GaussianNoise => "σ (grey levels)",
            Self::MotionBlur => "length (px)",
            Self::Gamma => "γ",
            Self::Contrast => "contrast divided by",
            Self::Downscale => "downscale factor",
            Self::Jpeg => "100 − JPEG quality",
        }
    }

    /// The degradation at `level`.
    pub fn at(self, level: f64) -> Degradation {
        match self {
            Self::Blur => Degradation::Blur(BlurParams {
                sigma: level,
                kernel_size: 0,
            }),
            Self::SaltPepper => Degradation::SaltPepper(SaltPepperParams { fraction: level }),
            Self::GaussianNoise => Degradation::GaussianNoise(GaussianNoiseParams { sigma: level }),
            Self::MotionBlur => Degradation::MotionBlur(MotionBlurParams {
                length_px: level.round().clamp(0.0, f64::from(u32::MAX)) as u32,
            }),
            Self::Gamma => Degradation::Gamma(GammaParams { gamma: level }),
            Self::Contrast => Degradation::LowContrast(LowContrastParams { factor: level }),
            Self::Downscale => Degradation::Downscale(DownscaleParams { factor: level }),
            Self::Jpeg => Degradation::Jpeg(JpegParams {
                quality: (100.0 - level.round()).clamp(0.0, 100.0) as u32,
            }),
        }
    }

    /// The grid kind and level a degradation is at, for those a grid can make.
    pub fn of(degradation: &Degradation) -> Option<(Self, f64)> {
        match degradation {
            Degradation::Blur(p) if p.kernel_size == 0 => Some((Self::Blur, p.sigma)),
            Degradation::SaltPepper(p) => Some((Self::SaltPepper, p.fraction)),
            Degradation::GaussianNoise(p) => Some((Self::GaussianNoise, p.sigma)),
            Degradation::MotionBlur(p) => Some((Self::MotionBlur, f64::from(p.length_px))),
            Degradation::Gamma(p) => Some((Self::Gamma, p.gamma)),
            Degradation::LowContrast(p) => Some((Self::Contrast, p.factor)),
            Degradation::Downscale(p) => Some((Self::Downscale, p.factor)),
            Degradation::Jpeg(p) => Some((Self::Jpeg, 100.0 - f64::from(p.quality))),
            _ => None,
        }
    }
}

/// One degradation at increasing severities (`vo.dose_response[]`): for example
/// `{"kind": "blur", "levels": [1, 2, 4]}`. The clean run is severity 0 and is always run
/// beside them, so a level is never 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeverityGrid {
    /// What is degraded.
    pub kind: SeverityKind,
    /// The severities, increasing, each above 0.
    pub levels: Vec<f64>,
}

impl SeverityGrid {
    /// The grid's degradations, one per level.
    pub fn degradations(&self) -> impl Iterator<Item = Degradation> + '_ {
        self.levels.iter().map(|&l| self.kind.at(l))
    }
}

impl Validate for SeverityGrid {
    fn validate(&self, v: &mut Validator) {
        if self.levels.is_empty() {
            v.error("levels", "at least one severity");
        }
        for (j, &level) in self.levels.iter().enumerate() {
            let key = format!("levels[{j}]");
            if !level.is_finite() || level <= 0.0 {
                v.error(
                    &key,
                    format!("{level}: a severity is above 0 (the clean run is severity 0)"),
                );
                continue;
            }
            if j > 0 && level <= self.levels[j - 1] {
                v.error(
                    &key,
                    format!(
                        "{level} after {}: the levels must increase",
                        self.levels[j - 1]
                    ),
                );
            }
            if self.kind == SeverityKind::MotionBlur && level.fract() != 0.0 {
                v.error(&key, format!("{level}: a length in whole pixels"));
                continue;
            }
            if self.kind == SeverityKind::Jpeg && (level.fract() != 0.0 || level >= 100.0) {
                v.error(
                    &key,
                    format!("{level}: the quality given up is a whole number below 100"),
                );
                continue;
            }
            v.nested(&key, &self.kind.at(level));
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::{from_json_str, BenchConfig};

    fn error_of(grid: &str) -> String {
        let text = format!(r#"{{"vo": {{"dose_response": [{grid}]}}}}"#);
        from_json_str::<BenchConfig>(&text, "study.json")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn a_grid_gives_one_degradation_per_level() {
        let config: BenchConfig = from_json_str(
            r#"{"vo": {"dose_response": [{"kind": "motion_blur", "levels": [3, 9]},
                                          {"kind": "gaussian_noise", "levels": [2.5]}]}}"#,
            "study.json",
        )
        .unwrap();
        let grids = &config.vo.dose_response;
        let blur: Vec<_> = grids[0].degradations().collect();
        assert_eq!(blur.len(), 2);
        assert_eq!(
            super::SeverityKind::of(&blur[1]),
            Some((super::SeverityKind::MotionBlur, 9.0))
        );
        assert!(grids[1].degradations().all(|d| d.is_random()));
        // Every kind's degradation maps back to its kind and level.
        for kind in [
            super::SeverityKind::Blur,
            super::SeverityKind::SaltPepper,
            super::SeverityKind::GaussianNoise,
            super::SeverityKind::MotionBlur,
            super::SeverityKind::Gamma,
            super::SeverityKind::Contrast,
            super::SeverityKind::Downscale,
            super::SeverityKind::Jpeg,
        ] {
            let level = if kind == super::SeverityKind::SaltPepper {
                0.25
            } else {
                3.0
            };
            assert_eq!(
                super::SeverityKind::of(&kind.at(level)),
                Some((kind, level))
            );
        }
    }

    #[test]
    fn negative_unsorted_and_impossible_levels_are_refused_naming_the_key() {
        let e = error_of(r#"{"kind": "blur", "levels": [1, -2]}"#);
        assert!(e.contains("vo.dose_response[0].levels[1]"), "{e}");
        assert!(e.contains("above 0"), "{e}");
        let e = error_of(r#"{"kind": "gaussian_noise", "levels": [4, 2]}"#);
        assert!(e.contains("vo.dose_response[0].levels[1]"), "{e}");
        assert!(e.contains("must increase"), "{e}");
        let e = error_of(r#"{"kind": "salt_pepper", "levels": [0.5, 2]}"#);
        assert!(e.contains("vo.dose_response[0].levels[1].fraction"), "{e}");
        let e = error_of(r#"{"kind": "motion_blur", "levels": [4]}"#);
        assert!(e.contains("vo.dose_response[0].levels[0].length_px"), "{e}");
        let e = error_of(r#"{"kind": "motion_blur", "levels": [2.5]}"#);
        assert!(e.contains("whole pixels"), "{e}");
        let e = error_of(r#"{"kind": "downscale", "levels": [2, 32]}"#);
        assert!(e.contains("vo.dose_response[0].levels[1].factor"), "{e}");
        let e = error_of(r#"{"kind": "contrast", "levels": [0.5]}"#);
        assert!(e.contains("vo.dose_response[0].levels[0].factor"), "{e}");
        let e = error_of(r#"{"kind": "jpeg", "levels": [50, 100]}"#);
        assert!(e.contains("vo.dose_response[0].levels[1]"), "{e}");
        assert!(e.contains("below 100"), "{e}");
        let e = error_of(r#"{"kind": "gamma", "levels": [2, 1.5]}"#);
        assert!(e.contains("must increase"), "{e}");
        let e = error_of(r#"{"kind": "blur", "levels": []}"#);
        assert!(e.contains("vo.dose_response[0].levels"), "{e}");
        let e = error_of(r#"{"kind": "fog", "levels": [1]}"#);
        assert!(
            e.contains("vo.dose_response[0].kind") || e.contains("fog"),
            "{e}"
        );
    }
}
