// Upload (players for themselves; coaches and staff for their athletes): drop a bundle .zip or the files,
// pick the athlete, follow the analysis until the throws appear; readable errors for bad files.
import { api } from "../api.js";
import { ENDPOINTS } from "../endpoints.js";
import { esc } from "../format.js";

export async function render(main, _params, ctx) {
  const me = ctx.state.user;
  const athletes = me.role === "player" ? [] : await ENDPOINTS.athletesList(api);
  main.innerHTML = `
    <h1>Upload a session</h1>
    <form class="card" id="f">
      ${me.role === "player" ? "" : `<label for="athlete">Athlete</label>
        <select id="athlete" required>${athletes.map((a) => `<option value="${a.id}">${esc(a.name)}</option>`).join("")}</select>`}
      <label>Files</label>
      <div class="drop" id="drop">Drop a session .zip here — or upper_arm.csv and forearm.csv (and session.json, calibration.json) —
        <br>or <input type="file" id="files" multiple accept=".zip,.csv,.json"></div>
      <p id="picked" class="small muted"></p>
      <div id="err"></div>
      <p><button type="submit" id="go">Upload and analyse</button></p>
      <div id="prog"></div>
    </form>`;
  let files = [];
  const drop = main.querySelector("#drop");
  const picked = () => { main.querySelector("#picked").textContent = files.map((f) => f.name).join(", "); };
  main.querySelector("#files").addEventListener("change", (e) => { files = [...e.target.files]; picked(); });
  drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (e) => { e.preventDefault(); drop.classList.remove("over"); files = [...e.dataTransfer.files]; picked(); });
  main.querySelector("#f").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const err = main.querySelector("#err");
    err.innerHTML = "";
    if (!files.length) { err.innerHTML = `<div class="error">Choose the session files first.</div>`; return; }
    const athleteId = me.role === "player" ? me.athlete_id : main.querySelector("#athlete").value;
    main.querySelector("#go").disabled = true;
    try {
      const res = await ENDPOINTS.upload(api, athleteId, files);
      ctx.go(`#/sessions/${res.session_id}`);
    } catch (e) {
      err.innerHTML = `<div class="error">${esc(e.message)}</div>`;
      main.querySelector("#go").disabled = false;
    }
  });
}
