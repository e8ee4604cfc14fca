// Live session: what is being recorded right now — the stream's state and the sensors, the counts of the
// stream (samples, bad lines with examples, lost samples), the live 3-D view (the arm as it moves, the last
// throw drawn on it), the throws as each one is analysed, a serial receiver on the server for staff, and
// "End session". Updates come as server-sent events (GET /api/v1/live/{id}/events): no reload.
import { api, ApiError } from "../api.js";
import { ENDPOINTS } from "../endpoints.js";
import { CHAIN_LEGEND, THROW_COLUMNS, THROW_HEAD, esc, liveBadge, num, statusPill, throwRow } from "../format.js";

const SERIAL_ROLES = ["admin", "coach", "staff"];
const STATE = {
  waiting: ["Waiting for the sensors", "Start the stream: pick the receiver's port below (if it is plugged into this server), or run “throwlab stream” on the laptop the receiver is plugged into."],
  streaming: ["Streaming", "Samples are arriving. Each throw appears below a few seconds after the arm is still again."],
  idle: ["Stream stopped", "Nothing is sending any more. Start the stream again to carry on with this session, or end it."],
  ended: ["Session ended", "The whole recording is being analysed once more; its throws then replace the live ones."],
};
const DEVICE = { connected: ["ok", "sensors connected"], disconnected: ["bad", "sensors disconnected"], reconnecting: ["warn", "reconnecting to the sensors…"] };
const REASONS = {
  field_count: "wrong number of values", unknown_sensor: "unknown sensor name", bad_seq: "bad sample counter",
  not_a_number: "not a number", not_finite: "NaN or infinite value", time_backwards: "time went backwards",
  too_long: "line too long", truncated_by_disconnect: "cut off when the device disconnected",
};

let current = null; // the open live page: { close() } — its event stream and timers

function leave() {
  if (current) { current.close(); current = null; }
}

function friendly(e) {
  if (e instanceof ApiError) {
    if (e.status === 401) return "Your login has expired: log in again.";
    if (e.status === 404) return "This live session was not found — or it is not yours to see.";
    return e.message;
  }
  return "Cannot reach the server. Check the network connection.";
}

const clock = (s) => (s === null || s === undefined ? "—" : `${Math.floor(s / 60)}:${String(Math.floor(s % 60)).padStart(2, "0")}`);

function statsHtml(ls) {
  const st = ls.stats || {};
  const samples = st.samples || {};
  const bad = Object.entries(st.malformed || {}).filter(([, n]) => n > 0);
  const nBad = bad.reduce((a, [, n]) => a + n, 0);
  const examples = (st.examples || []).slice(0, 10);
  return `
    <div class="kpis">
      <div class="kpi"><div class="v" id="n-throws">${num(ls.throws)}</div><div class="l">throws</div></div>
      <div class="kpi"><div class="v" id="n-samples">${num(samples.upper_arm)} / ${num(samples.forearm)}</div><div class="l">samples upper arm / forearm</div></div>
      <div class="kpi"><div class="v">${clock(st.t_last_s)}</div><div class="l">of data (min:s)</div></div>
      <div class="kpi ${nBad ? "warn" : ""}"><div class="v" id="n-malformed">${num(nBad)}</div><div class="l">bad lines (skipped)</div></div>
      <div class="kpi ${st.lost_samples ? "warn" : ""}"><div class="v" id="n-lost">${num(st.lost_samples)}</div><div class="l">lost samples</div></div>
    </div>
    ${nBad ? `<details class="small" id="bad-lines"><summary>${bad.map(([r, n]) => `${n} ${esc(REASONS[r] || r)}`).join(" · ")}</summary>
      <ul>${examples.map((x) => `<li>line ${num(x.line_no)}: ${esc(REASONS[x.reason] || x.reason)} — <code>${esc(x.excerpt)}</code></li>`).join("")}</ul></details>` : ""}
    ${st.clock_restarts ? `<p class="small muted">The sensors restarted ${st.clock_restarts} time(s); the stream carried on.</p>` : ""}`;
}

