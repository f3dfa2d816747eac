//! A table of already formatted cells, written as Markdown or as an HTML table: one value for
//! both, so the terminal, report.md and report.html cannot show different numbers.

use crate::html::escape;

/// A header and rows of text cells.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TextTable {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl TextTable {
    pub fn new(header: &[&str]) -> Self {
        Self {
            header: header.iter().map(|h| h.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    pub fn push(&mut self, row: Vec<String>) {
        self.rows.push(row);
    }

    /// A Markdown pipe table; `|` inside a cell is escaped.
    pub fn to_markdown(&self) -> String {
        let line = |cells: &[String]| {
            let cells: Vec<String> = cells.iter().map(|c| c.replace('|', "\\|")).collect();
            format!("| {} |\n", cells.join(" | "))
        };
        let mut out = line(&self.header);
        out.push_str(&format!("|{}\n", "---|".repeat(self.header.len())));
        for r in &self.rows {
            out.push_str(&line(r));
        }
        out
    }

    /// An HTML table with the id `id`, every cell escaped.
    pub fn to_html(&self, id: &str) -> String {
        let mut t = format!("<table id=\"{}\">\n<thead><tr>", escape(id));
        for h in &self.header {
            t.push_str(&format!("<th>{}</th>", escape(h)));
        }
        t.push_str("</tr></thead>\n<tbody>\n");
        for r in &self.rows {
            t.push_str("<tr>");
            for c in r {
                t.push_str(&format!("<td>{}</td>", escape(c)));
            }
            t.push_str("</tr>\n");
        }
        t.push_str("</tbody>\n</table>\n");
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_table_as_markdown_and_as_escaped_html() {
        let mut t = TextTable::new(&["A − B", "verdict"]);
        t.push(vec!["FAST − ORB".into(), "a < b | c".into()]);
        assert_eq!(
            t.to_markdown(),
            "| A − B | verdict |\n|---|---|\n| FAST − ORB | a < b \\| c |\n"
        );
        let html = t.to_html("pairs");
        assert!(html.starts_with("<table id=\"pairs\">"), "{html}");
        assert!(html.contains("<td>a &lt; b | c</td>"), "{html}");
        assert_eq!(html.matches("<tr>").count(), 2);
    }
}
