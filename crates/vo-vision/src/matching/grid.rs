//! A uniform grid over keypoint positions for radius queries.

use std::ops::Range;

/// A uniform grid over keypoint positions for radius queries: one array of point indices,
/// cell by cell (row-major), each cell's in increasing index order.
pub struct KeypointGrid {
    cell: f32,
    cols: usize,
    rows: usize,
    /// `starts[c]..starts[c + 1]` are the positions of cell `c` in `entries`.
    starts: Vec<usize>,
    pub(super) entries: Vec<usize>,
}

impl KeypointGrid {
    /// The grid of `points` (px) over a `width` × `height` px image, in square cells of side
    /// `cell` px (at least 1). Points outside the image or not finite are left out.
    pub fn new(points: &[(f32, f32)], width: u32, height: u32, cell: f32) -> Self {
        let cell = cell.max(1.0);
        let cols = ((width as f32 / cell).ceil() as usize).max(1);
        let rows = ((height as f32 / cell).ceil() as usize).max(1);
        let cells: Vec<Option<usize>> = points
            .iter()
            .map(|&(x, y)| Self::cell_of(x, y, cell, cols, rows))
            .collect();
        let mut starts = vec![0usize; cols * rows + 1];
        for c in cells.iter().flatten() {
            starts[c + 1] += 1;
        }
        for c in 0..cols * rows {
            starts[c + 1] += starts[c];
        }
        let mut fill = starts.clone();
        let mut entries = vec![0usize; starts[cols * rows]];
        for (i, c) in cells.iter().enumerate() {
            if let Some(c) = *c {
                entries[fill[c]] = i;
                fill[c] += 1;
            }
        }
        Self {
            cell,
            cols,
            rows,
            starts,
            entries,
        }
    }

    fn cell_of(x: f32, y: f32, cell: f32, cols: usize, rows: usize) -> Option<usize> {
        if !(x.is_finite() && y.is_finite()) || x < 0.0 || y < 0.0 {
            return None;
        }
        let (cx, cy) = ((x / cell) as usize, (y / cell) as usize);
        (cx < cols && cy < rows).then_some(cy * cols + cx)
    }

    /// Calls `f` with every point index whose cell overlaps the square of half-side `radius`,
    /// cell row by cell row, then by cell column, then by index.
    pub fn for_each_near(&self, x: f32, y: f32, radius: f32, mut f: impl FnMut(usize)) {
        for run in self.runs_near(x, y, radius) {
            for &i in &self.entries[run] {
                f(i);
            }
        }
    }

    /// The positions in `entries` of the cells overlapping the square of half-side `radius`:
    /// one run per cell row (the row's overlapping cells are adjacent), in visiting order.
    pub(super) fn runs_near(
        &self,
        x: f32,
        y: f32,
        radius: f32,
    ) -> impl Iterator<Item = Range<usize>> + '_ {
        let mut cells = None;
        if x.is_finite() && y.is_finite() {
            let x0 = ((x - radius) / self.cell).floor().max(0.0) as usize;
            let x1 = (((x + radius) / self.cell).floor().max(0.0) as usize).min(self.cols - 1);
            let y0 = ((y - radius) / self.cell).floor().max(0.0) as usize;
            let y1 = (((y + radius) / self.cell).floor().max(0.0) as usize).min(self.rows - 1);
            if x0 <= x1 {
                cells = Some((x0, x1, y0..=y1));
            }
        }
        cells.into_iter().flat_map(move |(x0, x1, cell_rows)| {
            cell_rows.map(move |cy| {
                let row = cy * self.cols;
                self.starts[row + x0]..self.starts[row + x1 + 1]
            })
        })
    }
}
