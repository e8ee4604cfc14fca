// What each page needs, mapped onto the JSON API (/api/v1, OpenAPI at /docs). Pages never build URLs
// themselves, so an API change is a change here only.
const V1 = "/api/v1";

async function all(api, path, query = {}) {
  // every page of a list (the API pages everything that can grow; 500 per page at most)
  const out = [];
  for (let offset = 0; ; offset += 500) {
    const page = await api.get(`${V1}${path}`, { ...query, limit: 500, offset });
    out.push(...page.items);
    if (out.length >= page.total || !page.items.length) return out;
  }
}

export const ENDPOINTS = {
  me: (api) => api.get(`${V1}/auth/me`),
  login: (api, email, password) => api.post(`${V1}/auth/login`, { email, password }),
  logout: (api) => api.post(`${V1}/auth/logout`, {}),
  roster: (api) => api.get(`${V1}/dashboard/roster`),
  athletesList: (api) => all(api, "/athletes"),
  athlete: (api, id) => api.get(`${V1}/athletes/${id}`),
  updateAthlete: (api, id, changes) => api.patch(`${V1}/athletes/${id}`, changes),
  athleteSessions: (api, id) => all(api, "/sessions", { athlete_id: id }),
  athleteThrows: (api, id) => all(api, "/throws", { athlete_id: id, sort: "recorded_at" }),
  session: (api, id) => api.get(`${V1}/sessions/${id}`),
  sessionThrows: (api, id) => api.get(`${V1}/dashboard/sessions/${id}/throws`),
  job: (api, id) => api.get(`${V1}/jobs/${id}`),
  throw: (api, id) => api.get(`${V1}/dashboard/throws/${id}`),
  throwFlags: async (api, id) => (await api.get(`${V1}/flags`, { throw_id: id, limit: 500 })).items,
  flag: (api, throwId, note) => api.post(`${V1}/flags`, { throw_id: Number(throwId), note }),
  unflag: (api, flagId) => api.patch(`${V1}/flags/${flagId}`, { resolved: true }),
  flags: (api) => api.get(`${V1}/dashboard/flags`),
  teams: (api) => all(api, "/teams"),
  saveRule: (api, teamId, limitNm, pct) => api.patch(`${V1}/teams/${teamId}`, { varus_limit_nm: limitNm, varus_baseline_pct: pct }),
  // live sessions (docs/live_api.md)
  liveCreate: (api, athleteId, { setupId = null, ballMassKg = null, recordedAt = null } = {}) => api.post(`${V1}/live`, {
    ...(athleteId ? { athlete_id: Number(athleteId) } : {}),
    ...(setupId ? { setup_id: Number(setupId) } : {}),
    ...(ballMassKg ? { ball_mass_kg: Number(ballMassKg) } : {}),
    ...(recordedAt ? { recorded_at: recordedAt } : {}),
  }),
  // an athlete's sensor setups of one day (YYYY-MM-DD: the recording's own local day) and a sensor by id
  setupsOf: (api, athleteId, day) => all(api, "/setups", { athlete_id: athleteId, date: day }),
  sensor: (api, id) => api.get(`${V1}/sensors/${id}`),
  liveList: async (api) => (await api.get(`${V1}/live`)).items,
  live: (api, id) => api.get(`${V1}/live/${id}`),
  liveEnd: (api, id) => api.post(`${V1}/live/${id}/end`, {}),
  liveEventsUrl: (id) => `${V1}/live/${id}/events`,
  livePorts: (api) => api.get(`${V1}/live/ports`),
  liveSerialStart: (api, id, port, baudrate) => api.post(`${V1}/live/${id}/serial`, { port, baudrate: Number(baudrate) }),
  liveSerialStop: (api, id) => api.del(`${V1}/live/${id}/serial`),
  // the live 3-D view: viser's client, its websocket on this page's own origin (the API proxies it)
  liveViewUrl: async (api, id) => {
    const link = await api.get(`${V1}/live/${id}/view`);
    const url = new URL(link.viewer_url, window.location.origin);
    const ws = `${window.location.protocol === "https:" ? "wss" : "ws"}://${window.location.host}${link.websocket_path}`;
    url.searchParams.set("websocket", ws);
    return url.pathname + url.search;
  },
  upload: async (api, athleteId, files) => {
    const form = new FormData();
    if (athleteId) form.append("athlete_id", athleteId);
    if (files.length === 1 && files[0].name.toLowerCase().endsWith(".zip")) form.append("bundle", files[0]);
    else for (const f of files) form.append("files", f);
    const res = await api.upload(`${V1}/sessions`, form);
    return { session_id: res.session.id, job_id: res.job.id };
  },
};
