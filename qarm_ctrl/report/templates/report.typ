// The design report's PDF layout. The content is data (content.json, written by
// qarm_ctrl/report/typeset.py from the report's blocks); this file only lays it out.
#let data = json("content.json")
#let meta = data.meta
#let status-colour = (
  pass: rgb("#1b7f3b"), fail: rgb("#c0262d"), skip: rgb("#7a7a7a"), info: rgb("#2f5d9b"),
)
#let row-tint = (fail: rgb("#fbe9ea"), skip: rgb("#f2f2f2"))

#set document(
  title: meta.title,
  date: datetime(year: meta.date.at(0), month: meta.date.at(1), day: meta.date.at(2)),
)
#set page(
  paper: "a4",
  margin: (x: 2cm, top: 2cm, bottom: 2.5cm),
  footer: context {
    set text(size: 7pt, fill: luma(80))
    line(length: 100%, stroke: 0.4pt + luma(170))
    v(-2pt)
    grid(
      columns: (1fr, auto),
      column-gutter: 1em,
      text(weight: "bold", meta.subject),
      [Page #counter(page).display() of #counter(page).final().first()],
    )
    v(-4pt)
    [#meta.date_text · #meta.version · #meta.source]
  },
)
#set text(font: "DejaVu Sans", size: 9pt, lang: "en")
#set par(justify: false, leading: 0.62em, spacing: 0.95em)
#show math.equation: set text(font: "New Computer Modern Math", size: 10.5pt)
#show raw: set text(font: "DejaVu Sans Mono", size: 1.15em)
#set heading(numbering: "1")
#show heading: set text(font: "DejaVu Sans")
#show heading.where(level: 1): it => { v(0.6em); text(size: 13pt, it); v(0.2em) }
#show heading.where(level: 2): set text(size: 10.5pt)
#show heading.where(level: 3): set text(size: 9.5pt)
#set math.equation(numbering: "(1)")
#show figure.where(kind: table): set figure.caption(position: top)
#show figure.where(kind: table): set block(breakable: true)
#show figure.caption: set text(size: 8.5pt)
#show figure.caption: it => align(left, it)
#show ref: set text(fill: rgb("#2f5d9b"))
#show outline.entry.where(level: 1): set text(weight: "bold")

#let spans(s) = {
  for sp in s {
    let (kind, t) = sp
    if kind == "code" { raw(t) }
    else if kind == "strong" { strong(t) }
    else if kind == "ref" { ref(label(t)) }
    else { t }
  }
}

#let badge(t, status) = box(
  fill: status-colour.at(status), inset: (x: 3pt, y: 1.6pt), outset: (y: 1pt), radius: 2pt,
  text(fill: white, weight: "bold", size: 0.92em, t),
)

#let cell(c) = if "badge" in c { badge(c.t, c.badge) } else { c.t }

#let table-block(b) = {
  let n = b.header.len()
  let cols = b.widths.map(w => if w == "auto" { auto } else { w * 1fr })
  let size = if b.size == "normal" { 8pt } else { 7pt }
  let fig = figure(
    kind: table,
    caption: b.caption,
    {
      set text(size: size)
      set par(justify: false, leading: 0.45em)
      table(
        columns: cols,
        inset: (x: 3.2pt, y: 2.6pt),
        stroke: (x, y) => (
          top: if y <= 1 { 0.6pt + luma(90) } else { 0.3pt + luma(200) },
          bottom: 0.6pt + luma(90),
        ),
        align: (x, y) => (if b.align.at(x) == "right" { right } else { left }) + top,
        fill: (x, y) => if y == 0 { luma(236) } else if b.classes.len() >= y {
          row-tint.at(b.classes.at(y - 1), default: none)
        },
        table.header(repeat: true, ..b.header.map(h => strong(h))),
        ..b.rows.map(r => r.map(cell)).flatten(),
      )
    },
  )
  let out = if b.id != "" [#fig #label(b.id)] else { fig }
  // A wide table gets landscape pages of its own.
  if b.size == "wide" { page(flipped: true, out) } else { out }
}

#let render-block(b) = {
  if b.kind == "paragraph" { par(spans(b.spans)) }
  else if b.kind == "heading" {
    let h = heading(level: b.level, numbering: none, outlined: b.level <= 2, spans(b.spans))
    if b.id != "" [#h #label(b.id)] else { h }
  }
  else if b.kind == "list" { list(..b.items.map(i => spans(i))) }
  else if b.kind == "table" { table-block(b) }
  else if b.kind == "equation" {
    let e = math.equation(block: true, eval(b.math, mode: "math"))
    if b.id != "" [#e #label(b.id)] else { e }
  }
  else if b.kind == "pre" {
    block(fill: luma(246), inset: 6pt, radius: 2pt, width: 100%,
          text(size: 7pt, raw(b.text, block: true)))
  }
  else if b.kind == "figure" {
    let f = figure(image(b.file, width: b.width * 1pt), caption: b.caption)
    if b.id != "" [#f #label(b.id)] else { f }
  }
}

// -- title block and contents --
#block(width: 100%, {
  text(size: 17pt, weight: "bold", meta.title)
  v(0.3em)
  text(size: 8.5pt, fill: luma(60))[#meta.subject · #meta.date_text · #meta.version]
})
#par(spans(meta.description))
#outline(title: [Contents], depth: 2, indent: 1.2em)

#let main = data.sections.filter(s => not s.appendix)
#let appendix = data.sections.filter(s => s.appendix)

#for s in main {
  [#heading(level: 1, s.title) #label("sec-" + s.key)]
  for b in s.blocks { render-block(b) }
}

// The colophon closes the body (after the appendix, a landscape table would leave it a
// page of its own).
#v(1.5em)
#text(size: 7.5pt, fill: luma(80), meta.colophon)

#if appendix.len() > 0 {
  pagebreak(weak: true)
  counter(heading).update(0)
  set heading(numbering: "A", supplement: [Appendix])
  for s in appendix {
    [#heading(level: 1, s.title) #label("sec-" + s.key)]
    for b in s.blocks { render-block(b) }
  }
}
