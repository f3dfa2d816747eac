//! The figure kinds (line/scatter charts, grouped bar charts, panels of charts) and their
//! drawing on plotters. Every size below is in logical pixels: the SVG is drawn at scale 1,
//! the PNG at [`PNG_SCALE`], so both have the same layout.

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use crate::axis::{self, Axis, Scale};
use crate::draw::{clip_polyline, draw_marker, draw_path, err, font, px, rgb, titled, DrawResult};
use crate::error::PlotError;
use crate::style::{Dash, Rgb, SeriesStyle};

/// Logical size of a chart unless set otherwise (the SVG's size; the PNG is twice it).
pub const DEFAULT_SIZE: (u32, u32) = (1000, 750);
/// The PNG's pixels per logical pixel: print quality at the SVG's layout.
pub const PNG_SCALE: u32 = 2;
/// Empty space added around the data on each side, as a fraction of its range.
const RANGE_PADDING: f64 = 0.05;
/// Half-width of the axis range used when all values along an axis are equal.
const FLAT_RANGE_HALF_WIDTH: f64 = 1.0;
const X_LABEL_AREA: f64 = 55.0;
const Y_LABEL_AREA: f64 = 95.0;
const MARGIN: f64 = 15.0;
pub(crate) const TITLE_FONT: f64 = 24.0;
pub(crate) const PANEL_TITLE_FONT: f64 = 18.0;
const TICK_FONT: f64 = 15.0;
const AXIS_TITLE_FONT: f64 = 18.0;
const LEGEND_FONT: f64 = 16.0;
const LEGEND_ROW: f64 = 26.0;
const LEGEND_SAMPLE: f64 = 40.0;
const MARKER_RADIUS: f64 = 5.0;
/// Markers drawn along a line with more points than this (evenly spaced); fewer: one a point.
const MARKERS_PER_LINE: usize = 12;
/// Target tick count per axis.
const TICKS: usize = 8;
/// Axes in a near-black, so black lines in a figure are the ground truth's alone.
const AXIS_GREY: Rgb = [45, 45, 45];

/// One named series of (x, y) points with its style.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// The (x, y) points in data units, in drawing order.
    pub points: Vec<(f64, f64)>,
    /// Colour, line and marker.
    pub style: SeriesStyle,
}

/// A horizontal reference line across the whole x range (a budget, a threshold).
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Legend text.
    pub name: String,
    /// Height of the line (data units).
    pub y: f64,
}

/// A line or scatter chart: a title (a second line, after '\n', is drawn smaller: the dataset
/// and sequence), two axes, series, reference lines; optionally categorical x (the points'
/// x is the category index), equal aspect (maps), fixed ranges (a zoom) and a highlighted
/// rectangle (where a zoom panel looks).
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    /// Title; a second line after '\n' is drawn smaller.
    pub title: String,
    /// The horizontal axis.
    pub x: Axis,
    /// The vertical axis.
    pub y: Axis,
    /// The series, drawn in order.
    pub series: Vec<Series>,
    /// Horizontal reference lines.
    pub references: Vec<Reference>,
    /// Category names for a categorical x axis (a point's x is its category's index).
    pub categories: Option<Vec<String>>,
    /// Whether a unit is as long on x as on y (maps).
    pub equal_aspect: bool,
    /// Fixed x range (data units), instead of one fitted to the data.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range (data units), instead of one fitted to the data.
    pub y_range: Option<(f64, f64)>,
    /// A rectangle outlined in black, as ((x0, x1), (y0, y1)) in data units.
    pub highlight: Option<((f64, f64), (f64, f64))>,
    /// Size (logical pixels: the SVG's; the PNG is larger by `PNG_SCALE`).
    pub size: (u32, u32),
    /// Radius of the points' markers (logical px): smaller for dense point clouds.
    pub marker_radius: f64,
}

/// Bars per detector, grouped by category (Figs. 8–10).
#[derive(Debug, Clone, PartialEq)]
pub struct BarChart {
    /// Title; a second line after '\n' is drawn smaller.
    pub title: String,
    /// What the groups are ("scene", "image").
    pub group_label: String,
    /// The value axis.
    pub y: Axis,
    /// The group names, left to right.
    pub groups: Vec<String>,
    /// (legend name, colour, one value per group).
    pub bars: Vec<(String, Rgb, Vec<Option<f64>>)>,
    /// Size (logical pixels).
    pub size: (u32, u32),
}

