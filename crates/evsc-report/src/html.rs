//! The campaign report: one self-contained HTML page (inline CSS and inline SVG, no script, no
//! external reference), readable offline and printable. It shows the scorecard as a picture and
//! as a table with every criterion, the totals per controller, and one section per test row with
//! the caller's text and figures.

use crate::scorecard::{wall_time_text, Cell, Criterion, Scorecard, TestRow, Verdict};
use anyhow::{Context, Result};
use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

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

/// `text` with `& < > " '` escaped, for element content and quoted attributes alike.
pub fn escape(text: &str) -> String {
    let mut s = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        match c {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&#39;"),
            // Control characters are not allowed in HTML text.
            c if c.is_control() && c != '\n' && c != '\t' => s.push('\u{fffd}'),
            c => s.push(c),
        }
    }
    s
}

/// A number with about four significant digits, without trailing zeros.
fn num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor();
    if !(-4.0..7.0).contains(&mag) {
        return format!("{v:.3e}");
    }
    let decimals = (3.0 - mag).clamp(0.0, 8.0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// A value with its unit ("-" and "" are dimensionless).
fn with_unit(v: f64, unit: &str) -> String {
    match unit.trim() {
        "" | "-" => num(v),
        u => format!("{} {u}", num(v)),
    }
}

/// Unique element ids: one per name, never two alike, never empty.
#[derive(Default)]
struct Ids(HashSet<String>);

impl Ids {
    fn take(&mut self, want: &str) -> String {
        // Whitespace is not allowed in an id; `#`, `%` and quotes would upset the links to it.
        let base: String = want
            .chars()
            .map(|c| if c.is_whitespace() || c.is_control() || "#%\"'<>&?/\\".contains(c) { '-' } else { c })
            .collect();
        let base = if base.is_empty() { "section".to_string() } else { base };
        let mut id = base.clone();
        let mut n = 2;
        while !self.0.insert(id.clone()) {
            id = format!("{base}-{n}");
            n += 1;
        }
        id
    }
}

/// Makes plotters' (or any simple) SVG text safe to inline: strips the XML prologue, doctype and
/// comments before `<svg`, prefixes every id (and the references to it) with `prefix` so ids of
/// two inline pictures cannot collide, and labels the picture for screen readers. Returns `None`
/// for anything that is not a plain `<svg>` element: a script, an external reference, embedded
/// HTML or CSS would break the page's promise to be self-contained.
pub fn inline_svg(svg: &str, prefix: &str, label: &str) -> Option<String> {
    let mut s = svg.trim_start_matches('\u{feff}').trim();
    loop {
        if s.starts_with("<?") {
            s = s[s.find("?>")? + 2..].trim_start();
        } else if s.starts_with("<!--") {
            s = s[s.find("-->")? + 3..].trim_start();
        } else if s.get(..9).is_some_and(|h| h.eq_ignore_ascii_case("<!doctype")) {
            s = s[s.find('>')? + 1..].trim_start();
        } else {
            break;
        }
    }
    let s = s.trim_end();
    let opens = s.starts_with("<svg") && s[4..].starts_with(|c: char| c.is_whitespace() || c == '>');
    if !opens || !s.ends_with("</svg>") {
        return None;
    }
    let lower = s.to_ascii_lowercase();
    let banned =
        ["<script", "<foreignobject", "<style", "<iframe", "<!entity", "<!doctype", "javascript:", "@import"];
    if banned.iter().any(|b| lower.contains(b)) {
        return None;
    }
    // Any URL but the namespaces is a reference out of the page.
    let bare =
        lower.replace("\"http://www.w3.org/2000/svg\"", "").replace("\"http://www.w3.org/1999/xlink\"", "");
    if bare.contains("://") {
        return None;
    }
    // Event-handler attributes (onload=…) run script.
    if attributes(&lower).any(|(_, name)| name.starts_with("on")) {
        return None;
    }
    let out = prefix_ids(s, &lower, prefix)?;
    let aria = format!("<svg role=\"img\" aria-label=\"{}\"", escape(label));
    Some(aria + &out[4..])
}

/// Every `name=` that the HTML parser could take for an attribute: a run of letters (and `:`,
/// `-`) after whitespace, `/` or a quote, then `=`. Yields (byte offset, lower-case name). Text
/// content can match too; that only errs on the side of caution.
fn attributes(lower: &str) -> impl Iterator<Item = (usize, &str)> + '_ {
    let b = lower.as_bytes();
    (1..b.len()).filter_map(move |i| {
        let sep = matches!(b[i - 1], b' ' | b'\t' | b'\n' | b'\r' | b'\x0c' | b'/' | b'"' | b'\'');
        if !sep || !b[i].is_ascii_alphabetic() {
            return None;
        }
        let len =
            b[i..].iter().take_while(|c| c.is_ascii_alphanumeric() || **c == b':' || **c == b'-').count();
        let after = lower[i + len..].trim_start_matches([' ', '\t', '\n', '\r']);
        after.starts_with('=').then(|| (i, &lower[i..i + len]))
    })
}

