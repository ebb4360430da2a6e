//! A plain self-contained page — a title, paragraphs, a table and figures, in the report's style
//! — for the outputs that are not a campaign's scorecard (the robustness campaign's).

use super::style::CSS;
use super::{escape, inline_svg, Figure};
use std::fmt::Write as _;

/// The page: `intro` paragraphs (plain text, blank lines between), one table (`header` and its
/// `rows`, plain text) and the figures (their SVG inline).
pub fn render(title: &str, intro: &str, header: &[&str], rows: &[Vec<String>], figures: &[Figure]) -> String {
    let mut h = String::with_capacity(32 * 1024);
    let t = escape(title);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{t}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<main>\n<h1>{t}</h1>\n"
    );
    for p in intro.split("\n\n").filter(|p| !p.trim().is_empty()) {
        let _ = writeln!(h, "<p>{}</p>", escape(p.trim()));
    }
    h.push_str("<table>\n<thead><tr>");
    for c in header {
        let _ = write!(h, "<th>{}</th>", escape(c));
    }
    h.push_str("</tr></thead>\n<tbody>\n");
    for r in rows {
        h.push_str("<tr>");
        for c in r {
            let _ = write!(h, "<td>{}</td>", escape(c));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</tbody>\n</table>\n");
    for (i, f) in figures.iter().enumerate() {
        let svg = inline_svg(&f.svg, &format!("f{i}"), &f.caption).unwrap_or_default();
        let _ = writeln!(h, "<figure>{svg}<figcaption>{}</figcaption></figure>", escape(&f.caption));
    }
    h.push_str("</main>\n<footer>This page is self-contained: it needs no network, no script and no file beside it.</footer>\n</body>\n</html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_holds_its_table_and_figures_escaped_and_nothing_external() {
        let svg = "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"10\" height=\"10\"><rect id=\"a\" width=\"5\" height=\"5\"/></svg>";
        let p = render(
            "t <1>",
            "first\n\nsecond & more",
            &["a", "b"],
            &[vec!["x<y".into(), "1".into()]],
            &[Figure { caption: "cap".into(), svg: svg.into() }],
        );
        assert!(p.contains("<h1>t &lt;1&gt;</h1>") && p.contains("<p>second &amp; more</p>"));
        assert!(p.contains("<td>x&lt;y</td>") && p.contains("<figcaption>cap</figcaption>"));
        assert!(p.contains("<rect") && p.contains("id=\"f0-a\""), "the figure inline, its ids prefixed: {p}");
        assert!(!p.contains("<script") && !p.contains("src=\"http"));
    }
}
