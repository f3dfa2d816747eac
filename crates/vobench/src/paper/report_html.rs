//! `report.html`: `report.md` as one self-contained page a person can read with everything in
//! place — the same sections in the same order, each of our tables beside the paper's, the
//! ratios coloured where they leave 0.5–2×, every figure inlined as SVG with its caption, the
//! keypoint overlays as images beside it. No script, nothing from the network.

use std::path::Path;

use anyhow::Context;

use super::published as paper;
use super::report::{reading, RunContext, TITLE};
use super::tables::{Grid, TableSet};
use crate::html::{escape, figure, inline_markdown, meta_list, page};

/// Ratios outside this band are coloured: below it blue, above it red.
pub const RATIO_BAND: (f64, f64) = (0.5, 2.0);

/// A grid as an HTML table; with `ratios`, cells outside [`RATIO_BAND`] get the class `low`
/// or `high`.
pub fn grid_table(g: &Grid, ratios: bool) -> String {
    let mut t = format!(
        "<table id=\"{}\">\n<thead><tr><th>{}</th>",
        escape(&g.id),
        escape(&g.corner)
    );
    for c in &g.columns {
        t.push_str(&format!("<th>{}</th>", escape(c)));
    }
    t.push_str("</tr></thead>\n<tbody>\n");
    for (label, cells) in &g.rows {
        t.push_str(&format!("<tr><td class=\"label\">{}</td>", escape(label)));
        for (j, v) in cells.iter().enumerate() {
            let text = g
                .format(j, *v)
                .and_then(|_| v.map(|x| vo_plot::format_number(x, g.decimals[j])))
                .unwrap_or_else(|| "—".into());
            let class = match v.filter(|x| ratios && x.is_finite()) {
                Some(x) if x < RATIO_BAND.0 => " class=\"low\"",
                Some(x) if x > RATIO_BAND.1 => " class=\"high\"",
                _ => "",
            };
            t.push_str(&format!("<td{class}>{}</td>", escape(&text)));
        }
        t.push_str("</tr>\n");
    }
    t.push_str("</tbody>\n</table>\n");
    for n in &g.notes {
        t.push_str(&format!("<p class=\"note\">{}</p>\n", inline_markdown(n)));
    }
    t
}

/// The comparisons' section: per metric, the ranking with its letter groups, then the pairs.
fn resolved_html(r: &super::resolved::Resolved) -> String {
    use crate::comparison as compare;
    let mut b = format!(
        "<section id=\"resolved\">\n<h2>{}</h2>\n<p>{}</p>\n",
        escape(super::report::RESOLVED_TITLE),
        inline_markdown(&super::report::resolved_intro(r))
    );
    for c in &r.comparisons {
        b.push_str(&format!(
            "<h3>{}: lower is better</h3>\n<p class=\"note\">{}</p>\n{}<p class=\"note\">{}</p>\n{}\
             <p>{}</p>\n",
            escape(c.caption),
            inline_markdown(&compare::units_line(c)),
            compare::ranking_table(c).to_html(&format!("resolved_{}_ranking", c.metric)),
            inline_markdown(&compare::method_note(c)),
            compare::pairs_table(c).to_html(&format!("resolved_{}_pairs", c.metric)),
            inline_markdown(&compare::resolved_summary(c)),
        ));
    }
    b.push_str("</section>\n");
    b
}

