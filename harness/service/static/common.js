// Shared by the campaign list (app.js) and the results views (view.js): the token (kept in
// localStorage, sent as a bearer header, never in a URL), fetch with it, and the prompt
// shown while no token is set.
"use strict";

const $ = (id) => document.getElementById(id);
const tokenInput = $("token");
tokenInput.value = localStorage.getItem("comet-hil-token") || "";

function authHeaders(extra = {}) {
  return { Authorization: `Bearer ${tokenInput.value}`, ...extra };
}

async function api(path, options = {}) {
  const r = await fetch(path, { ...options, headers: authHeaders(options.headers || {}) });
  if (!r.ok) {
    const err = new Error(`${r.status}: ${await r.text()}`);
    err.status = r.status;
    throw err;
  }
  return r;
}

// Show the prompt (and say why) when there is no token or the service refused it.
function tokenPrompt(reason) {
  const p = $("token-prompt");
  p.dataset.missing = p.dataset.missing || p.innerHTML;
  p.hidden = reason === null;
  if (reason === "refused") {
    p.textContent = "The service refused this API token (401): enter the token the service " +
      "was started with (COMET_HIL_API_TOKEN).";
  } else if (reason === "missing") {
    p.innerHTML = p.dataset.missing;
  }
  return reason !== null;
}

function onTokenChange(callback) {
  tokenInput.addEventListener("change", () => {
    localStorage.setItem("comet-hil-token", tokenInput.value);
    callback();
  });
}
