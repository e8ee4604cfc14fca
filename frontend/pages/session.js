// Session: the throws in order with their metrics, quality verdict and a timing-bar strip each; the analysis
// job's progress while it is still running.
import { api } from "../api.js";
import { ENDPOINTS } from "../endpoints.js";
import { date, esc, num, statusPill, timingStrip, verdictPill } from "../format.js";

async function waitForJob(main, session, ctx) {
  const box = main.querySelector("#job");
  for (;;) {
    const job = await ENDPOINTS.job(api, session.job_id);
    const pct = Math.round(100 * (job.progress || 0));
    box.innerHTML = `<div class="card" id="jobcard"><p>Analysing: ${esc(job.stage || job.status)} — ${pct}%</p><div class="progress"><div style="width:${pct}%"></div></div></div>`;
    if (job.status === "done") { render(main, [String(session.id)], ctx); return; }
    if (job.status === "failed") { box.innerHTML = `<div class="error">The analysis failed: ${esc(job.error || "unknown error")}</div>`; return; }
    await new Promise((r) => setTimeout(r, 700));
  }
}

const running = (s) => s.job_id && (s.status === "queued" || s.status === "analysing");

export async function render(main, [id], ctx) {
  const [session, throws] = await Promise.all([ENDPOINTS.session(api, id), ENDPOINTS.sessionThrows(api, id)]);
  throws.sort((a, b) => a.index - b.index);
  main.innerHTML = `
    <h1>Session ${date(session.recorded_at)} ${statusPill(session.status)} <span class="muted small"><a href="#/athletes/${session.athlete_id}">${esc(session.athlete_name || "athlete")}</a></span></h1>
    <div id="job"></div>
    ${[...(session.upload_warnings || []), ...((session.analysis && session.analysis.warnings) || [])].map((w) => `<div class="notice">${esc(w)}</div>`).join("")}
    <div class="card"><table>
      <thead><tr><th>#</th><th>Time s</th><th class="num">Varus N·m</th><th class="num">Shoulder IR N·m</th>
        <th class="num">IR °/s</th><th class="num">Ext °/s</th><th class="num">Pron °/s</th><th>Chain</th><th>Quality</th><th></th></tr></thead>
      <tbody>${throws.map((t) => `<tr class="link" data-id="${t.id}">
        <td><a href="#/throws/${t.id}">${t.index + 1}</a></td><td>${num(t.start_s, 1)}</td>
        <td class="num">${num(t.peak_elbow_varus_torque_nm, 1)}</td><td class="num">${num(t.peak_shoulder_ir_torque_nm, 1)}</td>
        <td class="num">${num(t.peak_ir_velocity_dps)}</td><td class="num">${num(t.peak_elbow_extension_dps)}</td><td class="num">${num(t.peak_pronation_dps)}</td>
        <td>${timingStrip(t.timing)}</td><td>${verdictPill(t.quality)}</td><td>${t.flagged ? '<span class="pill flag">flagged</span>' : ""}</td></tr>`).join("")
        || `<tr><td colspan="10" class="muted">${running(session) ? "Analysing…" : "No throws were found in this session."}</td></tr>`}
      </tbody></table>
      <p class="legend small muted"><span><i style="background:var(--ext)"></i>elbow extension</span><span><i style="background:var(--ir)"></i>internal rotation</span><span><i style="background:var(--pro)"></i>pronation</span></p>
    </div>`;
  main.querySelectorAll("tr.link").forEach((tr) => tr.addEventListener("click", () => ctx.go(`#/throws/${tr.dataset.id}`)));
  if (running(session)) waitForJob(main, session, ctx);
}
