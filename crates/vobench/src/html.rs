//! Self-contained HTML pages of figures and tables: SVG inlined, tables as HTML tables, no
//! script and nothing fetched from the network, so a page opens offline from any folder (the
//! only links are relative ones to files written beside it).

use std::path::Path;

use anyhow::Context;

/// Text with the five HTML-special characters escaped.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Markdown's inline `code` and **bold** as HTML, the rest escaped (the report's prose uses
/// only these).
pub fn inline_markdown(text: &str) -> String {
    let mut out = String::new();
    let mut bold = false;
    let mut rest = text;
    while !rest.is_empty() {
        if let Some(after) = rest.strip_prefix("**") {
            out.push_str(if bold { "</strong>" } else { "<strong>" });
            bold = !bold;
            rest = after;
        } else if let Some(after) = rest.strip_prefix('`') {
            match after.find('`') {
                Some(end) => {
                    out.push_str(&format!("<code>{}</code>", escape(&after[..end])));
                    rest = &after[end + 1..];
                }
                None => {
                    out.push('`');
                    rest = after;
                }
            }
        } else {
            let next = rest
                .char_indices()
                .skip(1)
                .find(|(_, c)| *c == '*' || *c == '`')
                .map(|(i, _)| i)
                .unwrap_or(rest.len());
            out.push_str(&escape(&rest[..next]));
            rest = &rest[next..];
        }
    }
    if bold {
        out.push_str("</strong>");
    }
    out
}

/// An SVG file's text ready to inline: without an XML declaration, scaled to the page's width
/// by the stylesheet.
pub fn inline_svg(svg: &str) -> String {
    let body = match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    };
    body.replacen("<svg", "<svg class=\"figure\" role=\"img\"", 1)
}

/// One figure: the SVG inline with its caption and links to the files.
pub fn figure(svg: &str, caption: &str, links: &[(&str, &str)]) -> String {
    let links: Vec<String> = links
        .iter()
        .map(|(text, href)| format!("<a href=\"{}\">{}</a>", escape(href), escape(text)))
        .collect();
    format!(
        "<figure>\n{}\n<figcaption>{}{}</figcaption>\n</figure>\n",
        inline_svg(svg),
        escape(caption),
        if links.is_empty() {
            String::new()
        } else {
            format!(" ({})", links.join(", "))
        }
    )
}

const STYLE: &str = "\
body{font-family:sans-serif;max-width:1400px;margin:1.5em auto;padding:0 1em;color:#111;line-height:1.45}\
h1{font-size:1.6em}h2{font-size:1.25em;margin-top:2em;border-bottom:1px solid #ccc}\
svg.figure{max-width:100%;height:auto;display:block}\
figure{margin:1.5em 0}figcaption{font-size:.92em;color:#333;margin-top:.3em}\
img.overlay{max-width:100%;height:auto;display:block}\
.pair{display:flex;flex-wrap:wrap;gap:1.5em;align-items:flex-start}\
.pair>div{flex:1 1 420px;overflow-x:auto}\
table{border-collapse:collapse;font-size:.88em;margin:.4em 0}\
th,td{border:1px solid #bbb;padding:.2em .5em}td{text-align:right}\
th{background:#f0f0f0}td.label{text-align:left}\
td.low{background:#cfe3f7}td.high{background:#f9d2c4}\
.caption{font-weight:bold;margin:.2em 0}.note{font-size:.88em;color:#333}\
dl.meta{display:grid;grid-template-columns:max-content auto;gap:.2em 1em}dt{font-weight:bold}dd{margin:0}\
code{background:#f4f4f4;padding:0 .2em}";

/// A whole page: `title`, the stylesheet, `body`. No script, no external resource.
pub fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n{body}</body>\n</html>\n",
        escape(title)
    )
}

