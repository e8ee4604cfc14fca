// throwlab dashboard: a hash router over small page modules. No build step: plain ES modules.
import { api, ApiError } from "./api.js";
import { ENDPOINTS } from "./endpoints.js";
import { esc } from "./format.js";

const routes = [
  [/^#\/login$/, () => import("./pages/login.js")],
  [/^#\/roster$/, () => import("./pages/roster.js")],
  [/^#\/athletes\/(\d+)$/, () => import("./pages/athlete.js")],
  [/^#\/sessions\/(\d+)$/, () => import("./pages/session.js")],
  [/^#\/throws\/(\d+)$/, () => import("./pages/throw.js")],
  [/^#\/live\/(\d+)$/, () => import("./pages/live.js")],
  [/^#\/upload$/, () => import("./pages/upload.js")],
  [/^#\/flags$/, () => import("./pages/flags.js")],
];

export const state = { user: null };

// The signed-in user, with the athlete a player account is linked to (a player sees exactly one).
async function loadMe(user) {
  const me = user || (await ENDPOINTS.me(api));
  if (me.role === "player") {
    const mine = await ENDPOINTS.athletesList(api);
    me.athlete_id = mine.length ? mine[0].id : null;
  }
  return me;
}

function home(user) {
  if (user.role === "player") return user.athlete_id ? `#/athletes/${user.athlete_id}` : "#/upload";
  return "#/roster";
}

function renderNav() {
  const u = state.user;
  const top = document.getElementById("top");
  top.hidden = !u;
  if (!u) return;
  const links = [];
  if (u.role !== "player") links.push(["#/roster", "Roster"]);
  if (u.role === "player" && u.athlete_id) links.push([`#/athletes/${u.athlete_id}`, "My throws"]);
  links.push(["#/upload", "Upload"]);
  if (u.role === "staff" || u.role === "admin") links.push(["#/flags", "Flags"]);
  const here = window.location.hash;
  document.getElementById("nav").innerHTML = links.map(([href, label]) => `<a href="${href}" class="${here.startsWith(href) ? "active" : ""}">${label}</a>`).join("");
  document.getElementById("who").textContent = `${u.name} · ${u.role}`;
}

async function route() {
  const main = document.getElementById("main");
  const hash = window.location.hash || "#/";
  if (!state.user && hash !== "#/login") {
    try { state.user = await loadMe(); } catch { window.location.hash = "#/login"; return; }
  }
  if (hash === "#/" || hash === "") { window.location.hash = home(state.user); return; }
  renderNav();
  for (const [re, load] of routes) {
    const m = hash.match(re);
    if (!m) continue;
    main.innerHTML = `<p class="muted">Loading…</p>`;
    try {
      const page = await load();
      await page.render(main, m.slice(1), { state, loadMe, go: (h) => (window.location.hash = h), home: () => home(state.user) });
    } catch (e) {
      if (e instanceof ApiError && e.status === 401) { state.user = null; window.location.hash = "#/login"; return; }
      const msg = e instanceof ApiError && e.status === 404 ? "Not found — or not yours to see." : e.message;
      main.innerHTML = `<div class="error">${esc(msg)}</div>`;
    }
    return;
  }
  main.innerHTML = `<div class="error">No such page.</div>`;
}

document.getElementById("logout").addEventListener("click", async () => {
  try { await ENDPOINTS.logout(api); } catch { /* already logged out */ }
  state.user = null;
  window.location.hash = "#/login";
});
window.addEventListener("hashchange", route);
route();
