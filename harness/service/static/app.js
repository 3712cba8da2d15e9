// comet-hil web page: lists campaigns, follows one campaign's Server-Sent Events, shows its
// plots and report. Requests carry the bearer token in a header (never in a URL), so the
// event stream is read with fetch() rather than EventSource, which cannot send headers.
"use strict";
// $, tokenInput, api() and tokenPrompt() come from common.js.

onTokenChange(refreshList);

// Progress that does not call cancelled runs done: "4/6 runs done (2 cancelled)".
function progressText(p) {
  const c = p.counts;
  const done = (c.succeeded || 0) + (c.failed || 0);
  const rest = ["failed", "cancelled", "running", "interrupted"]
    .filter((k) => c[k]).map((k) => `${c[k]} ${k}`);
  return `${done}/${p.n_runs} runs done` + (rest.length ? ` (${rest.join(", ")})` : "");
}

// One event of the stream as a sentence (not raw JSON); failures get the "failure" class.
function eventText(kind, data) {
  let d = {};
  try { d = JSON.parse(data); } catch (e) { return [`${kind}: ${data}`, ""]; }
  if (kind === "run") {
    return [`run ${d.run_index} ${d.status}${d.error ? ": " + d.error : ""}`,
      d.status === "failed" ? "failure" : ""];
  }
  if (kind === "status") {
    const verdict = d.passed === undefined || d.passed === null ? "" :
      ` · verdict ${d.passed ? "PASS" : "FAIL"}`;
    return [`campaign ${d.status}${verdict}${d.error ? " · " + d.error : ""}`,
      ["failed", "cancelled"].includes(d.status) || d.passed === false ? "failure" : ""];
  }
  if (kind === "end") return [`stream ended (${d.status})`, ""];
  if (kind === "interrupted") return [`${d.runs} runs interrupted`, "failure"];
  if (kind === "cancel") return ["cancel requested", "failure"];
  return [`${kind}: ${data}`, ""];
}

function cell(tr, text) {
  const td = document.createElement("td");
  td.textContent = text;
  tr.appendChild(td);
  return td;
}

let selected = null;
let streamAbort = null;

const NO_TOKEN = "enter the API token above to list and submit campaigns";

async function refreshList() {
  if (tokenPrompt(tokenInput.value.trim() ? null : "missing")) {
    $("campaigns").querySelector("tbody").replaceChildren();
    return;
  }
  try {
    const list = await (await api("/campaigns?limit=50")).json();
    const tbody = $("campaigns").querySelector("tbody");
    tbody.replaceChildren();
    for (const c of list.data) {
      const tr = document.createElement("tr");
      tr.className = "campaign";
      tr.dataset.id = c.id;
      cell(tr, c.name);
      cell(tr, c.status).className = `status-${c.status}`;
      cell(tr, progressText(c.progress)).className = "progress";
      cell(tr, c.passed === null ? "" : c.passed ? "PASS" : "FAIL");
      cell(tr, new Date(c.created_at).toLocaleString());
      const links = cell(tr, "");
      for (const [text, href] of [["results", `/view/campaign/${c.id}`],
                                  ["history", `/view/history/${encodeURIComponent(c.name)}`]]) {
        const a = document.createElement("a");
        a.textContent = text;
        a.href = href;
        a.addEventListener("click", (ev) => ev.stopPropagation());
        links.append(a, " ");
      }
      tr.addEventListener("click", () => select(c.id));
      tbody.appendChild(tr);
    }
    tokenPrompt(null);
  } catch (e) {
    if (e.status === 401) tokenPrompt("refused");
    else $("submit-status").textContent = `list failed: ${e.message}`;
  }
}