/// Charts side by side under one title (small multiples, a zoom beside the whole).
#[derive(Debug, Clone, PartialEq)]
pub struct Panels {
    /// Title above all panels.
    pub title: String,
    /// Panels per row.
    pub columns: usize,
    /// The panels, row by row.
    pub charts: Vec<Chart>,
    /// Size of the whole figure (logical pixels).
    pub size: (u32, u32),
}

/// Anything that is written as one PNG and one SVG.
#[derive(Debug, Clone, PartialEq)]
pub enum Figure {
    /// A line or scatter chart.
    Chart(Chart),
    /// A bar chart.
    Bars(BarChart),
    /// Charts side by side.
    Panels(Panels),
}

impl From<Chart> for Figure {
    fn from(c: Chart) -> Self {
        Figure::Chart(c)
    }
}
impl From<BarChart> for Figure {
    fn from(c: BarChart) -> Self {
        Figure::Bars(c)
    }
}
impl From<Panels> for Figure {
    fn from(c: Panels) -> Self {
        Figure::Panels(c)
    }
}

impl Chart {
    /// An empty chart with its title and axis titles, linear axes and the default size.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x: Axis::new(x_label),
            y: Axis::new(y_label),
            series: Vec::new(),
            references: Vec::new(),
            categories: None,
            equal_aspect: false,
            x_range: None,
            y_range: None,
            highlight: None,
            size: DEFAULT_SIZE,
            marker_radius: MARKER_RADIUS,
        }
    }

    /// Markers of this radius (logical px) instead of the default, for dense point clouds.
    pub fn marker_radius(mut self, r: f64) -> Self {
        self.marker_radius = r;
        self
    }

    /// Adds a series drawn in `style`.
    pub fn series(
        mut self,
        name: impl Into<String>,
        points: Vec<(f64, f64)>,
        style: SeriesStyle,
    ) -> Self {
        self.series.push(Series {
            name: name.into(),
            points,
            style,
        });
        self
    }

    /// A detector's line in its own colour and marker; `name` is the legend text, `detector`
    /// the name its style is keyed by.
    pub fn detector(
        self,
        detector: &str,
        name: impl Into<String>,
        points: Vec<(f64, f64)>,
    ) -> Self {
        self.series(name, points, SeriesStyle::detector(detector))
    }

    /// The ground truth, black and dashed.
    pub fn ground_truth(self, points: Vec<(f64, f64)>) -> Self {
        self.series("ground truth", points, SeriesStyle::ground_truth())
    }

    /// Adds a horizontal reference line at `y` (data units), labelled `name`.
    pub fn reference(mut self, name: impl Into<String>, y: f64) -> Self {
        self.references.push(Reference {
            name: name.into(),
            y,
        });
        self
    }

    /// Keeps the x ticks on whole numbers.
    pub fn x_integer(mut self) -> Self {
        self.x.integer = true;
        self
    }

    /// Keeps the y ticks on whole numbers.
    pub fn y_integer(mut self) -> Self {
        self.y.integer = true;
        self
    }

    /// Sets the y axis's scale.
    pub fn y_scale(mut self, scale: Scale) -> Self {
        self.y.scale = scale;
        self
    }

    /// Categorical x: a point's x is the index of its category in `names`.
    pub fn categories(mut self, names: Vec<String>) -> Self {
        self.categories = Some(names);
        self
    }

    /// Makes a unit as long on x as on y.
    pub fn equal_aspect(mut self) -> Self {
        self.equal_aspect = true;
        self
    }

    /// Fixed axis ranges (data units); what falls outside is clipped.
    pub fn window(mut self, x: (f64, f64), y: (f64, f64)) -> Self {
        self.x_range = Some(x);
        self.y_range = Some(y);
        self
    }

    /// Sets the size (logical pixels).
    pub fn size(mut self, w: u32, h: u32) -> Self {
        self.size = (w, h);
        self
    }

    fn finite_points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    }

    /// Whether the y axis is drawn on a log scale (a [`Scale::Auto`] resolved on the data).
    pub fn y_is_log(&self) -> bool {
        axis::resolves_to_log(
            self.y.scale,
            self.finite_points()
                .map(|p| p.1)
                .chain(self.references.iter().map(|r| r.y)),
        )
    }

    /// The axis ranges in drawn units (log10 of y on a log axis) for a plotting area of
    /// `w`×`h` px: the data padded, widened where flat, and for equal aspect widened along
    /// one axis so a unit is as long on both.
    pub(crate) fn ranges(&self, w: f64, h: f64) -> Option<((f64, f64), (f64, f64))> {
        let log = self.y_is_log();
        let ty = |y: f64| if log { y.log10() } else { y };
        let pts: Vec<(f64, f64)> = self
            .finite_points()
            .map(|(x, y)| (x, ty(y)))
            .filter(|(_, y)| y.is_finite())
            .collect();
        if pts.is_empty() {
            return None;
        }
        let pad = |lo: f64, hi: f64| {
            if hi - lo <= 0.0 {
                (lo - FLAT_RANGE_HALF_WIDTH, hi + FLAT_RANGE_HALF_WIDTH)
            } else {
                let p = (hi - lo) * RANGE_PADDING;
                (lo - p, hi + p)
            }
        };
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in &pts {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        for r in &self.references {
            let y = ty(r.y);
            if y.is_finite() {
                (y0, y1) = (y0.min(y), y1.max(y));
            }
        }
        let mut x = match &self.categories {
            Some(c) => (-0.5, c.len().max(1) as f64 - 0.5),
            None => pad(x0, x1),
        };
        let mut y = pad(y0, y1);
        if let Some(r) = self.x_range {
            x = r;
        }
        if let Some((lo, hi)) = self.y_range {
            y = (ty(lo), ty(hi));
        }
        if self.equal_aspect {
            let per_px = ((x.1 - x.0) / w).max((y.1 - y.0) / h);
            let widen = |(lo, hi): (f64, f64), px: f64| {
                let mid = 0.5 * (lo + hi);
                (mid - 0.5 * per_px * px, mid + 0.5 * per_px * px)
            };
            (x, y) = (widen(x, w), widen(y, h));
        }
        Some((x, y))
    }
}