function stateHtml(ls) {
  const [title, hint] = STATE[ls.state] || [ls.state, ""];
  const dev = ls.device && DEVICE[ls.device];
  const source = !ls.source ? "none" : ls.source === "websocket" ? "network stream" : ls.source.startsWith("serial:") ? `serial port ${ls.source.slice(7)}` : ls.source;
  return `<h2 style="margin-top:0" id="state-title">${esc(title)}</h2>
    <p class="small muted">${esc(hint)}</p>
    <p>Source: <strong>${esc(source)}</strong> ${dev ? `<span class="pill ${dev[0]}">${esc(dev[1])}</span>` : ""}</p>
    ${ls.analysis ? `<p class="small">Analysis: ${esc(ls.analysis)}</p>` : ""}
    ${ls.state === "streaming" && ls.analysis && ls.analysis.startsWith("waiting for the alignment trial") ? `<p class="small muted" id="alignment-hint">Start with the alignment trial: 3 s still in the neutral posture (arm hanging, elbow straight, palm forward, facing the target), 5 straight-arm raises forward, then still again. The arm appears in the 3-D view and throws are analysed after it${ls.analysis.includes("setup") ? " — or, without a trial, from the first throw on with the sensor setup's alignment" : ""}.</p>` : ""}
    ${ls.last_error ? `<div class="error">${esc(ls.last_error)}</div>` : ""}`;
}