/// A definition list of (term, value) lines: the run's machine, commit, data.
pub fn meta_list(items: &[(String, String)]) -> String {
    let mut out = String::from("<dl class=\"meta\">\n");
    for (k, v) in items {
        out.push_str(&format!(
            "<dt>{}</dt><dd>{}</dd>\n",
            escape(k),
            inline_markdown(v)
        ));
    }
    out.push_str("</dl>\n");
    out
}

/// Writes `chart` as `stem.png` and `stem.svg`, creating the folder.
pub fn write_chart(chart: &vo_plot::Chart, stem: &Path) -> anyhow::Result<()> {
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    chart
        .write_png_svg(stem)
        .with_context(|| stem.display().to_string())?;
    Ok(())
}

/// Writes each `(stem, figure, note)` as `dir/<stem>.{png,svg}` and returns the
/// `(stem, caption)` pairs [`write_figure_index`] takes: the figure's title, then the note.
pub fn write_figures(
    dir: &Path,
    figures: Vec<(&str, vo_plot::Figure, String)>,
) -> anyhow::Result<Vec<(String, String)>> {
    let mut index = Vec::new();
    for (stem, figure, note) in figures {
        figure
            .write_png_svg(&dir.join(stem))
            .with_context(|| format!("plotting into {}", dir.display()))?;
        index.push((
            stem.to_string(),
            format!("{}. {note}", figure.title().replace('\n', " — ")),
        ));
    }
    Ok(index)
}

/// `index.html` in `dir`: a title, the (term, value) lines, and each figure (`<stem>.svg`
/// read from `dir`, inlined) with its caption. Written atomically; returns its path.
pub fn write_figure_index(
    dir: &Path,
    title: &str,
    meta: &[(String, String)],
    figures: &[(String, String)],
) -> anyhow::Result<std::path::PathBuf> {
    let mut body = format!("<h1>{}</h1>\n{}", escape(title), meta_list(meta));
    for (stem, caption) in figures {
        let svg_path = dir.join(format!("{stem}.svg"));
        let svg = std::fs::read_to_string(&svg_path)
            .with_context(|| format!("reading {}", svg_path.display()))?;
        body.push_str(&figure(
            &svg,
            caption,
            &[
                ("PNG", &format!("{stem}.png")),
                ("SVG", &format!("{stem}.svg")),
            ],
        ));
    }
    let path = dir.join("index.html");
    vo_dataset::write_atomic(&path, page(title, &body).as_bytes())?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_inlines_become_html_and_the_rest_is_escaped() {
        assert_eq!(
            inline_markdown("**Drift.** a < b in `--kitti ROOT` & c"),
            "<strong>Drift.</strong> a &lt; b in <code>--kitti ROOT</code> &amp; c"
        );
        assert_eq!(inline_markdown("2 * 3"), "2 * 3");
    }

    #[test]
    fn an_index_inlines_each_svg_with_its_caption_and_no_script() {
        let dir = tempfile::tempdir().unwrap();
        let chart = vo_plot::Chart::new("Drift", "frame", "D (m)")
            .x_integer()
            .detector("orb", "ORB", vec![(0.0, 0.0), (5.0, 1.0)]);
        chart.write_png_svg(&dir.path().join("drift")).unwrap();
        let path = write_figure_index(
            dir.path(),
            "eval <gt> vs <est>",
            &[("commit".into(), "abc".into())],
            &[("drift".into(), "Drift per frame".into())],
        )
        .unwrap();
        let html = std::fs::read_to_string(path).unwrap();
        assert!(html.contains("<title>eval &lt;gt&gt; vs &lt;est&gt;</title>"));
        assert_eq!(html.matches("<svg class=\"figure\"").count(), 1);
        assert!(html.contains("<figcaption>Drift per frame"));
        assert!(!html.contains("<?xml"));
        assert!(!html.contains("<script"));
        // Nothing fetched: the only "http" is the SVG namespace.
        assert!(!html.contains("src=\"http") && !html.contains("href=\"http"));
    }
}
