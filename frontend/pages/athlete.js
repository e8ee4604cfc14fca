// Athlete: the history of sessions and trend charts of per-throw peak elbow varus torque, peak internal-
// rotation velocity and elbow extension velocity over time, each with the athlete's rolling baseline and the
// flagged throws marked. Clicking a point opens the throw.
import { api } from "../api.js";
import { COLORS, plot, rollingBaseline } from "../charts.js";
import { ENDPOINTS } from "../endpoints.js";
import { IR_HELP, date, esc, localIso, num, statusPill } from "../format.js";

// Who may start a live session for an athlete: the same people who may upload for them (staff only watch).
const canGoLive = (user) => user.role !== "staff";
// Who may change an athlete's body parameters: a coach of the team or an admin (the API checks the team).
const canEditBody = (user) => ["coach", "admin"].includes(user.role);

const TABLES = { de_leva_1996: "de Leva 1996", dempster_winter: "Dempster (Winter, Table 4.1)", seed_table8: "the seed's Table 8" };
const SEGMENT_ROWS = [["length_m", "length", "m", 3], ["mass_kg", "mass", "kg", 3], ["com_from_proximal_m", "centre of mass from the proximal joint", "m", 3]];

// The body parameters the loads are computed with: the table, height, sex, and each value measured or estimated.
function bodyCard(a, editable) {
  const b = a.body || {};
  const est = new Set(b.estimated || []);
  const src = (path) => (est.has(path) ? `<span class="pill warn">estimated</span>` : `<span class="pill ok">measured</span>`);
  const seg = (name, label) => SEGMENT_ROWS.map(([k, what, unit, d]) => `<tr><td>${label} ${what}</td>
    <td class="num">${num(b[name] && b[name][k], d)} ${unit}</td><td>${src(`${name}.${k}`)}</td></tr>`).join("");
  return `<div class="card" id="body-card"><h2 style="margin-top:0">Body parameters</h2>
    <p class="small muted">Values not measured are estimated from ${esc(TABLES[b.body_table] || b.body_table || "the default table")}
      (sex ${esc(b.sex || "unspecified")}${b.sex === "unspecified" || !b.sex ? ": the mean of its male and female values" : ""}); the loads are only as good as these.</p>
    <table><tbody>
      <tr><td>height</td><td class="num" id="body-height">${num(b.height_m, 2)} m</td><td>${src("height_m")}</td></tr>
      <tr><td>body mass</td><td class="num">${num(b.body_mass_kg, 1)} kg</td><td><span class="pill ok">given</span></td></tr>
      ${seg("upper_arm", "upper arm")}${seg("forearm", "forearm + hand")}
    </tbody></table>
    ${editable ? `<form id="body-form" novalidate><p>
      <label>Height <input id="body-height-in" type="number" min="1" max="2.5" step="0.01" style="width:6em" value="${est.has("height_m") ? "" : esc(b.height_m)}" placeholder="not measured"> m</label>
      <label>Sex <select id="body-sex">${["unspecified", "male", "female"].map((s) => `<option value="${s}"${(b.sex || "unspecified") === s ? " selected" : ""}>${s}</option>`).join("")}</select></label>
      <label>Body table <select id="body-table">${Object.entries(TABLES).map(([k, v]) => `<option value="${k}"${b.body_table === k ? " selected" : ""}>${esc(v)}</option>`).join("")}</select></label>
      <button id="body-save" type="submit">Save</button></p><div id="body-err"></div></form>` : ""}
  </div>`;
}

function bodyForm(main, athlete, ctx) {
  const form = main.querySelector("#body-form");
  if (!form) return;
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const h = main.querySelector("#body-height-in").value.trim();
    const sex = main.querySelector("#body-sex").value;
    try {
      await ENDPOINTS.updateAthlete(api, athlete.id, { height_m: h ? Number(h) : null, sex: sex === "unspecified" ? null : sex,
                                                       body_table: main.querySelector("#body-table").value });
      await render(main, [String(athlete.id)], ctx);  // the same page again, with the new estimates
    } catch (e) {
      main.querySelector("#body-err").innerHTML = `<div class="error">The body parameters were not saved: ${esc(e.message)}</div>`;
    }
  });
}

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

