//! The page's style sheet, inlined in its `<head>`: verdict colours, tables, figures, and the
//! print layout (one test per page, details opened).

pub(super) const CSS: &str = r#"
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