async function showCampaign(id) {
  const c = await (await api(`/campaigns/${id}`)).json();
  $("detail").hidden = false;
  $("detail-title").textContent = `${c.name} (${c.id})`;
  $("results-link").href = `/view/campaign/${c.id}`;
  const st = $("detail-status");
  st.textContent = `status: ${c.status} · ${progressText(c.progress)}` +
    (c.passed === null ? "" : ` · verdict: ${c.passed ? "PASS" : "FAIL"}`);
  st.dataset.status = c.status;
  st.className = `status-${c.status}`;
  $("detail-progress").value = c.progress.fraction;
  const tbody = $("runs").querySelector("tbody");
  tbody.replaceChildren();
  for (const r of c.runs) {
    const tr = document.createElement("tr");
    cell(tr, r.run_index);
    cell(tr, r.label);
    cell(tr, JSON.stringify(r.overrides));
    cell(tr, r.seed);
    cell(tr, r.status).className = `status-${r.status}`;
    cell(tr, Object.entries(r.metrics).map(([k, v]) => `${k}=${v === null ? "null" :
      Number(v).toPrecision(4)}`).join(", "));
    tbody.appendChild(tr);
  }
  if (["completed", "cancelled", "failed"].includes(c.status)) await showResults(c);
}

async function showResults(c) {
  const plots = $("plots");
  if (plots.dataset.id === c.id) return;
  plots.dataset.id = c.id;
  plots.replaceChildren();
  for (const name of c.plots) {
    const blob = await (await api(`/campaigns/${c.id}/plots/${encodeURIComponent(name)}`)).blob();
    const img = document.createElement("img");
    img.alt = name;
    img.className = "plot";
    img.src = URL.createObjectURL(blob);
    plots.appendChild(img);
  }
  const link = $("report-link");
  const html = await (await api(`/campaigns/${c.id}/report`)).blob();
  link.href = URL.createObjectURL(html);
  link.target = "_blank";
  link.hidden = false;
}

// Server-Sent Events over fetch: parse "id:/event:/data:" blocks; reconnect with
// Last-Event-ID so no event is missed across a dropped connection or a service restart.
async function follow(id) {
  let lastId = null;
  const controller = new AbortController();
  streamAbort = controller;
  while (!controller.signal.aborted) {
    try {
      const headers = lastId ? { "Last-Event-ID": lastId } : {};
      const r = await fetch(`/campaigns/${id}/events`, {
        headers: authHeaders(headers), signal: controller.signal,
      });
      if (!r.ok) throw new Error(`events: ${r.status}`);
      const reader = r.body.pipeThrough(new TextDecoderStream()).getReader();
      let buf = "";
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buf += value;
        let cut;
        while ((cut = buf.indexOf("\n\n")) >= 0) {
          const block = buf.slice(0, cut);
          buf = buf.slice(cut + 2);
          const ev = { event: "message", data: "" };
          for (const line of block.split("\n")) {
            const m = line.match(/^(\w+): ?(.*)$/);
            if (m) ev[m[1]] = m[1] === "data" ? ev.data + m[2] : m[2];
          }
          if (ev.id) lastId = ev.id;
          if (!ev.data) continue;
          const li = document.createElement("li");
          const [text, cls] = eventText(ev.event, ev.data);
          li.textContent = text;
          li.className = `event ${cls}`;
          $("events").appendChild(li);
          await showCampaign(id);
          if (ev.event === "end") { await refreshList(); return; }
        }
      }
    } catch (e) {
      if (controller.signal.aborted) return;
    }
    await new Promise((res) => setTimeout(res, 1000));
  }
}

async function select(id) {
  if (streamAbort) streamAbort.abort();
  selected = id;
  $("events").replaceChildren();
  $("plots").replaceChildren();
  delete $("plots").dataset.id;
  $("report-link").hidden = true;
  await showCampaign(id);
  follow(id);
}

$("submit").addEventListener("click", async () => {
  const st = $("submit-status");
  if (!tokenInput.value.trim()) {
    st.textContent = NO_TOKEN;
    return;
  }
  try {
    const r = await api("/campaigns", {
      method: "POST", body: $("campaign-yaml").value,
      headers: { "Content-Type": "application/x-yaml" },
    });
    const body = await r.json();
    st.textContent = `accepted: ${body.id}`;
    await refreshList();
    await select(body.id);
  } catch (e) {
    st.textContent = `refused: ${e.message}`;
  }
});

refreshList();
setInterval(refreshList, 3000);
