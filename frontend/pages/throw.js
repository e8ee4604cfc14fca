// Throw: the 3-D replay (viser's client playing the recorded scene), the three rotation-rate curves with the
// kinematic-chain timing bars under them (seed Fig. 39), elbow and shoulder force and torque with the
// acceleration phase shaded (Fig. 43), the peaks, the quality warnings, and flag / unflag with a note.
import { api } from "../api.js";
import { COLORS, plot } from "../charts.js";
import { ENDPOINTS } from "../endpoints.js";
import { IR_HELP, dateTime, esc, num, verdictPill } from "../format.js";

const ROT = [["elbow_fx_es", "elbow_extension", "Elbow extension (+) / flexion", COLORS.ext, "EXT"],
  ["upper_arm_in_ex", "upper_arm_internal_rotation", "Upper-arm internal (+) / external rotation", COLORS.ir, "IR"],
  ["forearm_pn_sn", "forearm_pronation", "Forearm pronation (+) / supination", COLORS.pro, "PRO"]];

function rotationChart(el, r) {
  const t0 = r.time_s[0];
  const t = r.time_s.map((v) => v - t0);
  const traces = ROT.map(([k, , label, color]) => ({ x: t, y: r.rotations_dps[k], name: label, line: { color, width: 1.6 }, yaxis: "y" }));
  // timing bars under the curves, one row each (seed Fig. 39)
  const shapes = [];
  ROT.forEach(([, key, , color, short], i) => {
    const l = r.timing[key];
    if (!l) return;
    shapes.push({ type: "rect", xref: "x", yref: "y2", x0: l.start_s - t0, x1: l.end_s - t0, y0: 2 - i - 0.35, y1: 2 - i + 0.35, fillcolor: color, line: { width: 0 } });
    traces.push({ x: [l.peak_s - t0], y: [2 - i], yaxis: "y2", mode: "markers+text", text: [short], textposition: "middle right",
      marker: { color: "#000", size: 6, symbol: "diamond" }, showlegend: false, hovertemplate: `${short} peak ${num(l.peak_dps)} °/s at %{x:.3f} s<extra></extra>` });
  });
  const lobes = ROT.map(([, k]) => r.timing[k]).filter(Boolean);
  const focus = lobes.length ? [Math.min(...lobes.map((l) => l.start_s)) - t0 - 0.4, Math.max(...lobes.map((l) => l.end_s)) - t0 + 0.3] : undefined;
  plot(el, traces, {
    title: { text: "Rotation rates and kinematic-chain timing", x: 0, font: { size: 14 } },
    xaxis: { title: "s from window start", range: focus, anchor: "y2" },
    yaxis: { title: "°/s", domain: [0.3, 1] }, yaxis2: { domain: [0, 0.22], range: [-0.6, 2.6], showticklabels: false, zeroline: false, showgrid: false },
    shapes, height: 420,
  });
}

function loadChart(el, r) {
  const t0 = r.time_s[0];
  const t = r.time_s.map((v) => v - t0);
  const k = r.kinetics;
  const acc = r.quality.acceleration_phase_s;
  const shapes = acc ? [{ type: "rect", xref: "x", yref: "paper", x0: acc[0] - t0, x1: acc[1] - t0, y0: 0, y1: 1, fillcolor: "#999", opacity: 0.18, line: { width: 0 }, layer: "below" }] : [];
  const range = acc ? [acc[0] - t0 - 0.4, acc[1] - t0 + 0.3] : undefined;
  plot(el, [
    { x: t, y: k.elbow_force_n, name: "elbow force", line: { color: COLORS.elbow }, hovertemplate: "%{y:.0f} N<extra>elbow force</extra>" },
    { x: t, y: k.shoulder_force_n, name: "shoulder force", line: { color: COLORS.shoulder }, hovertemplate: "%{y:.0f} N<extra>shoulder force</extra>" },
    { x: t, y: k.elbow_varus_torque_nm, name: "elbow varus torque", line: { color: COLORS.elbow, dash: "dot" }, xaxis: "x2", yaxis: "y2", hovertemplate: "%{y:.1f} N·m<extra>elbow varus</extra>" },
    { x: t, y: k.shoulder_internal_rotation_torque_nm, name: "shoulder IR torque", line: { color: COLORS.shoulder, dash: "dot" }, xaxis: "x2", yaxis: "y2", hovertemplate: "%{y:.1f} N·m<extra>shoulder IR</extra>" },
  ], {
    title: { text: "Joint forces (top) and torques (bottom); grey: acceleration phase", x: 0, font: { size: 14 } },
    grid: { rows: 2, columns: 1, pattern: "independent", roworder: "top to bottom" },
    xaxis: { range, matches: "x2", showticklabels: false }, xaxis2: { title: "s from window start", range },
    yaxis: { title: "N", rangemode: "tozero" }, yaxis2: { title: "N·m" },
    shapes: shapes.flatMap((sh) => [sh, { ...sh, xref: "x2" }]), height: 440,
  });
}

