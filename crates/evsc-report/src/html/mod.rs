//! The campaign report: one self-contained HTML page (inline CSS and SVG, no script, no external
//! reference), readable offline and printable: the scorecard as a picture and a table, the totals
//! per controller, one section per test row with the caller's text and figures. Entry points here.

mod criteria;
mod header;
pub mod page;
mod plan;
mod scorecard_table;
mod style;
mod svg;
mod test_section;
mod text;
mod totals;

pub use svg::inline_svg;
pub use text::escape;

use crate::scorecard::Scorecard;
use anyhow::{Context, Result};
use header::{contents, header};
use plan::{plan_sections, Ids};
use scorecard_table::scorecard_section;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use style::CSS;
use test_section::test_section;
use totals::totals_section;

/// One figure of a section: its caption and its SVG text (as written by
/// [`plot::Figure::save`](crate::plot::Figure::save) or [`scorecard::save`](crate::scorecard::save)).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Figure {
    pub caption: String,
    pub svg: String,
}

impl Figure {
    /// A figure from an SVG file.
    pub fn from_file(caption: impl Into<String>, path: &Path) -> Result<Figure> {
        let svg = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        Ok(Figure { caption: caption.into(), svg })
    }
}

/// The caller's part of a test's section. It belongs to the rows whose `id` equals `id`, or else
/// to every row whose `test` equals `id` (one section for all conditions of a test).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Section {
    pub id: String,
    pub title: String,
    /// Plain text; blank lines separate paragraphs.
    pub intro: String,
    pub figures: Vec<Figure>,
}

/// Writes the page atomically; returns `path`.
pub fn write(path: &Path, sc: &Scorecard, sections: &[Section]) -> Result<PathBuf> {
    crate::atomic::write(path, render(sc, sections).as_bytes())
}

/// Renders the whole page.
pub fn render(sc: &Scorecard, sections: &[Section]) -> String {
    let mut ids = Ids::default();
    for reserved in ["contents", "scorecard", "totals", "indices"] {
        ids.take(reserved);
    }
    let plan = plan_sections(sc, sections, &mut ids);
    let mut h = String::with_capacity(64 * 1024);
    let campaign = escape(&sc.campaign);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>evsc campaign {campaign}{}</title>\n<style>{CSS}</style>\n</head>\n<body>\n",
        if sc.partial { " (partial)" } else { "" }
    );
    header(&mut h, sc);
    contents(&mut h, &plan);
    h.push_str("<main>\n");
    scorecard_section(&mut h, sc, &plan);
    totals_section(&mut h, sc);
    for (n, p) in plan.iter().enumerate() {
        test_section(&mut h, sc, p, n);
    }
    let _ = write!(
        h,
        "</main>\n<footer>Written by evsc {}. This page is self-contained: it needs no network, \
         no script and no file beside it.</footer>\n</body>\n</html>\n",
        escape(&sc.version)
    );
    h
}
