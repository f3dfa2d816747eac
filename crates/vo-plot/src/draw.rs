//! Drawing primitives in the figures' style, shared by the charts and the frame pictures: fonts,
//! titles, markers, and polylines clipped to the plot and dashed. Every size is in logical
//! pixels, scaled by `s` (1 for the SVG, [`crate::PNG_SCALE`] for the PNG).

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use crate::style::{Dash, Marker, Rgb};

/// The font family of every text.
const FONT: &str = "sans-serif";
/// Second and later lines of a title.
const SUBTITLE_FONT: f64 = 18.0;

pub(crate) type DrawResult<T = ()> = Result<T, String>;

pub(crate) fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

pub(crate) fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

pub(crate) fn px(v: f64, s: f64) -> u32 {
    (v * s).round().max(1.0) as u32
}

pub(crate) fn font(size: f64, s: f64) -> TextStyle<'static> {
    (FONT, size * s).into_font().color(&BLACK)
}

/// Draws the title lines (the first large, the rest smaller); returns the area below.
pub(crate) fn titled<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    first_size: f64,
    s: f64,
) -> DrawResult<DrawingArea<DB, Shift>> {
    let mut rest = area.clone();
    for (i, line) in title.lines().enumerate() {
        let size = if i == 0 { first_size } else { SUBTITLE_FONT };
        rest = rest.titled(line, font(size, s)).map_err(err)?;
    }
    Ok(rest)
}

/// A marker at `at` (in `area`'s coordinates), `r` logical px, filled where it is an area.
pub(crate) fn draw_marker<DB: DrawingBackend, CT: CoordTranslate>(
    area: &DrawingArea<DB, CT>,
    at: CT::From,
    marker: Marker,
    r: f64,
    colour: Rgb,
    s: f64,
) -> DrawResult {
    let c = rgb(colour);
    let parts: Vec<Vec<(i32, i32)>> = marker
        .outline(r * s)
        .into_iter()
        .map(|p| {
            p.into_iter()
                .map(|(x, y)| (x.round() as i32, y.round() as i32))
                .collect()
        })
        .collect();
    if marker == Marker::Circle {
        let e = EmptyElement::at(at) + Circle::new((0, 0), (r * s).round() as i32, c.filled());
        return area.draw(&e).map_err(err);
    }
    if marker.is_area() {
        let e = EmptyElement::at(at) + Polygon::new(parts[0].clone(), c.filled());
        return area.draw(&e).map_err(err);
    }
    let stroke = c.stroke_width(px(2.0, s));
    let e = EmptyElement::at(at)
        + PathElement::new(parts[0].clone(), stroke)
        + PathElement::new(parts[1].clone(), stroke);
    area.draw(&e).map_err(err)
}

/// Liang–Barsky: the parts of a polyline inside the rectangle.
pub fn clip_polyline(
    points: &[(f64, f64)],
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Vec<Vec<(f64, f64)>> {
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let inside = |(x, y): (f64, f64)| x >= x0 && x <= x1 && y >= y0 && y <= y1;
    if points.len() == 1 && inside(points[0]) {
        return vec![points.to_vec()];
    }
    for w in points.windows(2) {
        let ((ax, ay), (bx, by)) = (w[0], w[1]);
        let (dx, dy) = (bx - ax, by - ay);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        let mut visible = true;
        for (p, q) in [(-dx, ax - x0), (dx, x1 - ax), (-dy, ay - y0), (dy, y1 - ay)] {
            if p == 0.0 {
                if q < 0.0 {
                    visible = false;
                    break;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        if !visible || t0 > t1 {
            if !current.is_empty() {
                runs.push(std::mem::take(&mut current));
            }
            continue;
        }
        let a = (ax + t0 * dx, ay + t0 * dy);
        let b = (ax + t1 * dx, ay + t1 * dy);
        if current.is_empty() || t0 > 0.0 {
            if !current.is_empty() {
                runs.push(std::mem::take(&mut current));
            }
            current.push(a);
        }
        current.push(b);
        if t1 < 1.0 {
            runs.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        runs.push(current);
    }
    runs
}

pub(crate) fn draw_path<DB: DrawingBackend, CT: CoordTranslate<From = (f64, f64)>>(
    area: &DrawingArea<DB, CT>,
    points: Vec<(f64, f64)>,
    colour: Rgb,
    dash: Dash,
    width: f64,
    s: f64,
) -> DrawResult {
    let style = ShapeStyle {
        color: rgb(colour).to_rgba(),
        filled: false,
        stroke_width: px(width, s),
    };
    match dash {
        Dash::Solid => area.draw(&PathElement::new(points, style)).map_err(err),
        Dash::Dashed => area
            .draw(&DashedPathElement::new(
                points,
                px(9.0, s),
                px(6.0, s),
                style,
            ))
            .map_err(err),
        Dash::Dotted => area
            .draw(&DashedPathElement::new(
                points,
                px(2.5, s),
                px(5.0, s),
                style,
            ))
            .map_err(err),
    }
}