// "Go live": choose the sensor setup of the day (its sensors' calibrations, and its alignment when the stream
// has no alignment trial of its own) and the ball, then start. Today's newest setup is preselected.
async function goLiveForm(box, athleteId, button, ctx) {
  button.disabled = true;
  const today = localIso().slice(0, 10);  // the session's day in this browser's zone: a setup's day
  let setups = [], loadError = "";
  try {
    setups = await ENDPOINTS.setupsOf(api, athleteId, today);
  } catch (e) {
    loadError = e.message;
  }
  setups.sort((a, b) => (a.created_at < b.created_at ? 1 : -1));
  const ids = [...new Set(setups.flatMap((s) => [s.upper_arm_sensor_id, s.forearm_sensor_id]).filter((x) => x != null))];
  const sensors = await Promise.all(ids.map((sid) => ENDPOINTS.sensor(api, sid).catch(() => null)));
  const serial = Object.fromEntries(sensors.filter(Boolean).map((s) => [s.id, s.serial]));
  const sensorName = (sid) => (sid == null ? "—" : esc(serial[sid] || `sensor ${sid}`));
  const option = (s) => `<option value="${s.id}">Setup ${s.id}: upper arm ${sensorName(s.upper_arm_sensor_id)}, forearm ${sensorName(s.forearm_sensor_id)}${s.alignment ? " · alignment known" : ""}</option>`;
  box.innerHTML = `<form id="golive-form" class="card" novalidate>
      <h2 style="margin-top:0">Start a live session</h2>
      <p><label>Sensor setup of today <select id="golive-setup">
        ${setups.map(option).join("")}
        <option value="">none: the session starts with its own alignment trial</option></select></label></p>
      ${loadError ? `<div class="error" id="golive-setups-err">Today's sensor setups could not be loaded (${esc(loadError)}); you can still start without one.</div>` : ""}
      <p class="small muted">A setup's sensor calibrations are applied to the stream; its alignment is used only if the
        session has no alignment trial of its own.</p>
      <p><label>Ball mass <input id="golive-ball" type="number" min="0" max="1" step="0.001" placeholder="0.145" style="width:7em"> kg</label>
        <span class="small muted">held until release (the peak of upper-arm internal rotation): empty for a baseball, 0.145;
          a softball 0.19; 0 for no ball</span></p>
      <p><button id="golive-start" type="submit">Start</button> <button id="golive-cancel" type="button" class="secondary">Cancel</button></p>
      <div id="golive-err"></div></form>`;
  const form = box.querySelector("#golive-form");
  box.querySelector("#golive-cancel").addEventListener("click", () => { box.innerHTML = ""; button.disabled = false; });
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const start = box.querySelector("#golive-start");
    const ballInput = box.querySelector("#golive-ball");
    const ball = ballInput.value.trim();
    if (ballInput.validity.badInput || (ball && !(Number(ball) >= 0 && Number(ball) <= 1))) {
      box.querySelector("#golive-err").innerHTML = `<div class="error">The ball mass is in kilograms, from 0 to 1 (a baseball: 0.145).</div>`;
      return;
    }
    start.disabled = true;
    try {
      const live = await ENDPOINTS.liveCreate(api, athleteId, { setupId: box.querySelector("#golive-setup").value || null,
                                                                ballMassKg: ball || null, recordedAt: localIso() });
      ctx.go(`#/live/${live.session.id}`);
    } catch (e) {
      box.querySelector("#golive-err").innerHTML = `<div class="error">Could not start a live session: ${esc(e.message)}</div>`;
      start.disabled = false;
    }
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
    <div id="golive-box"></div>
    ${bodyCard(athlete, canEditBody(ctx.state.user))}
    <div class="kpis">
      <div class="kpi"><div class="v">${throws.length}</div><div class="l">throws analysed</div></div>
      <div class="kpi"><div class="v">${num(last && last.peak_elbow_varus_torque_nm, 1)}</div><div class="l">latest peak varus N·m</div></div>
      <div class="kpi"><div class="v">${num(throws.length ? Math.max(...throws.map((t) => t.peak_elbow_varus_torque_nm || 0)) : null, 1)}</div><div class="l">highest peak varus N·m</div></div>
      <div class="kpi"><div class="v">${throws.filter((t) => t.flagged).length}</div><div class="l">flagged throws</div></div>
    </div>
    ${throws.length ? `<div class="card"><div id="c-varus" class="chart"></div></div>
    <div class="grid2">
      <div class="card"><div id="c-ir" class="chart"></div><p class="small muted" id="ir-help">${esc(IR_HELP)}</p></div>
      <div class="card"><div id="c-ext" class="chart"></div></div>
    </div>` : `<div class="card muted" id="no-throws">No throws analysed yet: upload a session or go live, and the trends of peak elbow varus torque, internal-rotation and elbow-extension velocity appear here.</div>`}
    <h2>Sessions</h2>
    <div class="card"><table>
      <thead><tr><th>Date</th><th>Source</th><th class="num">Throws</th><th>Status</th><th class="num">Peak varus N·m</th></tr></thead>
      <tbody>${sessions.map((s) => `<tr class="link" data-href="${s.status === "live" ? `#/live/${s.id}` : `#/sessions/${s.id}`}"><td><a href="${s.status === "live" ? `#/live/${s.id}` : `#/sessions/${s.id}`}">${date(s.recorded_at)}</a></td>
        <td>${esc(s.source || "upload")}</td><td class="num">${num(s.n_throws)}</td><td>${statusPill(s.status)}</td>
        <td class="num">${num(maxVarus[s.id], 1)}</td></tr>`).join("") || `<tr><td colspan="5" class="muted">No sessions yet.</td></tr>`}
      </tbody></table></div>`;
  main.querySelectorAll("tr.link").forEach((tr) => tr.addEventListener("click", () => ctx.go(tr.dataset.href)));
  const go = main.querySelector("#golive");
  if (go) go.addEventListener("click", () => goLiveForm(main.querySelector("#golive-box"), id, go, ctx));
  bodyForm(main, athlete, ctx);
  if (throws.length) {
    trend(main.querySelector("#c-varus"), throws, "peak_elbow_varus_torque_nm", "Peak elbow varus torque per throw", "N·m", COLORS.elbow, ctx);
    trend(main.querySelector("#c-ir"), throws, "peak_ir_velocity_dps", "Peak internal-rotation velocity", "°/s", COLORS.ir, ctx);
    trend(main.querySelector("#c-ext"), throws, "peak_elbow_extension_dps", "Peak elbow extension velocity", "°/s", COLORS.ext, ctx);
  }
}