impl BarChart {
    /// An empty bar chart: its title, what the groups are, the value axis's title and the group names.
    pub fn new(
        title: impl Into<String>,
        group_label: impl Into<String>,
        y_label: impl Into<String>,
        groups: Vec<String>,
    ) -> Self {
        Self {
            title: title.into(),
            group_label: group_label.into(),
            y: Axis::new(y_label),
            groups,
            bars: Vec::new(),
            size: DEFAULT_SIZE,
        }
    }

    /// A detector's bars (one value per group, `None` where it has none).
    pub fn detector(
        mut self,
        detector: &str,
        name: impl Into<String>,
        values: Vec<Option<f64>>,
    ) -> Self {
        self.bars.push((
            name.into(),
            crate::style::detector_style(detector).colour,
            values,
        ));
        self
    }

    /// Sets the value axis's scale.
    pub fn y_scale(mut self, scale: Scale) -> Self {
        self.y.scale = scale;
        self
    }

    /// Keeps the value ticks on whole numbers.
    pub fn y_integer(mut self) -> Self {
        self.y.integer = true;
        self
    }

    fn values(&self) -> impl Iterator<Item = f64> + '_ {
        self.bars
            .iter()
            .flat_map(|(_, _, v)| v.iter().flatten().copied())
            .filter(|v| v.is_finite())
    }

    /// Whether the value axis is drawn on a log scale (a [`Scale::Auto`] resolved on the values).
    pub fn y_is_log(&self) -> bool {
        axis::resolves_to_log(self.y.scale, self.values())
    }

    /// Each bar as (group, series, x0, x1 in group units, value).
    pub fn layout(&self) -> Vec<(usize, usize, f64, f64, f64)> {
        let n = self.bars.len().max(1) as f64;
        // 15 % of each group's width is left empty on either side.
        let width = 0.7 / n;
        let mut out = Vec::new();
        for (s, (_, _, values)) in self.bars.iter().enumerate() {
            for (g, v) in values.iter().enumerate().take(self.groups.len()) {
                if let Some(v) = v.filter(|v| v.is_finite()) {
                    let x0 = g as f64 - 0.35 + s as f64 * width;
                    out.push((g, s, x0, x0 + width, v));
                }
            }
        }
        out
    }
}

