import { api } from "../api.js";
import { ENDPOINTS } from "../endpoints.js";
import { esc } from "../format.js";

export async function render(main, _params, ctx) {
  main.innerHTML = `
    <form class="login card" id="f">
      <h1>throwlab</h1>
      <p class="muted small">Sign in with the account your team gave you.</p>
      <label for="email">Email</label><input id="email" name="email" type="email" autocomplete="username" required>
      <label for="password">Password</label><input id="password" name="password" type="password" autocomplete="current-password" required>
      <div id="err"></div>
      <p><button type="submit">Log in</button></p>
    </form>`;
  main.querySelector("#f").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const f = ev.target;
    try {
      ctx.state.user = await ctx.loadMe((await ENDPOINTS.login(api, f.email.value, f.password.value)).user);
      ctx.go(ctx.home());
    } catch (e) {
      main.querySelector("#err").innerHTML = `<div class="error">${esc(e.status === 401 ? "Wrong email or password." : e.message)}</div>`;
    }
  });
}
