//! The scorecard of a campaign: per test (at one set of conditions) and controller, each criterion
//! with its threshold, the measured value and the verdict. `evsc-campaign` fills it; this module
//! holds its types (written as `scorecard.json`) and draws it.

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// How a measured value is held against its threshold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Relation {
    /// Passes when value ≤ threshold.
    #[serde(rename = "<=")]
    AtMost,
    /// Passes when value ≥ threshold.
    #[serde(rename = ">=")]
    AtLeast,
}

impl Relation {
    pub fn symbol(self) -> &'static str {
        match self {
            Relation::AtMost => "≤",
            Relation::AtLeast => "≥",
        }
    }

    pub fn holds(self, value: f64, threshold: f64) -> bool {
        match self {
            Relation::AtMost => value <= threshold,
            Relation::AtLeast => value >= threshold,
        }
    }
}

/// One criterion of a standard (or of evsc, where `source` says so).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Criterion {
    /// What is measured, e.g. "yaw-rate ratio 1.00 s after completion of steer".
    pub name: String,
    /// Where the criterion comes from, e.g. "FMVSS 126 S5.2.1".
    pub source: String,
    pub relation: Relation,
    pub threshold: f64,
    /// The measured value; `None` when it could not be measured (then the criterion fails).
    pub value: Option<f64>,
    pub unit: String,
    pub pass: bool,
}

impl Criterion {
    /// A criterion judged on its value (a missing or non-finite value fails).
    pub fn new(
        name: impl Into<String>,
        source: impl Into<String>,
        relation: Relation,
        threshold: f64,
        value: Option<f64>,
        unit: impl Into<String>,
    ) -> Criterion {
        let value = value.filter(|v| v.is_finite());
        let pass = value.is_some_and(|v| relation.holds(v, threshold));
        Criterion {
            name: name.into(),
            source: source.into(),
            relation,
            threshold,
            value,
            unit: unit.into(),
            pass,
        }
    }
}

/// The verdict of a cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Every criterion holds.
    Pass,
    /// At least one criterion fails.
    Fail,
    /// The test has no pass/fail criterion: the figures are information.
    Info,
    /// The run could not be carried out or scored (panic, non-finite state, solver failure).
    Error,
    /// Not run: the campaign was interrupted first.
    NotRun,
}

/// One test at one set of conditions, for one controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub controller: String,
    pub verdict: Verdict,
    /// The figure shown in the scorecard's cell, e.g. "0.12 / 0.03" or "74 km/h".
    pub key_figure: String,
    pub criteria: Vec<Criterion>,
    /// Every figure measured (names with units as in `summary.json`'s `maneuver`).
    pub figures: BTreeMap<String, f64>,
    /// Why the cell is an error, or what else went wrong.
    pub error: Option<String>,
    /// The run folders of this cell, relative to the campaign folder.
    pub runs: Vec<String>,
}

/// One row of the scorecard: a test at one set of conditions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestRow {
    /// Unique id, e.g. `fmvss126-mu0.9`; also the folder of its runs.
    pub id: String,
    /// The test's kind, e.g. `fmvss126`, `iso3888-2`.
    pub test: String,
    /// Human title, e.g. "FMVSS 126 sine with dwell".
    pub title: String,
    /// Conditions in words, e.g. "μ 0.9, 80 km/h, coasting".
    pub conditions: String,
    pub mu: f64,
    /// What the key figure of each cell is, e.g. "largest yaw ratio at 1 s / 1.75 s".
    pub key_figure: String,
    /// One cell per controller, in the scorecard's controller order.
    pub cells: Vec<Cell>,
}

/// Per controller: the counts of verdicts and the paper's indices per test row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Totals {
    pub controller: String,
    pub pass: usize,
    pub fail: usize,
    pub info: usize,
    pub error: usize,
    pub not_run: usize,
    /// Test row id → index name → value (Pγ, PVy, PT, Pκ, torque oscillation …).
    pub indices: BTreeMap<String, BTreeMap<String, f64>>,
}