/// Rewrites `id="x"` to `id="<prefix>-x"`, and `url(#x)`, `href="#x"`, `xlink:href="#x"` alike.
/// Returns `None` when a reference points outside the picture (`href`, `src` or `url(` to
/// anything but a `#fragment`), or an attribute of these is unquoted.
fn prefix_ids(s: &str, lower: &str, prefix: &str) -> Option<String> {
    // (offset, what): attributes of interest and `url(`, in order.
    let mut refs: Vec<(usize, &str)> =
        attributes(lower).filter(|(_, n)| matches!(*n, "id" | "href" | "xlink:href" | "src")).collect();
    refs.extend(lower.match_indices("url(").map(|(i, _)| (i, "url(")));
    refs.sort_unstable_by_key(|r| r.0);
    let mut out = String::with_capacity(s.len() + 64);
    let mut pos = 0;
    for (at, what) in refs {
        if at < pos {
            continue;
        }
        if what == "url(" {
            let inner = s[at + 4..].trim_start_matches(['\'', '"', ' ']);
            let hash = s.len() - inner.len();
            if !inner.starts_with('#') {
                return None;
            }
            out.push_str(&s[pos..=hash]);
            out.push_str(prefix);
            out.push('-');
            pos = hash + 1;
            continue;
        }
        let eq = at + lower[at..].find('=')?;
        let after = s[eq + 1..].trim_start();
        let quote = after.chars().next().filter(|c| *c == '"' || *c == '\'')?;
        let value = s.len() - after.len() + 1;
        let end = value + s[value..].find(quote)?;
        out.push_str(&s[pos..value]);
        pos = value;
        if what == "id" {
            out.push_str(prefix);
            out.push('-');
        } else if s[value..end].starts_with('#') {
            out.push('#');
            out.push_str(prefix);
            out.push('-');
            pos = value + 1;
        } else if !s[value..end].trim().is_empty() {
            // href/src to anything but a fragment (a file, a URL, data) is not self-contained.
            return None;
        }
    }
    out.push_str(&s[pos..]);
    Some(out)
}

