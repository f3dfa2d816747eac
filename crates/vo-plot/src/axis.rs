//! Axes: linear, log or categorical scales, tick positions a reader can use (integers for
//! frames and counts, 1–2–5 steps, decades on log axes) and numbers with thousands separators.

/// How an axis maps values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// Values as they are.
    Linear,
    /// Base-10 logarithm of the values.
    Log10,
    /// Log when every value is positive and the largest is more than
    /// [`AUTO_LOG_SPAN`] times the smallest, linear otherwise.
    Auto,
}

/// The span (largest / smallest) above which [`Scale::Auto`] chooses a log axis.
pub const AUTO_LOG_SPAN: f64 = 10.0;

/// One axis: its title (with the unit, e.g. "time (ms)"), scale, and whether its values are
/// whole numbers (frames, counts), which keeps its ticks on integers.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The title under or beside the axis, with its unit.
    pub label: String,
    /// How values map onto it.
    pub scale: Scale,
    /// Whether ticks stay on whole numbers.
    pub integer: bool,
}

impl Axis {
    /// A linear, non-integer axis titled `label`.
    pub fn new(label: impl Into<String>) -> Self {
        Self {
            label: label.into(),
            scale: Scale::Linear,
            integer: false,
        }
    }
}

/// Whether values drawn on a `scale` axis end up on a log axis.
pub fn resolves_to_log(scale: Scale, values: impl IntoIterator<Item = f64>) -> bool {
    match scale {
        Scale::Linear => false,
        Scale::Log10 => true,
        Scale::Auto => {
            let (mut lo, mut hi, mut any) = (f64::MAX, f64::MIN, false);
            for v in values.into_iter().filter(|v| v.is_finite()) {
                if v <= 0.0 {
                    return false;
                }
                (lo, hi, any) = (lo.min(v), hi.max(v), true);
            }
            any && hi / lo > AUTO_LOG_SPAN
        }
    }
}

/// `v` with `decimals` decimals and a comma between thousands ("12,345.6"); no "-0".
pub fn format_number(v: f64, decimals: usize) -> String {
    let text = format!("{:.*}", decimals, v.abs());
    let (int, frac) = match text.split_once('.') {
        Some((i, f)) => (i, Some(f)),
        None => (text.as_str(), None),
    };
    let mut grouped = String::new();
    for (i, c) in int.chars().enumerate() {
        if i > 0 && (int.len() - i) % 3 == 0 {
            grouped.push(',');
        }
        grouped.push(c);
    }
    let zero = text.chars().all(|c| c == '0' || c == '.');
    let mut out = String::new();
    if v < 0.0 && !zero {
        out.push('-');
    }
    out.push_str(&grouped);
    if let Some(f) = frac {
        out.push('.');
        out.push_str(f);
    }
    out
}

/// Ticks of a linear axis over `lo..hi`: about `target` of them on a 1, 2 or 5 × 10^k step
/// (at least 1 on an integer axis), with the decimals that step needs.
pub fn linear_ticks(lo: f64, hi: f64, target: usize, integer: bool) -> (Vec<f64>, usize) {
    let span = (hi - lo).abs().max(f64::MIN_POSITIVE);
    let raw = span / target.max(1) as f64;
    let magnitude = 10f64.powf(raw.log10().floor());
    let n = raw / magnitude;
    let mut step = magnitude
        * if n < 1.5 {
            1.0
        } else if n < 3.0 {
            2.0
        } else if n < 7.0 {
            5.0
        } else {
            10.0
        };
    if integer {
        step = step.round().max(1.0);
    }
    let decimals = if integer {
        0
    } else {
        (-step.log10().floor()).max(0.0) as usize
    };
    let mut ticks = Vec::new();
    let mut k = (lo / step).ceil();
    while k * step <= hi + step * 1e-9 {
        // k·step rather than repeated addition: no accumulated rounding.
        ticks.push(k * step);
        k += 1.0;
    }
    (ticks, decimals)
}

/// Ticks of a log axis whose range is `lo..hi` in log10 units: the decades, and 2× and 5×
/// when fewer than three decades are in range. Also returns the light grid (2…9 × 10^k).
pub fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let decades: Vec<i32> = ((lo.floor() as i32)..=(hi.ceil() as i32)).collect();
    let within = |v: &f64| *v >= lo - 1e-9 && *v <= hi + 1e-9;
    let mut bold: Vec<f64> = decades
        .iter()
        .map(|&k| f64::from(k))
        .filter(within)
        .collect();
    if bold.len() < 3 {
        bold = decades
            .iter()
            .flat_map(|&k| [1.0f64, 2.0, 5.0].map(|m| m.log10() + f64::from(k)))
            .filter(within)
            .collect();
    }
    let light = decades
        .iter()
        .flat_map(|&k| (2..=9).map(move |m| f64::from(m).log10() + f64::from(k)))
        .filter(within)
        .collect();
    (bold, light)
}

/// The label of a log-axis tick at `exponent` (log10 units): the plain value, with the
/// decimals a value under 1 needs.
pub fn log_tick_label(exponent: f64) -> String {
    let v = 10f64.powf(exponent);
    let decimals = if v < 1.0 {
        (-v.log10().floor()).max(0.0) as usize
    } else {
        0
    };
    format_number(v, decimals)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_get_thousands_separators() {
        assert_eq!(format_number(1234567.0, 0), "1,234,567");
        assert_eq!(format_number(-1234.5, 1), "-1,234.5");
        assert_eq!(format_number(999.0, 0), "999");
        assert_eq!(format_number(-0.0001, 2), "0.00");
        assert_eq!(format_number(0.25, 2), "0.25");
    }

    #[test]
    fn integer_axes_tick_on_integers_only() {
        // 0–10 frames would get 0.5 steps on a plain axis.
        let (ticks, decimals) = linear_ticks(0.0, 4.0, 8, true);
        assert_eq!(ticks, vec![0.0, 1.0, 2.0, 3.0, 4.0]);
        assert_eq!(decimals, 0);
        let (ticks, _) = linear_ticks(-0.3, 159.7, 8, true);
        assert_eq!(ticks.first(), Some(&0.0));
        assert!(ticks.iter().all(|t| t.fract() == 0.0), "{ticks:?}");
        assert!(ticks.len() >= 5 && ticks.len() <= 12, "{ticks:?}");
        let (ticks, decimals) = linear_ticks(0.0, 1.0, 5, false);
        assert_eq!(ticks.len(), 6);
        assert_eq!(decimals, 1);
    }

    #[test]
    fn auto_scale_goes_log_past_a_tenfold_span() {
        assert!(!resolves_to_log(Scale::Auto, [100.0, 900.0]));
        assert!(resolves_to_log(Scale::Auto, [100.0, 1001.0]));
        assert!(!resolves_to_log(Scale::Auto, [0.0, 1000.0]));
        assert!(resolves_to_log(Scale::Log10, [1.0]));
        let (bold, light) = log_ticks(0.0, 3.5);
        assert_eq!(bold, vec![0.0, 1.0, 2.0, 3.0]);
        assert_eq!(
            light.len(),
            8 * 3 + 2,
            "2…9 in three decades, 2 and 3 × 1000"
        );
        let (bold, _) = log_ticks(1.0, 2.0);
        assert_eq!(bold.len(), 4, "10, 20, 50, 100: {bold:?}");
        assert_eq!(log_tick_label(3.0), "1,000");
        assert_eq!(log_tick_label(-1.0), "0.1");
    }
}