/// The whole scorecard (`scorecard.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scorecard {
    /// Campaign name (`default`, or the campaign file's stem).
    pub campaign: String,
    /// True when the campaign was interrupted: some cells are `not-run`.
    pub partial: bool,
    pub controllers: Vec<String>,
    pub tests: Vec<TestRow>,
    pub totals: Vec<Totals>,
    /// Wall time of the campaign [s].
    pub wall_time_s: f64,
    /// evsc version that ran it.
    pub version: String,
}

impl Verdict {
    /// The verdict in words, as the picture and the page show it.
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Pass => "pass",
            Verdict::Fail => "fail",
            Verdict::Info => "info",
            Verdict::Error => "error",
            Verdict::NotRun => "not run",
        }
    }

    /// The serde name (`pass`, `fail`, `info`, `error`, `not-run`), also the page's CSS class.
    pub fn slug(self) -> &'static str {
        match self {
            Verdict::Pass => "pass",
            Verdict::Fail => "fail",
            Verdict::Info => "info",
            Verdict::Error => "error",
            Verdict::NotRun => "not-run",
        }
    }
}

impl Totals {
    /// Tests with a verdict to pass: all but the information-only ones.
    pub fn judged(&self) -> usize {
        self.pass + self.fail + self.error + self.not_run
    }

    /// "N/M passed".
    pub fn passed_text(&self) -> String {
        format!("{}/{} passed", self.pass, self.judged())
    }
}

impl Scorecard {
    /// Recomputes `totals` from the cells.
    pub fn tally(&mut self) {
        self.totals = (0..self.controllers.len()).map(|k| self.count(k)).collect();
    }

    /// The cell of controller number `k` in `row`: the `k`-th cell when it names that controller,
    /// otherwise the cell that does (a row filled in another order), `None` when there is none.
    pub fn cell<'a>(&self, row: &'a TestRow, k: usize) -> Option<&'a Cell> {
        let name = self.controllers.get(k)?;
        match row.cells.get(k) {
            Some(c) if &c.controller == name => Some(c),
            _ => row.cells.iter().find(|c| &c.controller == name),
        }
    }

    /// Each controller's totals in controller order: from `totals` where it has them, counted
    /// from the cells otherwise (so an untallied scorecard still shows its counts).
    pub fn totals_in_order(&self) -> Vec<Totals> {
        self.controllers
            .iter()
            .enumerate()
            .map(|(k, c)| match self.totals.iter().find(|t| &t.controller == c) {
                Some(t) => t.clone(),
                None => self.count(k),
            })
            .collect()
    }

    /// Cells that did not run, as (row, controller) pairs.
    pub fn not_run(&self) -> Vec<(&TestRow, &str)> {
        let mut v = Vec::new();
        for row in &self.tests {
            for (k, c) in self.controllers.iter().enumerate() {
                if self.cell(row, k).is_none_or(|cell| cell.verdict == Verdict::NotRun) {
                    v.push((row, c.as_str()));
                }
            }
        }
        v
    }

    fn count(&self, k: usize) -> Totals {
        let mut t = Totals {
            controller: self.controllers.get(k).cloned().unwrap_or_default(),
            pass: 0,
            fail: 0,
            info: 0,
            error: 0,
            not_run: 0,
            indices: BTreeMap::new(),
        };
        for row in &self.tests {
            let Some(cell) = self.cell(row, k) else { continue };
            match cell.verdict {
                Verdict::Pass => t.pass += 1,
                Verdict::Fail => t.fail += 1,
                Verdict::Info => t.info += 1,
                Verdict::Error => t.error += 1,
                Verdict::NotRun => t.not_run += 1,
            }
            let ix: BTreeMap<String, f64> = cell
                .figures
                .iter()
                .filter(|(n, _)| n.starts_with("index_"))
                .map(|(n, v)| (n.clone(), *v))
                .collect();
            if !ix.is_empty() {
                t.indices.insert(row.id.clone(), ix);
            }
        }
        t
    }
}

