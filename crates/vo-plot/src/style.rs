//! The one style of every figure: a fixed colour and marker per detector, keyed by its
//! lower-case name (never by series order, so a detector looks the same in every figure and
//! keypoint overlay), ground truth in black dashes, reference lines in grey dots.
//!
//! Colours are the Okabe–Ito palette (Okabe & Ito 2008, "Color Universal Design"), which stays
//! distinguishable under the common colour-vision deficiencies; black is kept for the ground
//! truth.

/// An 8-bit sRGB colour.
pub type Rgb = [u8; 3];

/// The ground truth's colour.
pub const BLACK: Rgb = [0, 0, 0];
/// Okabe–Ito, in the palette's order after black.
pub const ORANGE: Rgb = [230, 159, 0];
/// Okabe–Ito sky blue.
pub const SKY_BLUE: Rgb = [86, 180, 233];
/// Okabe–Ito bluish green.
pub const BLUISH_GREEN: Rgb = [0, 158, 115];
/// Okabe–Ito yellow.
pub const YELLOW: Rgb = [240, 228, 66];
/// Okabe–Ito blue.
pub const BLUE: Rgb = [0, 114, 178];
/// Okabe–Ito vermillion.
pub const VERMILLION: Rgb = [213, 94, 0];
/// Okabe–Ito reddish purple.
pub const REDDISH_PURPLE: Rgb = [204, 121, 167];
/// Beyond the palette's seven hues: a dark grey for the eighth known detector, a lighter one
/// for names without a slot and for estimates of no named detector, a mid grey for reference
/// lines (budgets, thresholds).
pub const DARK_GREY: Rgb = [85, 85, 85];
/// Names without a slot, and estimates of no named detector.
pub const FALLBACK_GREY: Rgb = [140, 140, 140];
/// Reference lines (budgets, thresholds).
pub const REFERENCE_GREY: Rgb = [110, 110, 110];

/// A marker shape. Its outline (`Marker::outline`) is shared by the charts and the keypoint
/// overlays, so a detector's keypoints are drawn in its marker's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Marker {
    /// A circle, drawn filled in charts.
    Circle,
    /// A square, drawn filled in charts.
    Square,
    /// A triangle pointing up, drawn filled in charts.
    TriangleUp,
    /// A diamond, drawn filled in charts.
    Diamond,
    /// A triangle pointing down, drawn filled in charts.
    TriangleDown,
    /// A five-pointed star, drawn filled in charts.
    Star,
    /// Two diagonal strokes.
    Cross,
    /// A horizontal and a vertical stroke.
    Plus,
}

impl Marker {
    /// Every shape, in the order names without a slot are hashed onto.
    pub const ALL: [Marker; 8] = [
        Marker::Circle,
        Marker::Square,
        Marker::TriangleUp,
        Marker::Diamond,
        Marker::TriangleDown,
        Marker::Star,
        Marker::Cross,
        Marker::Plus,
    ];

    /// Whether the shape is an area (drawn filled in charts) rather than strokes.
    pub fn is_area(self) -> bool {
        !matches!(self, Marker::Cross | Marker::Plus)
    }

    /// The shape at radius `r` around (0, 0), y pointing down as on screen: closed polygons for
    /// the areas (the first vertex not repeated), open two-point strokes for cross and plus.
    pub fn outline(self, r: f64) -> Vec<Vec<(f64, f64)>> {
        let regular =
            |n: usize, start_deg: f64, radius: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
                (0..n)
                    .map(|k| {
                        let a = (start_deg + 360.0 * k as f64 / n as f64).to_radians();
                        (radius(k) * a.cos(), radius(k) * a.sin())
                    })
                    .collect()
            };
        match self {
            Marker::Circle => vec![regular(24, 0.0, &|_| r)],
            // Squares and diamonds drawn at the circle's area look as large as it.
            Marker::Square => vec![regular(4, 45.0, &|_| r * 1.15)],
            Marker::Diamond => vec![regular(4, 90.0, &|_| r * 1.25)],
            Marker::TriangleUp => vec![regular(3, -90.0, &|_| r * 1.3)],
            Marker::TriangleDown => vec![regular(3, 90.0, &|_| r * 1.3)],
            Marker::Star => vec![regular(10, -90.0, &|k| {
                if k % 2 == 0 {
                    r * 1.4
                } else {
                    r * 0.6
                }
            })],
            Marker::Cross => {
                let d = r * std::f64::consts::FRAC_1_SQRT_2 * 1.2;
                vec![vec![(-d, -d), (d, d)], vec![(-d, d), (d, -d)]]
            }
            Marker::Plus => {
                let d = r * 1.2;
                vec![vec![(-d, 0.0), (d, 0.0)], vec![(0.0, -d), (0.0, d)]]
            }
        }
    }
}

/// A detector's colour and marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DetectorStyle {
    /// The detector's colour.
    pub colour: Rgb,
    /// The detector's marker.
    pub marker: Marker,
}

/// The detectors with a slot of their own, by lower-case name. XFeat (a learned detector) has
/// one as well as OpenCV's seven.
pub const DETECTOR_STYLES: [(&str, DetectorStyle); 8] = [
    ("fast", style(VERMILLION, Marker::Circle)),
    ("gftt", style(BLUISH_GREEN, Marker::Square)),
    ("orb", style(BLUE, Marker::TriangleUp)),
    ("brisk", style(REDDISH_PURPLE, Marker::Diamond)),
    ("kaze", style(ORANGE, Marker::TriangleDown)),
    ("xfeat", style(SKY_BLUE, Marker::Star)),
    ("akaze", style(YELLOW, Marker::Cross)),
    ("sift", style(DARK_GREY, Marker::Plus)),
];