export async function render(main, [id], ctx) {
  const d = await ENDPOINTS.throw(api, id);
  const th = d.throw;
  const r = d.result;
  const p = r.kinetics.peaks;
  const canFlag = ["staff", "admin"].includes(ctx.state.user.role);
  const q = r.quality;
  main.innerHTML = `
    <h1>Throw ${th.index + 1} <span class="muted small"><a href="#/sessions/${th.session_id}">session</a> ·
      <a href="#/athletes/${th.athlete_id}">${esc(th.athlete_name || "athlete")}</a></span> ${verdictPill(q.verdict)}</h1>
    ${(q.problems || []).map((w) => `<div class="error">${esc(w)}</div>`).join("")}
    ${(q.notes || []).map((w) => `<div class="notice">${esc(w)}</div>`).join("")}
    ${(q.info || []).map((w) => `<div class="small muted">${esc(w)}</div>`).join("")}
    <div class="kpis">
      <div class="kpi"><div class="v">${num(p.elbow_varus_torque_nm.value, 1)}</div><div class="l">peak elbow varus torque N·m</div></div>
      <div class="kpi"><div class="v">${num(p.shoulder_internal_rotation_torque_nm.value, 1)}</div><div class="l">peak shoulder IR torque N·m</div></div>
      <div class="kpi"><div class="v">${num(p.elbow_force_n.value)}</div><div class="l">peak elbow force N</div></div>
      <div class="kpi"><div class="v">${num(p.shoulder_force_n.value)}</div><div class="l">peak shoulder force N</div></div>
      <div class="kpi" title="${esc(IR_HELP)}"><div class="v">${num(p.upper_arm_internal_rotation_dps && p.upper_arm_internal_rotation_dps.value)}</div><div class="l">peak IR velocity °/s (humerus in space)</div></div>
      <div class="kpi"><div class="v">${num(p.elbow_extension_dps && p.elbow_extension_dps.value)}</div><div class="l">peak elbow extension °/s</div></div>
    </div>
    <div class="card">
      <iframe class="viewer" id="viewer" title="3-D replay of the throw" src="${esc(d.viewer_url)}"></iframe>
      <p class="small muted">Drag to turn the view; play / pause and the scrubber are under it. Blue: cocking, red: acceleration, green: follow-through.
        Spheres: where each rotation starts (large) and peaks (small). Grey arm: the pose at peak elbow varus torque and at peak shoulder force, with force (orange) and torque (purple) arrows.</p>
    </div>
    <div class="card"><div id="c-rot" class="chart" style="height:420px"></div>
      <p class="small muted" id="ir-help">${esc(IR_HELP)}</p></div>
    <div class="card"><div id="c-load" class="chart" style="height:440px"></div></div>
    <div class="card" id="flagbox"></div>`;
  rotationChart(main.querySelector("#c-rot"), r);
  loadChart(main.querySelector("#c-load"), r);
  const box = main.querySelector("#flagbox");
  const drawFlags = (flags) => {
    const open = flags.filter((f) => !f.resolved_at);
    box.innerHTML = `<h2 style="margin-top:0">Flags</h2>
      ${open.map((f) => `<p><span class="pill flag">${esc(f.source)}</span> ${esc(f.reason)} <span class="muted small">— ${esc(f.source === "rule" ? "automatic rule" : "staff")}, ${dateTime(f.created_at)}</span>
        ${canFlag ? `<button class="secondary" data-unflag="${f.id}">Unflag</button>` : ""}</p>`).join("") || `<p class="muted">Not flagged.</p>`}
      ${canFlag ? `<label for="note">Note</label><textarea id="note" rows="2" style="width:100%" placeholder="Why this throw needs a look"></textarea><p><button id="flag">Flag this throw</button></p>` : ""}
      <div id="ferr"></div>`;
    box.querySelectorAll("[data-unflag]").forEach((b) => b.addEventListener("click", async () => {
      await ENDPOINTS.unflag(api, b.dataset.unflag); drawFlags(await ENDPOINTS.throwFlags(api, id));
    }));
    const fb = box.querySelector("#flag");
    if (fb) fb.addEventListener("click", async () => {
      const note = box.querySelector("#note").value.trim();
      if (!note) { box.querySelector("#ferr").innerHTML = `<div class="error">Write a short note first: the staff queue shows it.</div>`; return; }
      await ENDPOINTS.flag(api, id, note); drawFlags(await ENDPOINTS.throwFlags(api, id));
    });
  };
  drawFlags(await ENDPOINTS.throwFlags(api, id));
}