impl Panels {
    /// Panels in `columns` columns, each `panel` logical px, with room for the title.
    pub fn new(
        title: impl Into<String>,
        columns: usize,
        panel: (u32, u32),
        charts: Vec<Chart>,
    ) -> Self {
        let columns = columns.max(1);
        let rows = charts.len().div_ceil(columns).max(1) as u32;
        Self {
            title: title.into(),
            columns,
            size: (panel.0 * columns as u32, panel.1 * rows + 70),
            charts,
        }
    }
}

/// What a legend entry shows.
pub(crate) enum Sample {
    Line(SeriesStyle),
    Bar(Rgb),
}

/// The legend height for `entries` laid out in rows across `width` px.
fn legend_layout<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, Sample)],
    s: f64,
) -> DrawResult<Vec<(i32, i32)>> {
    let (w, _) = area.dim_in_pixel();
    let style = font(LEGEND_FONT, s);
    let (mut x, mut y) = ((MARGIN * s) as i32, 0i32);
    let mut at = Vec::new();
    for (name, _) in entries {
        let (tw, _) = area.estimate_text_size(name, &style).map_err(err)?;
        let width = ((LEGEND_SAMPLE + 8.0 + 24.0) * s) as i32 + tw as i32;
        if x + width > w as i32 && x > (MARGIN * s) as i32 {
            x = (MARGIN * s) as i32;
            y += (LEGEND_ROW * s) as i32;
        }
        at.push((x, y));
        x += width;
    }
    Ok(at)
}

fn legend_height<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, Sample)],
    s: f64,
) -> DrawResult<u32> {
    if entries.is_empty() {
        return Ok(0);
    }
    let at = legend_layout(area, entries, s)?;
    let rows = at.last().map(|p| p.1).unwrap_or(0) as f64 / (LEGEND_ROW * s) + 1.0;
    Ok(((rows * LEGEND_ROW + 10.0) * s) as u32)
}

pub(crate) fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, Sample)],
    s: f64,
) -> DrawResult {
    let at = legend_layout(area, entries, s)?;
    let style = font(LEGEND_FONT, s).pos(plotters::style::text_anchor::Pos::new(
        plotters::style::text_anchor::HPos::Left,
        plotters::style::text_anchor::VPos::Center,
    ));
    let mid = (LEGEND_ROW * s / 2.0) as i32;
    let sample = (LEGEND_SAMPLE * s) as i32;
    for ((name, kind), (x, y)) in entries.iter().zip(at) {
        let cy = y + mid;
        match kind {
            Sample::Line(st) => {
                if let Some(d) = st.dash {
                    let style = ShapeStyle {
                        color: rgb(st.colour).to_rgba(),
                        filled: false,
                        stroke_width: px(st.width, s),
                    };
                    let path = vec![(x, cy), (x + sample, cy)];
                    match d {
                        Dash::Solid => area.draw(&PathElement::new(path, style)),
                        Dash::Dashed => {
                            area.draw(&DashedPathElement::new(path, px(9.0, s), px(6.0, s), style))
                        }
                        Dash::Dotted => {
                            area.draw(&DashedPathElement::new(path, px(2.5, s), px(5.0, s), style))
                        }
                    }
                    .map_err(err)?;
                }
                if let Some(m) = st.marker {
                    draw_marker(area, (x + sample / 2, cy), m, MARKER_RADIUS, st.colour, s)?;
                }
            }
            Sample::Bar(c) => {
                let h = (7.0 * s) as i32;
                area.draw(&Rectangle::new(
                    [(x + sample / 4, cy - h), (x + 3 * sample / 4, cy + h)],
                    rgb(*c).filled(),
                ))
                .map_err(err)?;
            }
        }
        area.draw(&Text::new(
            name.clone(),
            (x + sample + (8.0 * s) as i32, cy),
            style.clone(),
        ))
        .map_err(err)?;
    }
    Ok(())
}

/// Ticks and their labels for one axis over `range` (drawn units).
struct Ticks {
    bold: Vec<f64>,
    light: Vec<f64>,
    labels: Box<dyn Fn(&f64) -> String>,
}

