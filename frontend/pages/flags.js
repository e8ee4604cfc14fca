// Flags (staff): the queue of flagged throws across their teams, newest first, with who and why, and each
// team's automatic rule (peak elbow varus torque above an absolute limit, or a percentage above the
// athlete's own baseline).
import { api } from "../api.js";
import { ENDPOINTS } from "../endpoints.js";
import { dateTime, esc, num } from "../format.js";

export async function render(main, _params, ctx) {
  const [flags, teams] = await Promise.all([ENDPOINTS.flags(api), ENDPOINTS.teams(api)]);
  main.innerHTML = `
    <h1>Flagged throws</h1>
    <div class="card"><table>
      <thead><tr><th>When</th><th>Athlete</th><th class="num">Peak varus N·m</th><th>Why</th><th>By</th></tr></thead>
      <tbody>${flags.map((f) => `<tr class="link" data-id="${f.throw_id}"><td>${dateTime(f.created_at)}</td><td>${esc(f.athlete_name || "")}</td>
        <td class="num">${num(f.peak_elbow_varus_torque_nm, 1)}</td><td>${esc(f.reason)}</td>
        <td>${f.source === "rule" ? '<span class="pill warn">rule</span>' : esc(f.created_by_name || "")}</td></tr>`).join("")
        || `<tr><td colspan="5" class="muted">Nothing flagged.</td></tr>`}</tbody></table></div>
    <h2>Automatic flag rule</h2>
    ${teams.map((t) => `<form class="card rule" data-team="${t.id}">
      <strong>${esc(t.name)}</strong>
      <label>Flag a throw when its peak elbow varus torque is above (N·m)</label><input name="abs" type="number" step="1" min="0" value="${t.varus_limit_nm ?? ""}">
      <label>… or more than this % above the athlete's own baseline</label><input name="pct" type="number" step="1" min="0" value="${t.varus_baseline_pct ?? ""}">
      <p><button type="submit">Save rule</button> <span class="small muted" data-msg></span></p></form>`).join("")}`;
  main.querySelectorAll("tr.link").forEach((tr) => tr.addEventListener("click", () => ctx.go(`#/throws/${tr.dataset.id}`)));
  main.querySelectorAll("form.rule").forEach((f) => f.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const msg = f.querySelector("[data-msg]");
    try {
      await ENDPOINTS.saveRule(api, f.dataset.team, f.abs.value === "" ? null : Number(f.abs.value), f.pct.value === "" ? null : Number(f.pct.value));
      msg.textContent = "Saved.";
    } catch (e) { msg.textContent = e.message; }
  }));
}
