// Small formatting helpers shared by the pages.
export const esc = (s) => String(s ?? "").replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
export const num = (v, d = 0) => (v === null || v === undefined || Number.isNaN(v) ? "—" : Number(v).toFixed(d));
export const date = (s) => (s ? new Date(s.length <= 10 ? s + "T12:00:00" : s).toLocaleDateString(undefined, { year: "numeric", month: "short", day: "numeric" }) : "—");
export const dateTime = (s) => (s ? new Date(s).toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short" }) : "—");
export const verdictPill = (v) => `<span class="pill ${esc(v || "warn")}">${esc(v || "?")}</span>`;
export function h(html) { const t = document.createElement("template"); t.innerHTML = html.trim(); return t.content; }

// A throw's kinematic-chain timing as a small SVG strip (seed Fig. 39's bars): one bar per rotation,
// from its start to its end, on a common time axis from the first start to the last end.
export function timingStrip(timing, width = 180, height = 30) {
  const rows = [["elbow_extension", "var(--ext)", "EXT"], ["upper_arm_internal_rotation", "var(--ir)", "IR"], ["forearm_pronation", "var(--pro)", "PRO"]];
  const lobes = rows.map(([k]) => timing && timing[k]).filter(Boolean);
  if (!lobes.length) return "";
  const t0 = Math.min(...lobes.map((l) => l.start_s)), t1 = Math.max(...lobes.map((l) => l.end_s));
  const x = (t) => ((t - t0) / Math.max(t1 - t0, 1e-6)) * (width - 2) + 1;
  const bh = height / 3 - 2;
  const bars = rows.map(([k, color, label], i) => {
    const l = timing[k];
    if (!l) return "";
    return `<rect x="${x(l.start_s)}" y="${i * (bh + 2)}" width="${Math.max(x(l.end_s) - x(l.start_s), 1)}" height="${bh}" fill="${color}"><title>${label}: ${num((l.end_s - l.start_s) * 1000)} ms, peak ${num(l.peak_dps)} °/s</title></rect>`;
  }).join("");
  return `<svg class="strip" width="${width}" height="${height}" role="img" aria-label="kinematic-chain timing">${bars}</svg>`;
}

export const statusPill = (s) => {
  if (s === "live") return liveBadge();
  const cls = { analysed: "ok", failed: "bad", queued: "warn", analysing: "warn" }[s] || "warn";
  return `<span class="pill ${cls}">${esc(s)}</span>`;
};

// The badge of a session that is being recorded right now.
export const liveBadge = (text = "live") => `<span class="pill live" title="recording now"><i></i>${esc(text)}</span>`;

// What "upper-arm internal rotation velocity" measures (seed §4.2.1; docs/output_contract.md): shown as help
// wherever the dashboard shows it.
export const IR_HELP = "Upper-arm internal rotation velocity is the humerus' spin about its own long axis in space, "
  + "as the upper-arm gyroscope measures it: the trunk's rotation is included, not subtracted. It is not the "
  + "rotation in the shoulder joint alone; a third sensor on the trunk would be needed to separate the two "
  + "(seed §4.2.1).";

// A session's throw table (the session page and the live page show the same columns).
export const THROW_HEAD = `<tr><th>#</th><th>Time s</th><th class="num">Varus N·m</th><th class="num">Shoulder IR N·m</th>
  <th class="num" title="${esc(IR_HELP)}">IR °/s</th><th class="num">Ext °/s</th><th class="num">Pron °/s</th><th>Chain</th><th>Quality</th><th></th></tr>`;
export const THROW_COLUMNS = 10;
export const throwRow = (t) => `<tr class="link" data-id="${t.id}">
  <td><a href="#/throws/${t.id}">${t.index + 1}</a></td><td>${num(t.start_s, 1)}</td>
  <td class="num">${num(t.peak_elbow_varus_torque_nm, 1)}</td><td class="num">${num(t.peak_shoulder_ir_torque_nm, 1)}</td>
  <td class="num">${num(t.peak_ir_velocity_dps)}</td><td class="num">${num(t.peak_elbow_extension_dps)}</td><td class="num">${num(t.peak_pronation_dps)}</td>
  <td>${timingStrip(t.timing)}</td><td>${verdictPill(t.quality)}</td><td>${t.flagged ? '<span class="pill flag">flagged</span>' : ""}</td></tr>`;
export const CHAIN_LEGEND = `<p class="legend small muted"><span><i style="background:var(--ext)"></i>elbow extension</span><span><i style="background:var(--ir)"></i>internal rotation</span><span><i style="background:var(--pro)"></i>pronation</span></p>`;

// Now (or `d`) as ISO 8601 in this browser's time zone, with its offset: "2026-12-13T17:05:00-08:00". Its
// first ten characters are the local calendar day (the day a sensor setup belongs to).
export function localIso(d = new Date()) {
  const off = -d.getTimezoneOffset();
  const pad = (n) => String(Math.floor(Math.abs(n))).padStart(2, "0");
  const local = new Date(d.getTime() + off * 60000).toISOString().slice(0, 19);
  return `${local}${off >= 0 ? "+" : "-"}${pad(off / 60)}:${pad(off % 60)}`;
}