const fn style(colour: Rgb, marker: Marker) -> DetectorStyle {
    DetectorStyle { colour, marker }
}

/// The style of the detector called `name` (any case; its first word, so that a label such as
/// "XFeat (not in the paper)" styles as "xfeat"). A name without a slot gets the fallback grey
/// and a marker chosen by the name's bytes, so it is stable from figure to figure and run to run.
pub fn detector_style(name: &str) -> DetectorStyle {
    let key = name
        .split_whitespace()
        .next()
        .unwrap_or("")
        .to_ascii_lowercase();
    DETECTOR_STYLES
        .iter()
        .find(|(n, _)| *n == key)
        .map(|(_, s)| *s)
        .unwrap_or_else(|| {
            // FNV-1a: a fixed hash, unlike std's randomly seeded one.
            let mut hasher = fnv::FnvHasher::default();
            std::hash::Hasher::write(&mut hasher, key.as_bytes());
            let h = std::hash::Hasher::finish(&hasher);
            style(
                FALLBACK_GREY,
                Marker::ALL[(h % Marker::ALL.len() as u64) as usize],
            )
        })
}

/// How a line is stroked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dash {
    /// A continuous line.
    Solid,
    /// Dashes.
    Dashed,
    /// Dots.
    Dotted,
}

/// How one series is drawn: colour, line (or none, for scatter), marker, and the slot used to
/// stagger markers of overlapping lines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesStyle {
    /// Line and marker colour.
    pub colour: Rgb,
    /// `None`: points only.
    pub dash: Option<Dash>,
    /// Marker at each point; `None`: a line only.
    pub marker: Option<Marker>,
    /// Line width in logical pixels.
    pub width: f64,
}

impl SeriesStyle {
    /// A detector's line with its markers spaced along it.
    pub fn detector(name: &str) -> Self {
        let s = detector_style(name);
        Self {
            colour: s.colour,
            dash: Some(Dash::Solid),
            marker: Some(s.marker),
            width: 2.0,
        }
    }

    /// A detector's points without a line.
    pub fn detector_points(name: &str) -> Self {
        Self {
            dash: None,
            ..Self::detector(name)
        }
    }

    /// The ground truth: always black and dashed.
    pub fn ground_truth() -> Self {
        Self {
            colour: BLACK,
            dash: Some(Dash::Dashed),
            marker: None,
            width: 2.0,
        }
    }

    /// A reference level (a budget, a threshold): grey dots.
    pub fn reference() -> Self {
        Self {
            colour: REFERENCE_GREY,
            dash: Some(Dash::Dotted),
            marker: None,
            width: 2.0,
        }
    }

    /// An estimate of no named detector (e.g. `eval` of two files).
    pub fn estimate() -> Self {
        Self {
            colour: DARK_GREY,
            dash: Some(Dash::Solid),
            marker: None,
            width: 2.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_detector_slot_is_distinct_and_none_is_the_ground_truths_black() {
        for (i, (a, sa)) in DETECTOR_STYLES.iter().enumerate() {
            assert_ne!(sa.colour, BLACK, "{a}");
            assert_ne!(sa.colour, FALLBACK_GREY, "{a}");
            for (b, sb) in &DETECTOR_STYLES[i + 1..] {
                assert_ne!(sa.colour, sb.colour, "{a} and {b} share a colour");
                assert_ne!(sa.marker, sb.marker, "{a} and {b} share a marker");
            }
        }
    }

    #[test]
    fn styles_are_keyed_by_name_in_any_case_with_a_stable_fallback() {
        assert_eq!(detector_style("FAST"), detector_style("fast"));
        assert_eq!(detector_style(" Kaze "), detector_style("kaze"));
        assert_eq!(detector_style("xfeat").colour, SKY_BLUE);
        assert_eq!(
            detector_style("XFeat (not in the paper)"),
            detector_style("xfeat")
        );
        let unknown = detector_style("superpoint");
        assert_eq!(unknown.colour, FALLBACK_GREY);
        assert_eq!(unknown, detector_style("SuperPoint"));
        assert_eq!(SeriesStyle::ground_truth().colour, BLACK);
        assert_eq!(SeriesStyle::ground_truth().dash, Some(Dash::Dashed));
    }

    #[test]
    fn outlines_have_their_radius_and_shape() {
        for m in Marker::ALL {
            let parts = m.outline(10.0);
            let far = parts
                .iter()
                .flatten()
                .map(|(x, y)| x.hypot(*y))
                .fold(0.0, f64::max);
            assert!(far > 9.0 && far < 15.0, "{m:?}: {far}");
            assert_eq!(m.is_area(), parts.len() == 1, "{m:?}");
        }
        assert_eq!(Marker::Square.outline(1.0)[0].len(), 4);
        assert_eq!(Marker::TriangleUp.outline(1.0)[0].len(), 3);
        // Up points up: its first vertex has the smallest y.
        assert!(Marker::TriangleUp.outline(1.0)[0][0].1 < -1.0);
    }
}