export async function render(main, [id], ctx) {
  leave();
  const me = ctx.state.user;
  const staff = SERIAL_ROLES.includes(me.role);
  const [ls, throwList] = await Promise.all([ENDPOINTS.live(api, id), ENDPOINTS.sessionThrows(api, id)]);
  const session = ls.session;
  const throws = new Map(throwList.map((t) => [t.id, t]));
  let state = ls;
  let closed = false;
  const timers = new Set();
  const later = (fn, ms) => { const t = setTimeout(() => { timers.delete(t); fn(); }, ms); timers.add(t); };

  main.innerHTML = `
    <h1>Live <span id="badge"></span> <span class="muted small"><a href="#/athletes/${session.athlete_id}">${esc(session.athlete_name || "athlete")}</a> ·
      <a href="#/sessions/${session.id}">session page</a></span></h1>
    <div id="conn"></div>
    <div id="msg"></div>
    <div class="grid2">
      <div class="card" id="state"></div>
      <div class="card" id="stats"></div>
    </div>
    <div class="card" id="view3d"></div>
    ${staff ? `<div class="card" id="serial">
      <h2 style="margin-top:0">Receiver plugged into the server</h2>
      <div class="row"><div><label for="port">Serial port</label><select id="port"></select></div>
        <div><label for="baud">Baud rate</label><input id="baud" type="number" min="1200" step="1" value="921600"></div>
        <div><label>&nbsp;</label><button class="secondary" id="refresh" type="button">Refresh ports</button></div></div>
      <p><button id="serial-start" type="button">Start receiving</button> <button class="secondary" id="serial-stop" type="button">Stop receiving</button></p>
      <div id="serr"></div></div>` : ""}
    <h2>Throws</h2>
    <div class="card"><table id="throws"><thead>${THROW_HEAD}</thead><tbody></tbody></table>${CHAIN_LEGEND}</div>
    <div class="card" id="endbox"></div>`;
  const $ = (sel) => main.querySelector(sel);

  // ------------------------------------------------------------------------------------------ drawing
  const drawThrows = () => {
    const rows = [...throws.values()].sort((a, b) => a.index - b.index);
    $("#throws tbody").innerHTML = rows.map(throwRow).join("")
      || `<tr><td colspan="${THROW_COLUMNS}" class="muted">${state.state === "ended" ? "No throws were found while streaming." : "No throws yet — they appear here as they are analysed."}</td></tr>`;
    $("#throws tbody").querySelectorAll("tr.link").forEach((tr) => tr.addEventListener("click", () => ctx.go(`#/throws/${tr.dataset.id}`)));
  };
  const drawState = () => {
    const ended = state.state === "ended";
    $("#badge").innerHTML = ended ? statusPill(state.session ? state.session.status : "queued") : liveBadge(state.state === "streaming" ? "live" : `live · ${state.state}`);
    $("#state").innerHTML = stateHtml(state);
    $("#stats").innerHTML = statsHtml(state);
    if (staff) {
      const serialOn = !!(state.source && state.source.startsWith("serial:"));
      $("#serial-start").disabled = ended || !!state.source || !$("#port").value;
      $("#serial-stop").disabled = ended || !serialOn;
    }
    drawEnd();
  };
  // the end box is redrawn only when what it shows changes: a status update (twice a second) must not
  // wipe the confirmation a coach is about to click
  let endShown = null;
  let endConfirming = false;
  const drawEnd = (confirming = endConfirming) => {
    const box = $("#endbox");
    endConfirming = confirming;
    const shown = state.state === "ended" ? "ended" : confirming ? "ask" : "idle";
    if (shown === endShown) return;
    endShown = shown;
    if (state.state === "ended") {
      box.innerHTML = `<p>This session has ended. <a href="#/sessions/${session.id}">Follow its analysis on the session page</a>.</p>`;
      return;
    }
    box.innerHTML = confirming
      ? `<p>End the session now? Streaming stops and the whole recording is analysed once more.</p>
         <p><button class="danger" id="end-yes" type="button">Yes, end the session</button> <button class="secondary" id="end-no" type="button">Keep recording</button></p>`
      : `<p><button class="danger" id="end" type="button">End session</button> <span class="small muted">when the athlete is done</span></p>`;
    if (confirming) {
      box.querySelector("#end-no").addEventListener("click", () => drawEnd(false));
      box.querySelector("#end-yes").addEventListener("click", async (ev) => {
        ev.target.disabled = true;
        try {
          await ENDPOINTS.liveEnd(api, id);
          ended(null);
          ctx.go(`#/sessions/${session.id}`);
        } catch (e) {
          $("#msg").innerHTML = `<div class="error">Could not end the session: ${esc(friendly(e))}</div>`;
          drawEnd(false);
        }
      });
    } else box.querySelector("#end").addEventListener("click", () => drawEnd(true));
  };

  // ------------------------------------------------------------------------------------------ the 3-D view
  const showView = async () => {
    const box = $("#view3d");
    if (state.state === "ended") {
      box.innerHTML = `<p class="muted">The live 3-D view closed with the session. Each throw has its own 3-D replay on its page.</p>`;
      return;
    }
    try {
      const url = await ENDPOINTS.liveViewUrl(api, id);
      if (closed) return;
      box.innerHTML = `<iframe class="viewer" id="viewer" title="Live 3-D view of the arm" src="${esc(url)}"></iframe>
        <p class="small muted">The arm as it moves now; the last throw stays drawn on it until the next one: its paths (blue: cocking,
          red: acceleration, green: follow-through), the kinematic-chain bars above (extension, internal rotation, pronation) and
          the pose at peak elbow varus torque and peak shoulder force in grey, with force (orange) and torque (purple) arrows.</p>`;
    } catch (e) {
      box.innerHTML = `<p class="muted">The live 3-D view is not available: ${esc(friendly(e))}</p>`;
    }
  };

  // ------------------------------------------------------------------------------------------ updates
  let refreshing = false;
  const refreshThrows = () => {
    if (refreshing) return;
    refreshing = true;
    later(async () => {
      try {
        for (const t of await ENDPOINTS.sessionThrows(api, id)) throws.set(t.id, t);
        if (!closed) drawThrows();
      } catch { /* the rows from the events stay */ }
      refreshing = false;
    }, 250);
  };
  const refreshState = async () => {
    try { state = await ENDPOINTS.live(api, id); if (!closed) drawState(); } catch { /* next event */ }
  };
  const ended = (jobId) => {
    if (state.state === "ended") return;
    state = { ...state, state: "ended", source: null };
    if (es) es.close();
    $("#conn").innerHTML = "";
    drawState();
    drawThrows();
    showView();
    refreshState();
  };

  const es = new EventSource(ENDPOINTS.liveEventsUrl(id));
  let lost = false;
  es.addEventListener("status", (ev) => { state = JSON.parse(ev.data); drawState(); if (state.state === "ended") ended(null); });
  es.addEventListener("throw", (ev) => {
    const t = JSON.parse(ev.data);
    if (!throws.has(t.id)) throws.set(t.id, { ...t, timing: null });
    state = { ...state, throws: Math.max(state.throws || 0, throws.size) };
    drawThrows();
    $("#n-throws").textContent = num(state.throws);
    refreshThrows(); // the chain strip and flags come with the session's throw list
  });
  es.addEventListener("ended", (ev) => ended(JSON.parse(ev.data || "{}").job_id));
  es.addEventListener("open", () => {
    if (lost) { // back after a break: catch up on what was missed; the 3-D view reconnects
      lost = false;
      $("#conn").innerHTML = "";
      refreshState();
      refreshThrows();
      const frame = $("#viewer");
      if (frame) frame.src = frame.src;
    }
  });
  es.addEventListener("error", async () => {
    if (closed || state.state === "ended") return;
    if (es.readyState === EventSource.CLOSED) { // refused: find out why
      try { await ENDPOINTS.live(api, id); $("#conn").innerHTML = `<div class="error">Live updates stopped. Reload the page to resume them.</div>`; } catch (e) {
        if (e instanceof ApiError && e.status === 401) { ctx.go("#/login"); return; }
        $("#conn").innerHTML = `<div class="error">${esc(friendly(e))}</div>`;
      }
      return;
    }
    lost = true;
    $("#conn").innerHTML = `<div class="notice">Lost the connection to the server — reconnecting… Throws recorded meanwhile are not lost.</div>`;
  });

  // ------------------------------------------------------------------------------------------ serial port
  if (staff) {
    const loadPorts = async () => {
      const sel = $("#port");
      try {
        const ports = await ENDPOINTS.livePorts(api);
        sel.innerHTML = ports.map((p) => `<option value="${esc(p.device)}">${esc(p.device)}${p.description && p.description !== "n/a" ? ` — ${esc(p.description)}` : ""}</option>`).join("");
        $("#serr").innerHTML = ports.length ? "" : `<p class="small muted">No serial port found on the server. Plug the receiver into the server, then press “Refresh ports”.</p>`;
      } catch (e) {
        sel.innerHTML = "";
        $("#serr").innerHTML = `<div class="error">Could not list the server's serial ports: ${esc(friendly(e))}</div>`;
      }
      drawState();
    };
    $("#refresh").addEventListener("click", loadPorts);
    $("#port").addEventListener("change", drawState);
    $("#serial-start").addEventListener("click", async () => {
      $("#serr").innerHTML = "";
      const baud = Number($("#baud").value);
      if (!Number.isFinite(baud) || baud < 1200) { $("#serr").innerHTML = `<div class="error">Enter the receiver's baud rate (for example 921600).</div>`; return; }
      $("#serial-start").disabled = true;
      try { state = await ENDPOINTS.liveSerialStart(api, id, $("#port").value, baud); } catch (e) {
        $("#serr").innerHTML = `<div class="error">Could not start receiving: ${esc(e instanceof ApiError && e.status === 409 ? "another source is already sending to this session. Stop it first." : friendly(e))}</div>`;
      }
      drawState();
    });
    $("#serial-stop").addEventListener("click", async () => {
      $("#serr").innerHTML = "";
      try { state = await ENDPOINTS.liveSerialStop(api, id); } catch (e) { $("#serr").innerHTML = `<div class="error">Could not stop receiving: ${esc(friendly(e))}</div>`; }
      drawState();
    });
    loadPorts();
  }

  // ------------------------------------------------------------------------------------------ leaving
  const here = window.location.hash;
  const onHash = () => { if (window.location.hash !== here) leave(); };
  window.addEventListener("hashchange", onHash);
  current = {
    close() {
      closed = true;
      es.close();
      for (const t of timers) clearTimeout(t);
      window.removeEventListener("hashchange", onHash);
    },
  };

  drawState();
  drawThrows();
  if (state.state === "ended") es.close();
  await showView();
}
