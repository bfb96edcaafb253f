// A CSV in the wire layout (t,ax,ay,az,gx,gy,gz: s, m/s², rad/s) read into rows to replay.
"use strict";

const COLUMNS = ["t", "ax", "ay", "az", "gx", "gy", "gz"];

function parseCsv(text) {
  const lines = text.replace(/^\ufeff/, "").split(/\r?\n/).filter((l) => l.trim() !== "");
  if (lines.length < 2) throw new Error("the CSV needs a header and at least one row");
  const header = lines[0].split(",").map((h) => h.trim());
  const missing = COLUMNS.filter((c) => !header.includes(c));
  if (missing.length) throw new Error("header lacks " + missing.join(", ") +
                                      "; expected " + COLUMNS.join(","));
  const idx = COLUMNS.map((c) => header.indexOf(c));
  return lines.slice(1).map((line, i) => {
    const cells = line.split(",");
    if (cells.length !== header.length)
      throw new Error(`row ${i + 1} has ${cells.length} columns, the header ${header.length}`);
    const row = idx.map((j) => Number(cells[j]));
    if (row.some((v) => !Number.isFinite(v))) throw new Error(`row ${i + 1} is not numeric`);
    return row;
  });
}