/// The page for the tables and the run context; the figures' SVGs are read from `out`.
pub fn render(tables: &TableSet, ctx: &RunContext, out: &Path) -> anyhow::Result<String> {
    let mut b = format!("<h1>{}</h1>\n", escape(TITLE));
    b.push_str(&format!(
        "<p>Produced by <code>{}</code>.</p>\n",
        escape(&ctx.command)
    ));
    b.push_str("<h2 id=\"machine\">Machine and data</h2>\n");
    let mut meta = vec![
        (
            "CPU".to_string(),
            format!("{} ({} cores available)", ctx.cpu, ctx.cores),
        ),
        (
            "OpenCV".to_string(),
            format!("{}, one OpenCV thread per worker", ctx.opencv),
        ),
        ("Commit".to_string(), ctx.commit.clone()),
        ("Timings".to_string(), ctx.timing.clone()),
        ("Memory (Table 7)".to_string(), ctx.memory.clone()),
        (
            "The paper's machine".to_string(),
            paper::MACHINE.to_string(),
        ),
    ];
    for d in &ctx.data {
        meta.push(("Data".to_string(), d.clone()));
    }
    b.push_str(&meta_list(&meta));
    b.push_str("<h2 id=\"reading\">Reading</h2>\n<ul>\n");
    for r in reading(tables) {
        let text = r.strip_prefix("- ").unwrap_or(&r);
        b.push_str(&format!("<li>{}</li>\n", inline_markdown(text)));
    }
    b.push_str("</ul>\n");
    b.push_str(
        "<p>Each table below is ours beside the paper's in the same shape, then ours / paper \
         cell by cell (— where either is missing), coloured where the ratio is under 0.5 \
         (blue) or over 2 (red). The same tables are in <code>tables/</code> as Markdown and \
         CSV.</p>\n",
    );
    for (ours, theirs) in &tables.pairs {
        b.push_str(&format!(
            "<section class=\"table\" id=\"{}-section\">\n<h2>{}</h2>\n<div class=\"pair\">\n",
            escape(&ours.id),
            escape(&ours.title)
        ));
        b.push_str(&format!(
            "<div><p class=\"caption\">Ours</p>\n{}</div>\n",
            grid_table(ours, false)
        ));
        match theirs {
            Some(p) => {
                b.push_str(&format!(
                    "<div><p class=\"caption\">The paper's (Budzan et al. 2025)</p>\n{}</div>\n\
                     </div>\n",
                    grid_table(p, false)
                ));
                let ratio = ours.ratio_to(p);
                b.push_str(&format!(
                    "<p class=\"caption\">Ours / paper</p>\n{}",
                    grid_table(&ratio, true)
                ));
            }
            None => b.push_str(
                "<div><p class=\"note\">The paper gives these numbers only as a figure \
                 (Fig. 10), not as a table: nothing to compare cell by cell.</p></div>\n</div>\n",
            ),
        }
        b.push_str("</section>\n");
    }
    b.push_str(&resolved_html(&tables.resolved));
    b.push_str("<h2 id=\"figures\">Figures</h2>\n");
    for (stem, caption) in &ctx.figures {
        let svg_path = out.join(format!("{stem}.svg"));
        let svg = std::fs::read_to_string(&svg_path)
            .with_context(|| format!("reading {}", svg_path.display()))?;
        b.push_str(&figure(
            &svg,
            caption,
            &[
                ("PNG", &format!("{stem}.png")),
                ("SVG", &format!("{stem}.svg")),
            ],
        ));
    }
    for (stem, why) in &ctx.skipped_figures {
        b.push_str(&format!(
            "<p class=\"note\">{}: not drawn, {}.</p>\n",
            escape(stem),
            escape(why)
        ));
    }
    b.push_str("<h2 id=\"overlays\">Keypoint overlays</h2>\n");
    for o in &ctx.overlays {
        let href = format!("overlays/{}", o.file);
        b.push_str(&format!(
            "<figure>\n<a href=\"{h}\"><img class=\"overlay\" src=\"{h}\" alt=\"{c}\"></a>\n\
             <figcaption>{c}</figcaption>\n</figure>\n",
            h = escape(&href),
            c = escape(&o.caption)
        ));
    }
    Ok(page(TITLE, &b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(id: &str, v: [f64; 2]) -> Grid {
        let mut g = Grid::new(
            id,
            &format!("Table {id}"),
            "Method",
            vec!["a".into(), "b".into()],
            0,
        );
        g.rows.push(("FAST".into(), vec![Some(v[0]), Some(v[1])]));
        g.notes.push("Scene(s): `houses`.".into());
        g
    }

    #[test]
    fn ratios_outside_half_to_double_are_coloured_and_numbers_grouped() {
        let ours = grid("t", [12000.0, 300.0]);
        let paper = grid("t", [4000.0, 1000.0]);
        let html = grid_table(&ours.ratio_to(&paper), true);
        assert!(html.contains("<td class=\"high\">3.00</td>"), "{html}");
        assert!(html.contains("<td class=\"low\">0.30</td>"), "{html}");
        let html = grid_table(&ours, false);
        assert!(html.contains("<td>12,000</td>"), "{html}");
        assert!(!html.contains("class=\"high\""));
        assert!(html.contains("<code>houses</code>"));
    }

    #[test]
    fn the_page_has_the_reports_sections_in_order_with_each_table_beside_the_papers() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("figures")).unwrap();
        vo_plot::Chart::new("Fig. 12: drift", "frame", "D (m)")
            .detector("fast", "FAST", vec![(0.0, 0.0), (3.0, 1.0)])
            .write_png_svg(&dir.path().join("figures/fig12"))
            .unwrap();
        let tables = TableSet {
            pairs: vec![
                (grid("one", [1.0, 2.0]), Some(grid("one", [1.0, 1.0]))),
                (grid("two", [1.0, 2.0]), None),
            ],
            resolved: Default::default(),
        };
        let ctx = RunContext {
            cpu: "cpu".into(),
            cores: 2,
            opencv: "4.6".into(),
            commit: "abc1234".into(),
            data: vec!["`kitti`: KITTI 06".into()],
            timing: "t".into(),
            memory: "m".into(),
            command: "vobench reproduce".into(),
            figures: vec![("figures/fig12".into(), "Drift per frame".into())],
            skipped_figures: vec![],
            overlays: vec![super::super::overlay::OverlayFile {
                file: "fig02_fast.png".into(),
                caption: "FAST on frame 0".into(),
            }],
        };
        let html = render(&tables, &ctx, dir.path()).unwrap();
        let at = |s: &str| html.find(s).unwrap_or_else(|| panic!("{s} missing"));
        let order = [
            "Machine and data",
            "abc1234",
            "Reading",
            "<h2>Table one</h2>",
            "<h2>Table two</h2>",
            "id=\"figures\"",
            "id=\"overlays\"",
        ];
        for w in order.windows(2) {
            assert!(at(w[0]) < at(w[1]), "{} before {}", w[0], w[1]);
        }
        // Ours, the paper's and the ratios for the first; ours alone for the second.
        assert_eq!(html.matches("<table id=\"one\">").count(), 2);
        assert_eq!(html.matches("<table id=\"one_ratio\">").count(), 1);
        assert_eq!(html.matches("<table id=\"two\">").count(), 1);
        assert_eq!(html.matches("<svg class=\"figure\"").count(), 1);
        assert!(html.contains("<figcaption>Drift per frame"));
        assert!(html.contains("src=\"overlays/fig02_fast.png\""));
        assert!(!html.contains("<script"));
        // The first table's pair sits in one flex row.
        let pair = &html[at("<div class=\"pair\">")..at("<p class=\"caption\">Ours / paper</p>")];
        assert_eq!(pair.matches("<table").count(), 2);
    }
}
