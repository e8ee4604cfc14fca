// Plotly charts (plotly.min.js is served from the plotly wheel). One place for the look of every chart.
const COLORS = { ext: "#f0a000", ir: "#c800a0", pro: "#00a0a0", elbow: "#1f6feb", shoulder: "#cf222e", base: "#8a94a3" };
const LAYOUT = { margin: { l: 55, r: 15, t: 30, b: 40 }, font: { family: "system-ui, sans-serif", size: 12 },
  legend: { orientation: "h", y: -0.2 }, hovermode: "closest", paper_bgcolor: "#fff", plot_bgcolor: "#fff" };
const CONFIG = { displaylogo: false, responsive: true, modeBarButtonsToRemove: ["lasso2d", "select2d"] };

export { COLORS };

export function plot(el, traces, layout = {}) {
  return window.Plotly.newPlot(el, traces, { ...LAYOUT, ...layout }, CONFIG);
}

/** Rolling median of the previous `n` values (the athlete's own baseline), null until 3 exist. */
export function rollingBaseline(values, n = 20) {
  return values.map((_, i) => {
    const prev = values.slice(Math.max(0, i - n), i).filter((v) => v !== null && v !== undefined).sort((a, b) => a - b);
    if (prev.length < 3) return null;
    const m = prev.length >> 1;
    return prev.length % 2 ? prev[m] : (prev[m - 1] + prev[m]) / 2;
  });
}
