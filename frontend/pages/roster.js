// Roster (coach, staff): each athlete with last session, throws in the last 7 days, latest and highest peak
// elbow varus torque, open flags.
import { api } from "../api.js";
import { date, esc, num } from "../format.js";
import { ENDPOINTS } from "../endpoints.js";

export async function render(main, _params, ctx) {
  const rows = await ENDPOINTS.roster(api);
  main.innerHTML = `
    <h1>Roster</h1>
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