/// A wall time in words: "42.0 s", "3 min 07 s", "1 h 05 min".
pub fn wall_time_text(s: f64) -> String {
    if !s.is_finite() || s < 0.0 {
        return "unknown".into();
    }
    if s < 60.0 {
        return format!("{s:.1} s");
    }
    let total = s.round() as u64;
    if total < 3600 {
        format!("{} min {:02} s", total / 60, total % 60)
    } else {
        format!("{} h {:02} min", total / 3600, (total % 3600) / 60)
    }
}

// ---- The picture -------------------------------------------------------------------------------

const PAD: u32 = 16;
const TITLE_H: u32 = 62;
const HEADER_H: u32 = 38;
const ROW_H: u32 = 44;
const FOOTER_H: u32 = 50;
const LEGEND_H: u32 = 40;
const LABEL_MAX_W: u32 = 620;
/// Beyond these the picture would be too large to open; the page's table still shows them all.
const MAX_ROWS: usize = 300;
const MAX_COLUMNS: usize = 24;
const MORE_H: u32 = 24;
const COL_MAX_W: u32 = 300;

const INK: RGBColor = RGBColor(25, 25, 25);
const MUTED: RGBColor = RGBColor(95, 95, 95);
const RULE: RGBColor = RGBColor(255, 255, 255);
const HEAD_BG: RGBColor = RGBColor(52, 61, 77);
const FOOT_BG: RGBColor = RGBColor(232, 234, 238);
const STRIPE: RGBColor = RGBColor(246, 247, 249);
const PARTIAL: RGBColor = RGBColor(180, 30, 30);

/// Background and text colour of a verdict's cell.
pub fn verdict_colors(v: Verdict) -> (RGBColor, RGBColor) {
    match v {
        Verdict::Pass => (RGBColor(146, 208, 146), RGBColor(10, 60, 20)),
        Verdict::Fail => (RGBColor(238, 122, 122), RGBColor(90, 0, 0)),
        Verdict::Info => (RGBColor(212, 225, 241), RGBColor(25, 50, 90)),
        Verdict::Error => (RGBColor(80, 80, 80), RGBColor(255, 255, 255)),
        Verdict::NotRun => (RGBColor(255, 255, 255), RGBColor(120, 120, 120)),
    }
}

fn font(size: u32) -> FontDesc<'static> {
    (crate::plot::FAMILY, size).into_font()
}

/// Width of `text` at `size` px; a rough estimate when the font cannot measure it.
fn text_w(text: &str, size: u32) -> u32 {
    font(size).box_size(text).map(|b| b.0).unwrap_or_else(|_| text.chars().count() as u32 * size * 6 / 10)
}

