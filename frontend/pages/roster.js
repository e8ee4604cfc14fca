// Roster (coach, staff): each athlete with last session, throws in the last 7 days, latest and highest peak
// elbow varus torque, open flags.
import { api } from "../api.js";
import { date, esc, liveBadge, num } from "../format.js";
import { ENDPOINTS } from "../endpoints.js";

export async function render(main, _params, ctx) {
  const [rows, live] = await Promise.all([ENDPOINTS.roster(api), ENDPOINTS.liveList(api).catch(() => [])]);
  main.innerHTML = `
    <h1>Roster</h1>
    ${live.length ? `<div class="card" id="live-now"><h2 style="margin-top:0">Recording now</h2>
      ${live.map((l) => `<p>${liveBadge()} <a href="#/live/${l.session.id}">${esc(l.session.athlete_name)}</a>
        <span class="muted small">${esc(l.state)} · ${num(l.throws)} throw${l.throws === 1 ? "" : "s"}</span></p>`).join("")}</div>` : ""}
    <div class="card">
      <table id="t">
        <thead><tr><th>Athlete</th><th>Team</th><th>Last session</th><th class="num">Throws (7 days)</th>
          <th class="num">Latest peak varus N·m</th><th class="num">Highest peak varus N·m</th><th class="num">Open flags</th></tr></thead>
        <tbody>${rows.map((a) => `
          <tr class="link" data-id="${a.id}">
            <td><a href="#/athletes/${a.id}">${esc(a.name)}</a> <span class="muted small">${esc(a.handedness === "left" ? "LHP" : "RHP")}</span></td>
            <td>${esc(a.team_name || "")}</td>
            <td>${date(a.last_session_date)}</td>
            <td class="num">${num(a.throws_last_7_days)}</td>
            <td class="num">${num(a.latest_peak_varus_nm, 1)}</td>
            <td class="num">${num(a.highest_peak_varus_nm, 1)}</td>
            <td class="num">${a.open_flags ? `<span class="pill flag">${a.open_flags}</span>` : "0"}</td>
          </tr>`).join("") || `<tr><td colspan="7" class="muted">No athletes yet.</td></tr>`}
        </tbody>
      </table>
    </div>`;
  main.querySelectorAll("tr.link").forEach((tr) => tr.addEventListener("click", () => ctx.go(`#/athletes/${tr.dataset.id}`)));
}
