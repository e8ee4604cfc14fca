// Athlete: the history of sessions and trend charts of per-throw peak elbow varus torque, peak internal-
// rotation velocity and elbow extension velocity over time, each with the athlete's rolling baseline and the
// flagged throws marked. Clicking a point opens the throw.
import { api } from "../api.js";
import { COLORS, plot, rollingBaseline } from "../charts.js";
import { ENDPOINTS } from "../endpoints.js";
import { date, esc, num, statusPill } from "../format.js";

// Who may start a live session for an athlete: the same people who may upload for them (staff only watch).
const canGoLive = (user) => user.role !== "staff";

// A throw's time: its session's recording time plus the throw's own time in the session.
const when = (t) => new Date(new Date(t.recorded_at).getTime() + 1000 * (t.start_s || 0)).toISOString();

function trend(el, throws, key, title, unit, color, ctx) {
  const x = throws.map(when);
  const y = throws.map((t) => t[key]);
  const base = rollingBaseline(y);
  const flagged = throws.filter((t) => t.flagged);
  plot(el, [
    { x, y, mode: "markers", type: "scatter", name: "throw", marker: { color, size: 7 }, customdata: throws.map((t) => t.id),
      hovertemplate: `%{y:.1f} ${unit}<br>%{x}<extra></extra>` },
    { x, y: base, mode: "lines", name: "own baseline (median of last 20)", line: { color: COLORS.base, dash: "dash" }, hoverinfo: "skip" },
    { x: flagged.map(when), y: flagged.map((t) => t[key]), mode: "markers", name: "flagged",
      marker: { symbol: "x-open", size: 14, color: COLORS.shoulder, line: { width: 2 } }, customdata: flagged.map((t) => t.id),
      hovertemplate: `flagged: %{y:.1f} ${unit}<extra></extra>` },
  ], { title: { text: title, x: 0, font: { size: 14 } }, yaxis: { title: unit, rangemode: "tozero" } }).then(() => {
    el.on("plotly_click", (ev) => { const id = ev.points[0] && ev.points[0].customdata; if (id) ctx.go(`#/throws/${id}`); });
  });
}

export async function render(main, [id], ctx) {
  const [athlete, sessions, throws] = await Promise.all([ENDPOINTS.athlete(api, id), ENDPOINTS.athleteSessions(api, id), ENDPOINTS.athleteThrows(api, id)]);
  throws.sort((a, b) => (when(a) < when(b) ? -1 : 1));
  sessions.sort((a, b) => (a.recorded_at < b.recorded_at ? 1 : -1));
  const maxVarus = {};
  for (const t of throws) maxVarus[t.session_id] = Math.max(maxVarus[t.session_id] || 0, t.peak_elbow_varus_torque_nm || 0);
  const last = throws[throws.length - 1];
  main.innerHTML = `
    <h1>${esc(athlete.name)} <span class="muted small">${esc(athlete.handedness)}-handed · ${num(athlete.body_mass_kg, 0)} kg</span>
      ${canGoLive(ctx.state.user) ? `<button id="golive" type="button" title="Record a session now and watch the throws arrive">Go live</button>` : ""}</h1>
    <div id="golive-err"></div>
    <div class="kpis">
      <div class="kpi"><div class="v">${throws.length}</div><div class="l">throws analysed</div></div>
      <div class="kpi"><div class="v">${num(last && last.peak_elbow_varus_torque_nm, 1)}</div><div class="l">latest peak varus N·m</div></div>
      <div class="kpi"><div class="v">${num(Math.max(...throws.map((t) => t.peak_elbow_varus_torque_nm || 0)), 1)}</div><div class="l">highest peak varus N·m</div></div>
      <div class="kpi"><div class="v">${throws.filter((t) => t.flagged).length}</div><div class="l">flagged throws</div></div>
    </div>
    <div class="card"><div id="c-varus" class="chart"></div></div>
    <div class="grid2">
      <div class="card"><div id="c-ir" class="chart"></div></div>
      <div class="card"><div id="c-ext" class="chart"></div></div>
    </div>
    <h2>Sessions</h2>
    <div class="card"><table>
      <thead><tr><th>Date</th><th>Source</th><th class="num">Throws</th><th>Status</th><th class="num">Peak varus N·m</th></tr></thead>
      <tbody>${sessions.map((s) => `<tr class="link" data-href="${s.status === "live" ? `#/live/${s.id}` : `#/sessions/${s.id}`}"><td><a href="${s.status === "live" ? `#/live/${s.id}` : `#/sessions/${s.id}`}">${date(s.recorded_at)}</a></td>
        <td>${esc(s.source || "upload")}</td><td class="num">${num(s.n_throws)}</td><td>${statusPill(s.status)}</td>
        <td class="num">${num(maxVarus[s.id], 1)}</td></tr>`).join("") || `<tr><td colspan="5" class="muted">No sessions yet.</td></tr>`}
      </tbody></table></div>`;
  main.querySelectorAll("tr.link").forEach((tr) => tr.addEventListener("click", () => ctx.go(tr.dataset.href)));
  const go = main.querySelector("#golive");
  if (go) go.addEventListener("click", async () => {
    go.disabled = true;
    try {
      const live = await ENDPOINTS.liveCreate(api, id);
      ctx.go(`#/live/${live.session.id}`);
    } catch (e) {
      main.querySelector("#golive-err").innerHTML = `<div class="error">Could not start a live session: ${esc(e.message)}</div>`;
      go.disabled = false;
    }
  });
  if (throws.length) {
    trend(main.querySelector("#c-varus"), throws, "peak_elbow_varus_torque_nm", "Peak elbow varus torque per throw", "N·m", COLORS.elbow, ctx);
    trend(main.querySelector("#c-ir"), throws, "peak_ir_velocity_dps", "Peak internal-rotation velocity", "°/s", COLORS.ir, ctx);
    trend(main.querySelector("#c-ext"), throws, "peak_elbow_extension_dps", "Peak elbow extension velocity", "°/s", COLORS.ext, ctx);
  }
}