/// `text` cut with "…" to fit `max_w` px, so no hostile or long name can widen the picture
/// without bound.
fn fit(text: &str, size: u32, max_w: u32) -> String {
    if text_w(text, size) <= max_w {
        return text.to_string();
    }
    // The longest prefix that fits with the ellipsis, found by bisection (names may be long).
    let chars: Vec<char> = text.chars().collect();
    let cut = |n: usize| chars[..n].iter().collect::<String>() + "…";
    let (mut lo, mut hi) = (0, chars.len());
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        if text_w(&cut(mid), size) <= max_w {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    cut(lo)
}

fn row_label(row: &TestRow) -> String {
    match (row.title.trim(), row.conditions.trim()) {
        ("", "") => row.id.clone(),
        (t, "") => t.to_string(),
        ("", c) => format!("{} — {c}", row.id),
        (t, c) => format!("{t} — {c}"),
    }
}

/// Everything the picture shows, measured.
struct Layout {
    title: String,
    subtitle: String,
    partial: Option<String>,
    labels: Vec<String>,
    heads: Vec<String>,
    /// Per row, per controller: verdict and key figure (fitted).
    cells: Vec<Vec<(Verdict, String)>>,
    feet: Vec<(String, String)>,
    /// Rows and controllers left out of the picture.
    more: Option<String>,
    label_w: u32,
    col_w: u32,
    size: (u32, u32),
}

fn layout(sc: &Scorecard) -> Layout {
    let mut totals = sc.totals_in_order();
    totals.truncate(MAX_COLUMNS);
    let rows = &sc.tests[..sc.tests.len().min(MAX_ROWS)];
    let ncol = sc.controllers.len().min(MAX_COLUMNS);
    let left_out: Vec<String> =
        [(sc.tests.len() - rows.len(), "test rows"), (sc.controllers.len() - ncol, "controllers")]
            .iter()
            .filter(|(n, _)| *n > 0)
            .map(|(n, what)| format!("{n} more {what}"))
            .collect();
    let more = (!left_out.is_empty())
        .then(|| format!("… {} not drawn: see the report's table", left_out.join(" and ")));
    let labels: Vec<String> = rows.iter().map(|r| fit(&row_label(r), 14, LABEL_MAX_W)).collect();
    let heads: Vec<String> = sc.controllers[..ncol].iter().map(|c| fit(c, 15, COL_MAX_W)).collect();
    let cells: Vec<Vec<(Verdict, String)>> = rows
        .iter()
        .map(|row| {
            (0..ncol)
                .map(|k| match sc.cell(row, k) {
                    Some(c) => (c.verdict, fit(c.key_figure.trim(), 14, COL_MAX_W)),
                    None => (Verdict::NotRun, String::new()),
                })
                .collect()
        })
        .collect();
    let feet: Vec<(String, String)> = totals
        .iter()
        .map(|t| {
            let mut rest = Vec::new();
            for (n, what) in [(t.fail, "fail"), (t.error, "error"), (t.not_run, "not run"), (t.info, "info")]
            {
                if n > 0 {
                    rest.push(format!("{n} {what}"));
                }
            }
            (t.passed_text(), rest.join(" · "))
        })
        .collect();
    let label_w = labels
        .iter()
        .map(|l| text_w(l, 14))
        .chain([text_w("Test — conditions", 14), text_w("Total", 14)])
        .max()
        .unwrap_or(0)
        + 28;
    let col_w = heads
        .iter()
        .map(|h| text_w(h, 15))
        .chain(cells.iter().flatten().map(|(_, k)| text_w(k, 14)))
        .chain(feet.iter().map(|(a, b)| text_w(a, 14).max(text_w(b, 11))))
        .max()
        .unwrap_or(0)
        .clamp(96, COL_MAX_W)
        + 24;
    let missing = sc.not_run().len();
    let partial = sc.partial.then(|| {
        let all = sc.tests.len() * sc.controllers.len();
        format!("PARTIAL — {missing} of {all} cells not run")
    });
    let title = fit(&format!("Scorecard — campaign {}", sc.campaign), 22, LABEL_MAX_W + 4 * COL_MAX_W);
    let subtitle = format!(
        "evsc {} · {} test rows × {} controllers · wall time {}",
        sc.version,
        sc.tests.len(),
        sc.controllers.len(),
        wall_time_text(sc.wall_time_s)
    );
    let subtitle = fit(&subtitle, 13, LABEL_MAX_W + 4 * COL_MAX_W);
    let table_w = label_w + col_w * ncol as u32;
    let title_w = text_w(&title, 22) + partial.as_ref().map_or(0, |p| text_w(p, 16) + 24);
    let legend_w = 5 * 110;
    let width = 2 * PAD + table_w.max(title_w).max(text_w(&subtitle, 13)).max(legend_w);
    let height = 2 * PAD
        + TITLE_H
        + HEADER_H
        + ROW_H * rows.len() as u32
        + FOOTER_H
        + LEGEND_H
        + if more.is_some() { MORE_H } else { 0 };
    Layout {
        title,
        subtitle,
        partial,
        labels,
        heads,
        cells,
        feet,
        more,
        label_w,
        col_w,
        size: (width, height),
    }
}

/// Pixel size of the scorecard picture: it grows by one row height per test row and one column
/// width per controller.
pub fn picture_size(sc: &Scorecard) -> Result<(u32, u32)> {
    crate::plot::register_font()?;
    Ok(layout(sc).size)
}

/// Writes `<base>.png` and `<base>.svg` (each atomically): the pass/fail matrix of tests ×
/// controllers, each cell coloured by its verdict and showing its key figure, with each
/// controller's pass count below.
pub fn save(sc: &Scorecard, base: &Path) -> Result<Vec<PathBuf>> {
    crate::plot::register_font()?;
    let l = layout(sc);
    crate::plot::save_png_svg(base, l.size, |root| draw(root, &l), |root| draw(root, &l))
}

/// The scorecard picture as SVG text (what [`save`] writes as `<base>.svg`).
pub fn svg(sc: &Scorecard) -> Result<String> {
    crate::plot::register_font()?;
    let l = layout(sc);
    crate::plot::svg_string(l.size, |root| draw(root, &l))
}

fn text_at<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    text: &str,
    (x, y): (i32, i32),
    size: u32,
    color: RGBColor,
    h: HPos,
) -> Result<(), String> {
    if text.is_empty() {
        return Ok(());
    }
    let style = TextStyle::from(font(size)).color(&color).pos(Pos::new(h, VPos::Center));
    root.draw(&Text::new(text.to_string(), (x, y), style)).map_err(|e| e.to_string())
}