fn ticks(axis: &Axis, range: (f64, f64), log: bool, categories: Option<&[String]>) -> Ticks {
    if let Some(names) = categories {
        let names: Vec<String> = names.to_vec();
        return Ticks {
            bold: (0..names.len()).map(|i| i as f64).collect(),
            light: Vec::new(),
            labels: Box::new(move |v| {
                let i = v.round();
                if (v - i).abs() < 1e-6 && i >= 0.0 {
                    names.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            }),
        };
    }
    if log {
        let (bold, light) = axis::log_ticks(range.0, range.1);
        return Ticks {
            bold,
            light,
            labels: Box::new(|v| axis::log_tick_label(*v)),
        };
    }
    let (bold, decimals) = axis::linear_ticks(range.0, range.1, TICKS, axis.integer);
    Ticks {
        bold,
        light: Vec::new(),
        labels: Box::new(move |v| axis::format_number(*v, decimals)),
    }
}

/// The plotting area's size for a chart drawn in `area` (after the title and legend).
fn plot_size(w: u32, h: u32, s: f64) -> (f64, f64) {
    (
        (f64::from(w) - (Y_LABEL_AREA + 2.0 * MARGIN) * s).max(1.0),
        (f64::from(h) - (X_LABEL_AREA + 2.0 * MARGIN) * s).max(1.0),
    )
}

/// A linear f64 axis whose ticks (bold) and grid (light) are given: plotters' own f64 axis
/// chooses its ticks and, unlike this, cannot take a label formatter with given key points.
struct KeyedAxis {
    range: (f64, f64),
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl Ranged for KeyedAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let (lo, hi) = self.range;
        if hi == lo {
            return (limit.0 + limit.1) / 2;
        }
        let t = (v - lo) / (hi - lo);
        limit.0 + (f64::from(limit.1 - limit.0) * t).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.range.0..self.range.1
    }
}

type Plot<'a, DB> = ChartContext<'a, DB, Cartesian2d<KeyedAxis, KeyedAxis>>;

/// Builds the cartesian area in `area` and draws its grid, ticks and axis titles.
fn draw_axes<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: (&Axis, (f64, f64), Ticks),
    y: (&Axis, (f64, f64), Ticks),
    categorical_x: bool,
    s: f64,
) -> DrawResult<Plot<'a, DB>> {
    let (x_axis, xr, xt) = x;
    let (y_axis, yr, yt) = y;
    let mut plot = ChartBuilder::on(area)
        .margin(px(MARGIN, s))
        .x_label_area_size(px(X_LABEL_AREA, s))
        .y_label_area_size(px(Y_LABEL_AREA, s))
        .build_cartesian_2d(
            KeyedAxis {
                range: xr,
                bold: xt.bold.clone(),
                light: xt.light.clone(),
            },
            KeyedAxis {
                range: yr,
                bold: yt.bold.clone(),
                light: yt.light.clone(),
            },
        )
        .map_err(err)?;
    let mut mesh = plot.configure_mesh();
    mesh.x_desc(&x_axis.label)
        .y_desc(&y_axis.label)
        .x_label_formatter(&*xt.labels)
        .y_label_formatter(&*yt.labels)
        .label_style(font(TICK_FONT, s))
        .axis_desc_style(font(AXIS_TITLE_FONT, s))
        .bold_line_style(RGBColor(205, 205, 205).stroke_width(px(1.0, s)))
        .light_line_style(RGBColor(235, 235, 235).stroke_width(px(1.0, s)))
        .axis_style(RGBColor(AXIS_GREY[0], AXIS_GREY[1], AXIS_GREY[2]).stroke_width(px(1.0, s)));
    if categorical_x {
        // Groups are labelled, not measured: no vertical grid through them.
        mesh.disable_x_mesh();
    }
    mesh.draw().map_err(err)?;
    Ok(plot)
}

