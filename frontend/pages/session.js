// Session: the throws in order with their metrics, quality verdict and a timing-bar strip each; the analysis
// job's progress while it is still running.
import { api } from "../api.js";
import { ENDPOINTS } from "../endpoints.js";
import { CHAIN_LEGEND, THROW_COLUMNS, THROW_HEAD, date, esc, statusPill, throwRow } from "../format.js";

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
    ${session.status === "live" ? `<div class="notice">This session is being recorded now. <a href="#/live/${session.id}">Watch it live</a>.</div>` : ""}
    <div class="card"><table>
      <thead>${THROW_HEAD}</thead>
      <tbody>${throws.map(throwRow).join("")
        || `<tr><td colspan="${THROW_COLUMNS}" class="muted">${running(session) ? "Analysing…" : session.status === "live" ? "No throws yet." : "No throws were found in this session."}</td></tr>`}
      </tbody></table>
      ${CHAIN_LEGEND}
    </div>`;
  main.querySelectorAll("tr.link").forEach((tr) => tr.addEventListener("click", () => ctx.go(`#/throws/${tr.dataset.id}`)));
  if (running(session)) waitForJob(main, session, ctx);
}
