//! One section of the page per test (or test row): the caller's text, each row's heading and
//! criteria table, and the caller's figures inlined.

use super::criteria::criteria_table;
use super::plan::{row_title, Planned};
use super::svg::inline_svg;
use super::text::{escape, num};
use crate::scorecard::Scorecard;
use std::fmt::Write as _;

fn paragraphs(h: &mut String, text: &str) {
    for p in text.split("\n\n").map(str::trim).filter(|p| !p.is_empty()) {
        let _ = writeln!(h, "<p>{}</p>", escape(p));
    }
}

pub(super) fn test_section(h: &mut String, sc: &Scorecard, p: &Planned<'_>, n: usize) {
    let _ = writeln!(h, "<section class=\"test\" id=\"{}\">\n<h2>{}</h2>", escape(&p.id), escape(&p.title));
    if let Some(s) = p.section {
        paragraphs(h, &s.intro);
    }
    for (i, anchor) in &p.rows {
        let row = &sc.tests[*i];
        let id_attr = if *anchor == p.id { String::new() } else { format!(" id=\"{}\"", escape(anchor)) };
        let _ = writeln!(
            h,
            "<div class=\"row\"{id_attr} data-test-id=\"{}\">\n<h3>{}</h3>\n<p class=\"small\">{} · μ = {} · \
             key figure: {}</p>",
            escape(&row.id),
            escape(&row_title(row)),
            escape(&row.id),
            escape(&num(row.mu)),
            escape(&row.key_figure)
        );
        criteria_table(h, sc, row);
        h.push_str("</div>\n");
    }
    if let Some(s) = p.section {
        for (k, f) in s.figures.iter().enumerate() {
            let prefix = format!("s{n}f{k}");
            match inline_svg(&f.svg, &prefix, &f.caption) {
                Some(svg) => {
                    let _ = writeln!(
                        h,
                        "<figure><div class=\"wide\">{svg}</div><figcaption>{}</figcaption></figure>",
                        escape(&f.caption)
                    );
                }
                None => {
                    let _ = writeln!(
                        h,
                        "<p class=\"missing\">Figure “{}” is left out: it is not a plain SVG picture.</p>",
                        escape(&f.caption)
                    );
                }
            }
        }
    }
    h.push_str("</section>\n");
}