pub(crate) fn draw_chart<DB: DrawingBackend>(
    chart: &Chart,
    area: &DrawingArea<DB, Shift>,
    title_size: f64,
    s: f64,
) -> DrawResult<bool> {
    let body = titled(area, &chart.title, title_size, s)?;
    let entries: Vec<(String, Sample)> = chart
        .series
        .iter()
        .filter(|se| !se.name.is_empty())
        .map(|se| (se.name.clone(), Sample::Line(se.style)))
        .chain(
            chart
                .references
                .iter()
                .map(|r| (r.name.clone(), Sample::Line(SeriesStyle::reference()))),
        )
        .collect();
    let (w, h) = body.dim_in_pixel();
    let lh = legend_height(&body, &entries, s)?;
    let (plot_area, legend_area) = body.split_vertically(h.saturating_sub(lh));
    let (pw, ph) = plot_size(w, h.saturating_sub(lh), s);
    let Some((xr, yr)) = chart.ranges(pw, ph) else {
        return Ok(false);
    };
    let log = chart.y_is_log();
    let xt = ticks(&chart.x, xr, false, chart.categories.as_deref());
    let yt = ticks(&chart.y, yr, log, None);
    let plot = draw_axes(
        &plot_area,
        (&chart.x, xr, xt),
        (&chart.y, yr, yt),
        chart.categories.is_some(),
        s,
    )?;
    let pa = plot.plotting_area();
    let ty = |y: f64| if log { y.log10() } else { y };
    for r in &chart.references {
        let st = SeriesStyle::reference();
        draw_path(
            pa,
            vec![(xr.0, ty(r.y)), (xr.1, ty(r.y))],
            st.colour,
            Dash::Dotted,
            st.width,
            s,
        )?;
    }
    for (slot, series) in chart.series.iter().enumerate() {
        let pts: Vec<(f64, f64)> = series
            .points
            .iter()
            .map(|&(x, y)| (x, ty(y)))
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        if let Some(dash) = series.style.dash {
            for run in clip_polyline(&pts, xr, yr) {
                draw_path(pa, run, series.style.colour, dash, series.style.width, s)?;
            }
        }
        if let Some(m) = series.style.marker {
            let inside = |&(x, y): &(f64, f64)| x >= xr.0 && x <= xr.1 && y >= yr.0 && y <= yr.1;
            let marked: Vec<(f64, f64)> = if series.style.dash.is_none()
                || pts.len() <= MARKERS_PER_LINE
            {
                pts.clone()
            } else {
                // Evenly spaced, each series shifted so overlapping lines' markers alternate.
                let shift = (slot as f64 * 0.381_966).fract();
                (0..MARKERS_PER_LINE)
                    .map(|k| {
                        let i = ((k as f64 + shift) * pts.len() as f64 / MARKERS_PER_LINE as f64)
                            as usize;
                        pts[i.min(pts.len() - 1)]
                    })
                    .collect()
            };
            for p in marked.iter().filter(|p| inside(p)) {
                draw_marker(pa, *p, m, chart.marker_radius, series.style.colour, s)?;
            }
        }
    }
    if let Some(((x0, x1), (y0, y1))) = chart.highlight {
        pa.draw(&Rectangle::new(
            [(x0, ty(y0)), (x1, ty(y1))],
            BLACK.stroke_width(px(1.5, s)),
        ))
        .map_err(err)?;
    }
    draw_legend(&legend_area, &entries, s)?;
    Ok(true)
}