const CSS: &str = r#"
:root { --ink:#1d1f23; --muted:#5d636e; --rule:#d5d9e0; --pass:#92d092; --pass-ink:#0a3c14;
  --fail:#ee7a7a; --fail-ink:#5a0000; --info:#d4e1f1; --info-ink:#19325a; --error:#505050; }
* { box-sizing: border-box; }
html { -webkit-print-color-adjust: exact; print-color-adjust: exact; }
body { font-family: "DejaVu Sans", "Segoe UI", Helvetica, Arial, sans-serif; color: var(--ink);
  margin: 0 auto; padding: 1.2rem 1.5rem 3rem; max-width: 1400px; line-height: 1.4; font-size: 15px; }
h1 { font-size: 1.7rem; margin: 0 0 .3rem; } h2 { font-size: 1.35rem; margin: 2rem 0 .6rem;
  border-bottom: 2px solid var(--rule); padding-bottom: .2rem; } h3 { font-size: 1.1rem; margin: 1.4rem 0 .4rem; }
.meta { color: var(--muted); margin: 0; }
.partial { background: #fde8e8; border: 2px solid #b41e1e; color: #5a0000; padding: .6rem .9rem;
  margin: .9rem 0; border-radius: 4px; }
.partial ul { margin: .3rem 0 0; padding-left: 1.3rem; }
nav ol { columns: 2; margin: .3rem 0; } nav a, a { color: #1f4f99; }
table { border-collapse: collapse; margin: .5rem 0 1rem; font-size: .92rem; }
th, td { border: 1px solid var(--rule); padding: .3rem .5rem; text-align: left; vertical-align: top; }
thead th { background: #343d4d; color: #fff; }
tfoot td, tfoot th { background: #e8eaee; font-weight: bold; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.v-pass { background: var(--pass); color: var(--pass-ink); }
.v-fail { background: var(--fail); color: var(--fail-ink); }
.v-info { background: var(--info); color: var(--info-ink); }
.v-error { background: var(--error); color: #fff; }
.v-not-run { background: repeating-linear-gradient(45deg, #fff 0 6px, #e4e4e4 6px 8px); color: #555; }
.verdict { font-size: .72rem; font-weight: bold; letter-spacing: .05em; text-transform: uppercase; display: block; }
.key { font-size: 1rem; white-space: nowrap; }
table.scorecard td { min-width: 9rem; }
table.scorecard th .id, .small { color: var(--muted); font-size: .8rem; font-weight: normal; }
details { margin-top: .25rem; font-size: .82rem; } summary { cursor: pointer; }
ul.crit { margin: .2rem 0; padding-left: 1rem; } ul.crit li { margin: .15rem 0; }
.c-pass { color: inherit; } .c-fail { font-weight: bold; }
.err { white-space: pre-wrap; font-family: "DejaVu Sans Mono", monospace; font-size: .8rem; margin: .2rem 0; }
.ok { color: #0a5c1e; font-weight: bold; } .no { color: #a10000; font-weight: bold; }
figure { margin: 1rem 0; break-inside: avoid; } figure svg { max-width: 100%; height: auto; display: block; }
figcaption { color: var(--muted); font-size: .9rem; margin-top: .3rem; }
.missing { color: #a10000; font-style: italic; }
.wide { overflow-x: auto; }
footer { margin-top: 3rem; color: var(--muted); font-size: .8rem; border-top: 1px solid var(--rule); padding-top: .5rem; }
@media print {
  body { max-width: none; padding: 0; font-size: 11pt; } nav { display: none; }
  section.test { break-before: page; } table, tr { break-inside: avoid; }
  details::details-content { content-visibility: visible; display: block; } .wide { overflow: visible; }
  a { color: inherit; text-decoration: none; }
}
"#;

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

/// One section of the page: its element id, its title and text, and the rows it shows.
struct Planned<'a> {
    id: String,
    title: String,
    section: Option<&'a Section>,
    /// Indices into `sc.tests`, with each row's own anchor.
    rows: Vec<(usize, String)>,
}

/// Sections in the order of their first row; a section with no row comes last, so nothing the
/// caller passed is lost.
fn plan_sections<'a>(sc: &Scorecard, sections: &'a [Section], ids: &mut Ids) -> Vec<Planned<'a>> {
    let mut plan: Vec<Planned<'a>> = Vec::new();
    // Which plan entry a Section went to, by its index.
    let mut placed: BTreeMap<usize, usize> = BTreeMap::new();
    let mut row_ids: Vec<String> = Vec::new();
    for (i, row) in sc.tests.iter().enumerate() {
        let found = sections
            .iter()
            .position(|s| s.id == row.id)
            .or_else(|| sections.iter().position(|s| s.id == row.test));
        match found.and_then(|k| placed.get(&k).map(|&p| (k, p))) {
            Some((_, p)) => plan[p].rows.push((i, String::new())),
            None => {
                let (title, section, want) = match found {
                    Some(k) => {
                        placed.insert(k, plan.len());
                        let s = &sections[k];
                        let t = if s.title.trim().is_empty() { row_title(row) } else { s.title.clone() };
                        (t, Some(s), s.id.clone())
                    }
                    None => (row_title(row), None, row.id.clone()),
                };
                let id = ids.take(&want);
                plan.push(Planned { id, title, section, rows: vec![(i, String::new())] });
            }
        }
        row_ids.push(String::new());
    }
    // Each row's anchor: the section's own id when the row is alone under its own id.
    for p in &mut plan {
        let alone = p.rows.len() == 1;
        for (i, anchor) in &mut p.rows {
            let row = &sc.tests[*i];
            let own = p.section.is_none_or(|s| s.id == row.id);
            *anchor = if alone && own { p.id.clone() } else { ids.take(&row.id) };
            row_ids[*i] = anchor.clone();
        }
    }
    for (k, s) in sections.iter().enumerate() {
        if !placed.contains_key(&k) {
            let title = if s.title.trim().is_empty() { s.id.clone() } else { s.title.clone() };
            plan.push(Planned { id: ids.take(&s.id), title, section: Some(s), rows: Vec::new() });
        }
    }
    plan
}

/// "title — conditions", or whichever of them there is.
fn row_title(row: &TestRow) -> String {
    match (row.title.trim(), row.conditions.trim()) {
        ("", "") => row.id.clone(),
        (t, "") => t.to_string(),
        ("", c) => format!("{} — {c}", row.id),
        (t, c) => format!("{t} — {c}"),
    }
}

fn row_anchor<'p>(plan: &'p [Planned<'_>], i: usize) -> Option<&'p str> {
    plan.iter().flat_map(|p| &p.rows).find(|(r, _)| *r == i).map(|(_, a)| a.as_str())
}

fn header(h: &mut String, sc: &Scorecard) {
    let _ = writeln!(
        h,
        "<header>\n<h1>evsc campaign <q>{}</q></h1>\n<p class=\"meta\">evsc {} · {} test rows × {} \
         controllers ({}) · wall time {}</p>",
        escape(&sc.campaign),
        escape(&sc.version),
        sc.tests.len(),
        sc.controllers.len(),
        escape(&sc.controllers.join(", ")),
        escape(&wall_time_text(sc.wall_time_s)),
    );
    if sc.partial {
        let missing = sc.not_run();
        let all = sc.tests.len() * sc.controllers.len();
        let _ = write!(
            h,
            "<div class=\"partial\" role=\"alert\"><strong>Partial campaign.</strong> It was interrupted: \
             {} of {all} cells did not run.",
            missing.len()
        );
        // Group the missing cells by row.
        let mut by_row: Vec<(&TestRow, Vec<&str>)> = Vec::new();
        for (row, c) in missing {
            match by_row.last_mut() {
                Some((r, cs)) if std::ptr::eq(*r, row) => cs.push(c),
                _ => by_row.push((row, vec![c])),
            }
        }
        if !by_row.is_empty() {
            h.push_str("<ul>");
            const SHOWN: usize = 40;
            for (row, cs) in by_row.iter().take(SHOWN) {
                let _ = write!(
                    h,
                    "<li>{} — {} <span class=\"small\">({})</span>: {}</li>",
                    escape(&row.title),
                    escape(&row.conditions),
                    escape(&row.id),
                    escape(&cs.join(", "))
                );
            }
            if by_row.len() > SHOWN {
                let _ = write!(h, "<li>… and {} more test rows</li>", by_row.len() - SHOWN);
            }
            h.push_str("</ul>");
        }
        h.push_str("</div>\n");
    }
    h.push_str("</header>\n");
}

fn contents(h: &mut String, plan: &[Planned<'_>]) {
    h.push_str(
        "<nav id=\"contents\"><h2>Contents</h2><ol>\n<li><a href=\"#scorecard\">Scorecard</a></li>\n\
         <li><a href=\"#totals\">Totals per controller</a></li>\n",
    );
    for p in plan {
        let _ = writeln!(h, "<li><a href=\"#{}\">{}</a></li>", escape(&p.id), escape(&p.title));
    }
    h.push_str("</ol></nav>\n");
}

fn verdict_mark(pass: bool) -> &'static str {
    if pass {
        "<span class=\"ok\">✓ pass</span>"
    } else {
        "<span class=\"no\">✗ fail</span>"
    }
}

fn criterion_text(c: &Criterion) -> String {
    let measured = match c.value {
        Some(v) => format!("measured <b>{}</b>", escape(&with_unit(v, &c.unit))),
        None => "<b>not measured</b>".into(),
    };
    format!(
        "{} <b>{}</b>: {measured}, required {} {} <span class=\"small\">— {}</span>",
        verdict_mark(c.pass),
        escape(&c.name),
        c.relation.symbol(),
        escape(&with_unit(c.threshold, &c.unit)),
        escape(&c.source)
    )
}

/// A cell of the scorecard table: verdict, key figure and the details.
fn cell_html(h: &mut String, controller: &str, cell: Option<&Cell>) {
    let verdict = cell.map_or(Verdict::NotRun, |c| c.verdict);
    let _ = write!(
        h,
        "<td class=\"v v-{}\" data-controller=\"{}\"><span class=\"verdict\">{}</span>",
        verdict.slug(),
        escape(controller),
        verdict.label()
    );
    let Some(cell) = cell else {
        h.push_str("<span class=\"key\">—</span></td>");
        return;
    };
    let key = if cell.key_figure.trim().is_empty() { "—" } else { cell.key_figure.trim() };
    let _ = write!(h, "<span class=\"key\">{}</span>", escape(key));
    if !cell.criteria.is_empty() || cell.error.is_some() {
        let what = match (cell.criteria.len(), &cell.error) {
            (0, _) => "error".to_string(),
            (1, _) => "1 criterion".to_string(),
            (n, _) => format!("{n} criteria"),
        };
        let _ = write!(h, "<details><summary>{what}</summary>");
        if let Some(e) = &cell.error {
            let _ = write!(h, "<p class=\"err\">{}</p>", escape(e));
        }
        if !cell.criteria.is_empty() {
            h.push_str("<ul class=\"crit\">");
            for c in &cell.criteria {
                let _ = write!(
                    h,
                    "<li class=\"c-{}\">{}</li>",
                    if c.pass { "pass" } else { "fail" },
                    criterion_text(c)
                );
            }
            h.push_str("</ul>");
        }
        h.push_str("</details>");
    }
    h.push_str("</td>");
}

fn scorecard_section(h: &mut String, sc: &Scorecard, plan: &[Planned<'_>]) {
    h.push_str("<section id=\"scorecard\">\n<h2>Scorecard</h2>\n");
    match crate::scorecard::svg(sc).ok().and_then(|s| inline_svg(&s, "scorecard", "scorecard picture")) {
        Some(svg) => {
            let _ = writeln!(
                h,
                "<figure class=\"picture\"><div class=\"wide\">{svg}</div><figcaption>Pass/fail matrix: \
                 tests × controllers, each cell with its key figure.</figcaption></figure>"
            );
        }
        None => h.push_str("<p class=\"missing\">The scorecard picture could not be drawn.</p>\n"),
    }
    h.push_str("<div class=\"wide\"><table class=\"scorecard\">\n<thead><tr><th scope=\"col\">Test</th><th scope=\"col\">Conditions</th>");
    for c in &sc.controllers {
        let _ = write!(h, "<th scope=\"col\">{}</th>", escape(c));
    }
    h.push_str("</tr></thead>\n<tbody>\n");
    for (i, row) in sc.tests.iter().enumerate() {
        let anchor = row_anchor(plan, i).unwrap_or_default();
        let _ = write!(
            h,
            "<tr data-test-id=\"{}\"><th scope=\"row\"><a href=\"#{}\">{}</a><div class=\"id\">{}</div></th>\
             <td>{}<div class=\"small\">key figure: {}</div></td>",
            escape(&row.id),
            escape(anchor),
            escape(&row.title),
            escape(&row.id),
            escape(&row.conditions),
            escape(&row.key_figure),
        );
        for (k, c) in sc.controllers.iter().enumerate() {
            cell_html(h, c, sc.cell(row, k));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</tbody>\n<tfoot><tr><th scope=\"row\" colspan=\"2\">Total</th>");
    for t in sc.totals_in_order() {
        let _ = write!(h, "<td>{}</td>", escape(&t.passed_text()));
    }
    h.push_str("</tr></tfoot>\n</table></div>\n</section>\n");
}

fn totals_section(h: &mut String, sc: &Scorecard) {
    let totals = sc.totals_in_order();
    h.push_str(
        "<section id=\"totals\">\n<h2>Totals per controller</h2>\n<table class=\"totals\">\n<thead><tr>\
         <th scope=\"col\">Controller</th><th scope=\"col\">Passed</th><th scope=\"col\">Pass</th>\
         <th scope=\"col\">Fail</th><th scope=\"col\">Info</th><th scope=\"col\">Error</th>\
         <th scope=\"col\">Not run</th></tr></thead>\n<tbody>\n",
    );
    for t in &totals {
        let _ = writeln!(
            h,
            "<tr><th scope=\"row\">{}</th><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td>\
             <td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
            escape(&t.controller),
            escape(&t.passed_text()),
            t.pass,
            t.fail,
            t.info,
            t.error,
            t.not_run
        );
    }
    h.push_str("</tbody>\n</table>\n");
    // The paper's indices per test row, one column per controller.
    let mut keys: Vec<(&str, &str)> = Vec::new();
    for t in &totals {
        for (row, ix) in &t.indices {
            for name in ix.keys() {
                if !keys.contains(&(row.as_str(), name.as_str())) {
                    keys.push((row, name));
                }
            }
        }
    }
    if !keys.is_empty() {
        h.push_str(
            "<h3 id=\"indices\">Indices (lower is better)</h3>\n<div class=\"wide\"><table class=\"indices\">\n\
             <thead><tr><th scope=\"col\">Test row</th><th scope=\"col\">Index</th>",
        );
        for t in &totals {
            let _ = write!(h, "<th scope=\"col\">{}</th>", escape(&t.controller));
        }
        h.push_str("</tr></thead>\n<tbody>\n");
        for (row, name) in keys {
            let _ = write!(h, "<tr><td>{}</td><td>{}</td>", escape(row), escape(name));
            for t in &totals {
                match t.indices.get(row).and_then(|ix| ix.get(name)) {
                    Some(v) => {
                        let _ = write!(h, "<td class=\"num\">{}</td>", escape(&num(*v)));
                    }
                    None => h.push_str("<td class=\"num\">—</td>"),
                }
            }
            h.push_str("</tr>\n");
        }
        h.push_str("</tbody>\n</table></div>\n");
    }
    h.push_str("</section>\n");
}

fn paragraphs(h: &mut String, text: &str) {
    for p in text.split("\n\n").map(str::trim).filter(|p| !p.is_empty()) {
        let _ = writeln!(h, "<p>{}</p>", escape(p));
    }
}

fn test_section(h: &mut String, sc: &Scorecard, p: &Planned<'_>, n: usize) {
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

/// The criteria of one row: one line per criterion, one column per controller.
fn criteria_table(h: &mut String, sc: &Scorecard, row: &TestRow) {
    let cells: Vec<Option<&Cell>> = (0..sc.controllers.len()).map(|k| sc.cell(row, k)).collect();
    // Criteria in first-seen order, matched across controllers by name and source.
    let mut crit: Vec<&Criterion> = Vec::new();
    for c in cells.iter().flatten().flat_map(|c| &c.criteria) {
        if !crit.iter().any(|x| x.name == c.name && x.source == c.source) {
            crit.push(c);
        }
    }
    h.push_str("<div class=\"wide\"><table class=\"criteria\">\n<thead><tr><th scope=\"col\">Criterion</th><th scope=\"col\">Source</th><th scope=\"col\">Required</th>");
    for c in &sc.controllers {
        let _ = write!(h, "<th scope=\"col\">{}</th>", escape(c));
    }
    h.push_str("</tr></thead>\n<tbody>\n<tr><th scope=\"row\" colspan=\"3\">Verdict</th>");
    for (k, cell) in cells.iter().enumerate() {
        let v = cell.map_or(Verdict::NotRun, |c| c.verdict);
        let key = cell.map(|c| c.key_figure.trim()).filter(|k| !k.is_empty()).unwrap_or("—");
        let _ = write!(
            h,
            "<td class=\"v v-{}\" data-controller=\"{}\"><span class=\"verdict\">{}</span><span class=\"key\">{}</span></td>",
            v.slug(),
            escape(&sc.controllers[k]),
            v.label(),
            escape(key)
        );
    }
    h.push_str("</tr>\n");
    for c in &crit {
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{} {}</td>",
            escape(&c.name),
            escape(&c.source),
            c.relation.symbol(),
            escape(&with_unit(c.threshold, &c.unit))
        );
        for cell in &cells {
            let mine =
                cell.and_then(|cell| cell.criteria.iter().find(|x| x.name == c.name && x.source == c.source));
            match mine {
                Some(m) => {
                    let value = m.value.map_or("not measured".to_string(), |v| with_unit(v, &m.unit));
                    let own = if m.threshold != c.threshold || m.relation != c.relation {
                        format!(
                            " <span class=\"small\">(required {} {})</span>",
                            m.relation.symbol(),
                            escape(&with_unit(m.threshold, &m.unit))
                        )
                    } else {
                        String::new()
                    };
                    let _ =
                        write!(h, "<td class=\"num\">{} {}{own}</td>", escape(&value), verdict_mark(m.pass));
                }
                None => h.push_str("<td class=\"num\">—</td>"),
            }
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</tbody>\n</table></div>\n");
    // Errors, and every figure measured, for whoever wants the numbers behind the verdicts.
    for (k, cell) in cells.iter().enumerate() {
        if let Some(e) = cell.and_then(|c| c.error.as_deref()) {
            let _ = writeln!(
                h,
                "<p><b>{}</b>: error</p><p class=\"err\">{}</p>",
                escape(&sc.controllers[k]),
                escape(e)
            );
        }
    }
    let mut names: Vec<&str> = Vec::new();
    for c in cells.iter().flatten() {
        for n in c.figures.keys() {
            if !names.contains(&n.as_str()) {
                names.push(n);
            }
        }
    }
    if !names.is_empty() {
        let _ = write!(h, "<details><summary>All measured figures ({})</summary><div class=\"wide\"><table class=\"figures\"><thead><tr><th scope=\"col\">Figure</th>", names.len());
        for c in &sc.controllers {
            let _ = write!(h, "<th scope=\"col\">{}</th>", escape(c));
        }
        h.push_str("</tr></thead><tbody>\n");
        for n in names {
            let _ = write!(h, "<tr><td>{}</td>", escape(n));
            for cell in &cells {
                match cell.and_then(|c| c.figures.get(n)) {
                    Some(v) => {
                        let _ = write!(h, "<td class=\"num\">{}</td>", escape(&num(*v)));
                    }
                    None => h.push_str("<td class=\"num\">—</td>"),
                }
            }
            h.push_str("</tr>\n");
        }
        h.push_str("</tbody></table></div></details>\n");
    }
    let runs: Vec<String> = cells.iter().flatten().flat_map(|c| c.runs.iter().cloned()).collect();
    if !runs.is_empty() {
        let list: Vec<String> = runs.iter().map(|r| format!("<code>{}</code>", escape(r))).collect();
        let _ = writeln!(h, "<p class=\"small\">Run folders: {}</p>", list.join(", "));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_read_well() {
        assert_eq!(num(0.123456), "0.1235");
        assert_eq!(num(74.0), "74");
        assert_eq!(num(1.83), "1.83");
        assert_eq!(num(-2.5e-6), "-2.500e-6");
        assert_eq!(num(f64::NAN), "NaN");
        assert_eq!(with_unit(1.5, "m"), "1.5 m");
        assert_eq!(with_unit(0.35, "-"), "0.35");
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(escape("<a href='x'>&\"</a>"), "&lt;a href=&#39;x&#39;&gt;&amp;&quot;&lt;/a&gt;");
    }

    #[test]
    fn ids_are_unique_and_usable() {
        let mut ids = Ids::default();
        assert_eq!(ids.take("fmvss126-mu0.9"), "fmvss126-mu0.9");
        assert_eq!(ids.take("fmvss126-mu0.9"), "fmvss126-mu0.9-2");
        assert_eq!(ids.take("a b#c"), "a-b-c");
        assert_eq!(ids.take(""), "section");
    }

    #[test]
    fn svg_prologue_is_stripped_and_ids_are_prefixed() {
        let svg = "<?xml version=\"1.0\"?>\n<!DOCTYPE svg PUBLIC \"x\" \"y\">\n<!-- c -->\n\
                   <svg xmlns=\"http://www.w3.org/2000/svg\" width=\"10\"><defs><clipPath id=\"c1\">\
                   <rect/></clipPath></defs><g clip-path=\"url(#c1)\"><use href=\"#c1\" xlink:href='#c1'/>\
                   <text grid=\"1\">valid=\"x\"</text></g></svg>\n";
        let out = inline_svg(svg, "p", "a <b>").unwrap();
        assert!(out.starts_with("<svg role=\"img\" aria-label=\"a &lt;b&gt;\" xmlns="), "{out}");
        assert!(out.contains("id=\"p-c1\""));
        assert!(out.contains("url(#p-c1)"));
        assert!(out.contains("href=\"#p-c1\""));
        assert!(out.contains("xlink:href='#p-c1'"));
        assert!(out.contains("grid=\"1\""));
        assert!(!out.contains("<?xml") && !out.contains("DOCTYPE"));
    }

    #[test]
    fn unsafe_svg_is_refused() {
        for bad in [
            "<svg><script>alert(1)</script></svg>",
            "<svg onload=\"alert(1)\"></svg>",
            "<svg><rect x=\"1\"\nonclick=\"alert(1)\"/></svg>",
            "<svg><rect x=\"1\"onclick=\"alert(1)\"/></svg>",
            "<svg><image x=\"1\"href=\"file.png\"/></svg>",
            "<svg><image src=pic.png/></svg>",
            "<svg><a href=\"//example.org/\"/></svg>",
            "<svg><image href=\"https://example.org/x.png\"/></svg>",
            "<svg><rect fill=\"url(http://example.org/#p)\"/></svg>",
            "<svg><foreignObject><p>x</p></foreignObject></svg>",
            "<div>not svg</div>",
            "<svg><rect/>",
            "",
        ] {
            assert!(inline_svg(bad, "p", "").is_none(), "{bad}");
        }
        assert!(inline_svg("<svg><text>on the road = fine</text></svg>", "p", "").is_some());
    }
}