fn rect<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (x0, y0): (i32, i32),
    (x1, y1): (i32, i32),
    fill: RGBColor,
) -> Result<(), String> {
    root.draw(&Rectangle::new([(x0, y0), (x1, y1)], fill.filled())).map_err(|e| e.to_string())
}

/// Diagonal hatching of a box, marking a cell that did not run.
fn hatch<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (x0, y0): (i32, i32),
    (x1, y1): (i32, i32),
) -> Result<(), String> {
    let (w, h) = (x1 - x0, y1 - y0);
    let style = ShapeStyle::from(&RGBColor(205, 205, 205)).stroke_width(1);
    let mut d = 8;
    while d < w + h {
        // The 45° line x + y = x0 + y0 + d, clipped to the box.
        let a = if d <= w { (x0 + d, y0) } else { (x1, y0 + d - w) };
        let b = if d <= h { (x0, y0 + d) } else { (x0 + d - h, y1) };
        root.draw(&PathElement::new(vec![a, b], style)).map_err(|e| e.to_string())?;
        d += 10;
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, l: &Layout) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (pad, lw, cw) = (PAD as i32, l.label_w as i32, l.col_w as i32);
    let ncol = l.heads.len() as i32;
    let right = pad + lw + cw * ncol;

    // Title, the partial mark beside it, and the subtitle.
    text_at(root, &l.title, (pad, pad + 14), 22, INK, HPos::Left)?;
    if let Some(p) = &l.partial {
        let x = pad + text_w(&l.title, 22) as i32 + 18;
        let w = text_w(p, 16) as i32 + 16;
        rect(root, (x, pad + 1), (x + w, pad + 27), PARTIAL)?;
        text_at(root, p, (x + 8, pad + 14), 16, WHITE, HPos::Left)?;
    }
    text_at(root, &l.subtitle, (pad, pad + 42), 13, MUTED, HPos::Left)?;

    // Header row.
    let mut y = pad + TITLE_H as i32;
    rect(root, (pad, y), (right, y + HEADER_H as i32), HEAD_BG)?;
    let mid = y + HEADER_H as i32 / 2;
    text_at(root, "Test — conditions", (pad + 12, mid), 14, WHITE, HPos::Left)?;
    for (k, h) in l.heads.iter().enumerate() {
        let x = pad + lw + cw * k as i32;
        text_at(root, h, (x + cw / 2, mid), 15, WHITE, HPos::Center)?;
    }
    y += HEADER_H as i32;

    // One row per test.
    for (i, (label, cells)) in l.labels.iter().zip(&l.cells).enumerate() {
        let (top, bottom) = (y, y + ROW_H as i32);
        if i % 2 == 1 {
            rect(root, (pad, top), (pad + lw, bottom), STRIPE)?;
        }
        text_at(root, label, (pad + 12, top + ROW_H as i32 / 2), 14, INK, HPos::Left)?;
        for (k, (verdict, key)) in cells.iter().enumerate() {
            let x = pad + lw + cw * k as i32;
            let (bg, fg) = verdict_colors(*verdict);
            rect(root, (x, top), (x + cw, bottom), bg)?;
            let cx = x + cw / 2;
            if *verdict == Verdict::NotRun {
                hatch(root, (x, top), (x + cw, bottom))?;
                // A white plate keeps the dash readable over the hatching.
                rect(root, (cx - 34, top + 12), (cx + 34, bottom - 12), WHITE)?;
                text_at(root, "— not run", (cx, top + ROW_H as i32 / 2), 12, fg, HPos::Center)?;
                continue;
            }
            let word = verdict.label().to_uppercase();
            if key.is_empty() {
                text_at(root, &word, (cx, top + ROW_H as i32 / 2), 14, fg, HPos::Center)?;
            } else {
                text_at(root, &word, (cx, top + 12), 10, fg, HPos::Center)?;
                text_at(root, key, (cx, top + 29), 14, fg, HPos::Center)?;
            }
        }
        y = bottom;
    }

    // Footer: each controller's pass count.
    let fh = FOOTER_H as i32;
    rect(root, (pad, y), (right, y + fh), FOOT_BG)?;
    text_at(root, "Total", (pad + 12, y + fh / 2), 14, INK, HPos::Left)?;
    for (k, (passed, rest)) in l.feet.iter().enumerate() {
        let cx = pad + lw + cw * k as i32 + cw / 2;
        if rest.is_empty() {
            text_at(root, passed, (cx, y + fh / 2), 14, INK, HPos::Center)?;
        } else {
            text_at(root, passed, (cx, y + 17), 14, INK, HPos::Center)?;
            text_at(root, rest, (cx, y + 36), 11, MUTED, HPos::Center)?;
        }
    }

    // White rules between cells and a frame around the table.
    let table_top = pad + TITLE_H as i32;
    let table_bottom = y + fh;
    for k in 0..=ncol {
        let x = pad + lw + cw * k;
        let c = if k == ncol { MUTED } else { RULE };
        root.draw(&PathElement::new(vec![(x, table_top), (x, table_bottom)], c)).map_err(e)?;
    }
    let mut ry = table_top + HEADER_H as i32;
    for _ in 0..=l.labels.len() {
        root.draw(&PathElement::new(vec![(pad + lw, ry), (right, ry)], RULE)).map_err(e)?;
        ry += ROW_H as i32;
    }
    let frame =
        [(pad, table_top), (right, table_top), (right, table_bottom), (pad, table_bottom), (pad, table_top)];
    root.draw(&PathElement::new(frame.to_vec(), MUTED)).map_err(e)?;

    let mut ly = table_bottom + 24;
    if let Some(more) = &l.more {
        text_at(root, more, (pad, ly - 4), 13, MUTED, HPos::Left)?;
        ly += MORE_H as i32;
    }
    // Legend of the verdict colours.
    let mut x = pad;
    for v in [Verdict::Pass, Verdict::Fail, Verdict::Info, Verdict::Error, Verdict::NotRun] {
        let (bg, _) = verdict_colors(v);
        rect(root, (x, ly - 8), (x + 22, ly + 8), bg)?;
        if v == Verdict::NotRun {
            hatch(root, (x, ly - 8), (x + 22, ly + 8))?;
        }
        root.draw(&Rectangle::new([(x, ly - 8), (x + 22, ly + 8)], MUTED)).map_err(e)?;
        text_at(root, v.label(), (x + 30, ly), 13, INK, HPos::Left)?;
        x += 110;
    }
    root.present().map_err(e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn criteria_judge_their_values() {
        let c = Criterion::new("ratio", "FMVSS 126", Relation::AtMost, 0.35, Some(0.2), "-");
        assert!(c.pass);
        assert!(!Criterion::new("ratio", "FMVSS 126", Relation::AtMost, 0.35, Some(0.36), "-").pass);
        assert!(Criterion::new("lat", "FMVSS 126", Relation::AtLeast, 1.83, Some(1.83), "m").pass);
        assert!(!Criterion::new("lat", "FMVSS 126", Relation::AtLeast, 1.83, None, "m").pass);
        assert!(!Criterion::new("lat", "FMVSS 126", Relation::AtLeast, 1.83, Some(f64::NAN), "m").pass);
    }
}