fn draw_bars<DB: DrawingBackend>(
    chart: &BarChart,
    area: &DrawingArea<DB, Shift>,
    s: f64,
) -> DrawResult<bool> {
    let body = titled(area, &chart.title, TITLE_FONT, s)?;
    let entries: Vec<(String, Sample)> = chart
        .bars
        .iter()
        .map(|(n, c, _)| (n.clone(), Sample::Bar(*c)))
        .collect();
    let (_, h) = body.dim_in_pixel();
    let lh = legend_height(&body, &entries, s)?;
    let (plot_area, legend_area) = body.split_vertically(h.saturating_sub(lh));
    let values: Vec<f64> = chart.values().collect();
    if values.is_empty() || chart.groups.is_empty() {
        return Ok(false);
    }
    let log = chart.y_is_log();
    let hi = values.iter().cloned().fold(f64::MIN, f64::max);
    let lo = values.iter().cloned().fold(f64::MAX, f64::min);
    let yr = if log {
        // Down to the decade under the smallest bar: every bar has a visible height.
        let top = hi.log10();
        let bottom = lo.log10().floor().min(lo.log10() - 0.1);
        (bottom, top + (top - bottom) * RANGE_PADDING)
    } else {
        let lo = lo.min(0.0);
        let hi = if hi > lo { hi } else { lo + 1.0 };
        (lo, hi + (hi - lo) * RANGE_PADDING)
    };
    let xr = (-0.5, chart.groups.len() as f64 - 0.5);
    let xt = ticks(&Axis::new(""), xr, false, Some(&chart.groups));
    let yt = ticks(&chart.y, yr, log, None);
    let x_axis = Axis::new(chart.group_label.clone());
    let plot = draw_axes(&plot_area, (&x_axis, xr, xt), (&chart.y, yr, yt), true, s)?;
    let pa = plot.plotting_area();
    for (_, series, x0, x1, v) in chart.layout() {
        let top = if log { v.log10() } else { v };
        let base = if log { yr.0 } else { 0.0 };
        pa.draw(&Rectangle::new(
            [(x0, base), (x1, top.max(yr.0))],
            rgb(chart.bars[series].1).filled(),
        ))
        .map_err(err)?;
    }
    draw_legend(&legend_area, &entries, s)?;
    Ok(true)
}

impl Figure {
    /// The figure's title.
    pub fn title(&self) -> &str {
        match self {
            Figure::Chart(c) => &c.title,
            Figure::Bars(c) => &c.title,
            Figure::Panels(c) => &c.title,
        }
    }

    /// The logical size (the SVG's).
    pub fn size(&self) -> (u32, u32) {
        match self {
            Figure::Chart(c) => c.size,
            Figure::Bars(c) => c.size,
            Figure::Panels(c) => c.size,
        }
    }

    pub(crate) fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, Shift>,
        s: f64,
    ) -> Result<(), PlotError>
    where
        DB::ErrorType: 'static,
    {
        let title = self.title().to_string();
        let draw_err = |message: String| PlotError::Draw {
            title: title.clone(),
            message,
        };
        root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
        let drawn = match self {
            Figure::Chart(c) => draw_chart(c, &root, TITLE_FONT, s),
            Figure::Bars(c) => draw_bars(c, &root, s),
            Figure::Panels(p) => (|| {
                let body = titled(&root, &p.title, TITLE_FONT, s)?;
                let rows = p.charts.len().div_ceil(p.columns).max(1);
                let mut any = false;
                for (chart, cell) in p.charts.iter().zip(body.split_evenly((rows, p.columns))) {
                    any |= draw_chart(chart, &cell, PANEL_TITLE_FONT, s)?;
                }
                Ok(any)
            })(),
        }
        .map_err(draw_err)?;
        if !drawn {
            return Err(PlotError::NoData { title });
        }
        root.present().map_err(|e| draw_err(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_the_inside_parts() {
        let pts = [(-1.0, 0.5), (0.5, 0.5), (2.0, 0.5), (0.5, 0.2)];
        let runs = clip_polyline(&pts, (0.0, 1.0), (0.0, 1.0));
        assert_eq!(runs.len(), 2, "{runs:?}");
        assert_eq!(runs[0], vec![(0.0, 0.5), (0.5, 0.5), (1.0, 0.5)]);
        assert!((runs[1][0].0 - 1.0).abs() < 1e-12);
        assert_eq!(*runs[1].last().unwrap(), (0.5, 0.2));
        assert!(clip_polyline(&[(5.0, 5.0), (6.0, 6.0)], (0.0, 1.0), (0.0, 1.0)).is_empty());
    }

    #[test]
    fn bars_sit_in_their_groups_without_overlap() {
        let b = BarChart::new("t", "scene", "n", vec!["a".into(), "b".into()])
            .detector("fast", "FAST", vec![Some(1.0), Some(2.0)])
            .detector("orb", "ORB", vec![None, Some(3.0)]);
        let l = b.layout();
        assert_eq!(l.len(), 3);
        for &(g, _, x0, x1, _) in &l {
            assert!(x0 >= g as f64 - 0.5 && x1 <= g as f64 + 0.5);
        }
        let (_, _, _, fast_end, _) = l[1];
        let (_, _, orb_start, _, _) = l[2];
        assert!((fast_end - orb_start).abs() < 1e-12, "adjacent in group b");
    }
}
