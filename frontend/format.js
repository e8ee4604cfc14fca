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
  const cls = { analysed: "ok", failed: "bad", queued: "warn", analysing: "warn" }[s] || "warn";
  return `<span class="pill ${cls}">${esc(s)}</span>`;
};
