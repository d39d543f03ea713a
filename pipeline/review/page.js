// The review page's script: renders the items from the embedded JSON, filters them, copies decision rows and
// downloads the selected ones as a decisions CSV (the Python csv module's dialect: comma, double quotes).
"use strict";
const DATA = JSON.parse(document.getElementById("review-data").textContent);
const SVG = "http://www.w3.org/2000/svg";
const FILTERS = { rule: "f-rule", class: "f-class", flight: "f-flight", source: "f-source" };

function el(tag, attrs, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
  for (const c of children) node.append(c);
  return node;
}

function svgEl(tag, attrs) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  return node;
}

// One CSV cell as Python's csv.writer (QUOTE_MINIMAL) writes it.
function csvCell(value) {
  const s = value === null || value === undefined ? "" : String(value);
  return /[",\r\n]/.test(s) ? '"' + s.replace(/"/g, '""') + '"' : s;
}

// A row group's CSV lines: one per frame it applies to (null: the whole track, an empty frame cell).
function rowLines(item, group) {
  if (group.text !== undefined) return [group.text];   // a decision already in the file: its own line
  const reason = document.getElementById("reason-" + item.id).value.trim() || group.reason;
  const reviewer = document.getElementById("reviewer").value.trim() || "<reviewer>";
  return group.frames.map((frame) => [item.part, item.flight_id, frame === null ? "" : frame, item.object_id,
                                      group.action, group.rule, group.value, reason, reviewer].map(csvCell).join(","));
}

function say(text) { document.getElementById("status").textContent = text; }

function reviewerGiven() {
  if (document.getElementById("reviewer").value.trim()) return true;
  say("enter your name in 'reviewer' first");
  return false;
}

async function copy(text, button) {
  try {
    await navigator.clipboard.writeText(text);
  } catch (err) {   // no clipboard permission (some file:// set-ups): copy through a selected text area
    const area = el("textarea", {}, text);
    document.body.append(area);
    area.select();
    document.execCommand("copy");
    area.remove();
  }
  button.dataset.copied = text;
  say("copied: " + text);
}

function range(values) {
  const known = values.filter((v) => v !== null);
  return known.length ? Math.max(...known) : null;
}

// The object's range track: raw (grey) and fixed (blue) range over the frame number, rule and decision marks.
function trackSvg(item) {
  const t = DATA.tracks[item.track];
  const W = 460, H = 120, L = 44, R = 8, T = 8, B = 22;
  const svg = svgEl("svg", { class: "track", width: W, height: H, viewBox: `0 0 ${W} ${H}`, role: "img",
                             "aria-label": "range track of " + item.object_id });
  if (!t) {
    svg.append(Object.assign(svgEl("text", { x: 10, y: H / 2 }), { textContent: "object not in the objects table" }));
    return svg;
  }
  const f0 = t.f[0], f1 = Math.max(t.f[t.f.length - 1], f0 + 1);
  const top = Math.max(range(t.raw) || 0, range(t.fixed) || 0) || 1;
  const x = (f) => L + (f - f0) / (f1 - f0) * (W - L - R);
  const y = (r) => T + (1 - r / top) * (H - T - B);
  const runs = [];
  for (const f of item.frames) {
    const last = runs[runs.length - 1];
    if (last && f === last[1] + 1) last[1] = f; else runs.push([f, f]);
  }
  for (const [a, b] of runs) {
    svg.append(svgEl("rect", { x: x(a) - 1, y: T, width: Math.max(2, x(b) - x(a) + 2), height: H - T - B,
                               fill: "#f4c7c7", class: "item-frames" }));
  }
  const path = (values) => {
    let d = "", pen = false;
    t.f.forEach((f, i) => {
      const v = values[i];
      if (v === null) { pen = false; return; }
      d += (pen ? "L" : "M") + x(f).toFixed(1) + " " + y(v).toFixed(1);
      pen = true;
    });
    return d;
  };
  svg.append(svgEl("path", { d: path(t.raw) || "M0 0", fill: "none", stroke: "#999", "stroke-width": 1,
                             class: "raw" }));
  svg.append(svgEl("path", { d: path(t.fixed) || "M0 0", fill: "none", stroke: "#1f6fd0", "stroke-width": 1.5,
                             class: "fixed" }));
  for (const f of t.ruled) svg.append(svgEl("line", { x1: x(f), x2: x(f), y1: H - B, y2: H - B + 5,
                                                      stroke: "#e08a00", class: "ruled" }));
  for (const f of t.decided) svg.append(svgEl("line", { x1: x(f), x2: x(f), y1: H - B + 5, y2: H - B + 10,
                                                        stroke: "#8a3fc0", "stroke-width": 2, class: "decided" }));
  const label = (text, attrs) => { const n = svgEl("text", { "font-size": 10, fill: "#555", ...attrs });
                                   n.textContent = text; svg.append(n); };
  if (range(t.raw) === null && range(t.fixed) === null) label("no range labelled", { x: L + 6, y: T + 14 });
  label(Math.round(top) + " m", { x: 2, y: T + 8 });
  label("0 m", { x: 2, y: H - B });
  label("frame " + f0, { x: L, y: H - 1 });
  label(String(t.f[t.f.length - 1]), { x: W - R, y: H - 1, "text-anchor": "end" });
  return svg;
}

function crops(item) {
  return item.crops.map((c) => c.src
    ? el("figure", {}, el("img", { src: c.src, alt: item.object_id + " " + c.label }), el("figcaption", {}, c.label))
    : el("figure", {}, el("div", { class: "missing" }, c.note), el("figcaption", {}, c.label)));
}

function changes(item) {
  if (!item.changes.length) return "";
  const lines = item.changes.map((c) => `frame ${c.frame}: ${c.before} -> ${c.after}`).join("\n");
  return el("div", { class: "changes" }, el("pre", {}, lines));
}

function rowsBlock(item) {
  const block = el("div", { class: "rows" });
  if (item.rows.some((g) => g.text === undefined)) {
    block.append(el("label", {}, "reason ", el("input", { class: "reason", id: "reason-" + item.id, type: "text",
                                                          placeholder: "default: the reason in each row" })));
  }
  item.rows.forEach((group, i) => {
    const literal = group.text !== undefined;
    const n = literal ? 1 : group.frames.length;
    const code = el("code", { class: "decision" });
    const label = literal ? "copy line " + group.line : `copy ${group.action}` + (n > 1 ? ` (${n} rows)` : "");
    const button = el("button", { type: "button", class: "copy", "data-action": literal ? "" : group.action }, label);
    button.addEventListener("click", () => { if (literal || reviewerGiven()) copy(rowLines(item, group).join("\n"), button); });
    const box = el("input", { type: "checkbox", class: "pick", "data-item": item.id, "data-row": i });
    box.addEventListener("change", updateSelected);
    // Many rows (a rule on many frames): the first is shown, the rest folded away.
    const shown = n > 3 ? el("details", {}, el("summary", {}, code), el("code", { class: "more" })) : code;
    block.append(el("div", { class: "row" }, literal ? "in review/decisions.csv:" : box, button, shown));
  });
  if (!item.rows.length) block.append(el("div", { class: "row" }, "no decision row applies"));
  return block;
}

function refreshRows() {
  for (const item of DATA.items) {
    const rows = document.querySelectorAll(`#item-${item.id} div.row`);
    item.rows.forEach((group, i) => {
      const lines = rowLines(item, group);
      const more = rows[i].querySelector("code.more");
      rows[i].querySelector("code.decision").textContent = more ? lines[0] + `  ... ${lines.length - 1} more` : lines.join("\n");
      if (more) more.textContent = lines.slice(1).join("\n");
    });
  }
}

function article(item) {
  const where = `${item.part}/${item.flight_id}`;
  const what = item.kind === "suspect" ? `suspect #${item.rank} ${item.source}/${item.check} (score ${item.score.toFixed(3)})`
                                       : `${item.rule} (${item.action}${item.field ? ", " + item.field : ""})`;
  const frames = item.frames.length ? (item.frames.length === 1 ? "frame " + item.frames[0]
      : `${item.frames.length} frames ${item.frames[0]}-${item.frames[item.frames.length - 1]}`) : "whole track";
  const node = el("article", { class: "item " + item.kind, id: "item-" + item.id },
    el("h2", {}, `${item.object_id} (${item.class}) - ${what}`),
    el("div", { class: "meta" }, `${where} - ${frames}${item.split ? " - split " + item.split : ""}`),
    el("div", { class: "body" }, ...crops(item), trackSvg(item),
       el("div", { class: "evidence" }, el("p", {}, item.evidence), changes(item))),
    rowsBlock(item));
  node.dataset.rule = item.rule;
  node.dataset.class = item.class || "";
  node.dataset.flight = where;
  node.dataset.source = `${item.source}/${item.check}`;
  node.dataset.text = [item.object_id, where, item.class, item.rule, item.check, item.evidence, item.split]
    .join(" ").toLowerCase();
  return node;
}

function applyFilters() {
  const wanted = {};
  for (const [key, id] of Object.entries(FILTERS)) wanted[key] = document.getElementById(id).value;
  const text = document.getElementById("f-text").value.trim().toLowerCase();
  let shown = 0;
  for (const node of document.querySelectorAll("article.item")) {
    const ok = Object.entries(wanted).every(([k, v]) => !v || node.dataset[k] === v)
      && (!text || node.dataset.text.includes(text));
    node.hidden = !ok;
    shown += ok;
  }
  document.getElementById("shown").textContent = `${shown} of ${DATA.items.length} shown`;
}

function selectedRows() {
  return [...document.querySelectorAll("input.pick:checked")].flatMap((box) => {
    const item = DATA.items[Number(box.dataset.item)];
    return rowLines(item, item.rows[Number(box.dataset.row)]);
  });
}

function updateSelected() {
  document.getElementById("n-selected").textContent = String(selectedRows().length);
}

function download() {
  const rows = selectedRows();
  if (!rows.length) { say("tick some rows first"); return; }
  if (!reviewerGiven()) return;
  const text = DATA.header.join(",") + "\n" + rows.join("\n") + "\n";
  const link = el("a", { href: URL.createObjectURL(new Blob([text], { type: "text/csv" })),
                         download: "decisions_selected.csv" });
  document.body.append(link);
  link.click();
  link.remove();
  say(`downloaded ${rows.length} row(s)`);
}

// Every item must carry exactly the fields of pipeline/review/items.json (DATA.fields): a page built by other code
// says so instead of rendering half an item.
function checkFields() {
  const want = [...DATA.fields].sort().join(",");
  const bad = DATA.items.filter((item) => Object.keys(item).sort().join(",") !== want);
  if (bad.length) throw new Error(`${bad.length} item(s) without the fields of items.json (${want})`);
}

function init() {
  checkFields();
  for (const [key, id] of Object.entries(FILTERS)) {
    const select = document.getElementById(id);
    for (const value of DATA.options[key]) select.append(el("option", { value: value }, value));
    select.addEventListener("change", applyFilters);
  }
  document.getElementById("f-text").addEventListener("input", applyFilters);
  const main = document.getElementById("items");
  for (const item of DATA.items) main.append(article(item));
  main.addEventListener("input", (ev) => { if (ev.target.classList.contains("reason")) refreshRows(); });
  document.getElementById("reviewer").addEventListener("input", refreshRows);
  document.getElementById("download").addEventListener("click", download);
  refreshRows();
  applyFilters();
  document.body.dataset.ready = "1";
}

init();
