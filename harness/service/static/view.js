// comet-hil results views: place the server-rendered fragment of /view/<kind>/<...>, then
// fetch its token-protected images (data-src) and reports (data-open) as blobs, and make the
// metrics table sortable. No build step: plain DOM.
"use strict";

function fragmentPath() {
  const parts = location.pathname.split("/").filter(Boolean).slice(1).map(decodeURIComponent);
  const [kind, a, b] = parts;
  const enc = encodeURIComponent;
  if (kind === "campaign" && a) return `/pages/campaigns/${enc(a)}`;
  if (kind === "compare" && a && b) return `/pages/campaigns/${enc(a)}/compare/${enc(b)}`;
  if (kind === "history" && a) return `/pages/history?campaign=${enc(a)}`;
  return null;
}

async function loadImages(root) {
  for (const img of root.querySelectorAll("img[data-src]")) {
    try {
      const blob = await (await api(img.dataset.src)).blob();
      img.src = URL.createObjectURL(blob);
    } catch (e) {
      img.alt = `${img.alt} (${e.message})`;
      img.classList.add("missing");
    }
  }
}

function wireLinks(root) {
  for (const a of root.querySelectorAll("a[data-open]")) {
    a.addEventListener("click", async (ev) => {
      ev.preventDefault();
      const blob = await (await api(a.dataset.open)).blob();
      window.open(URL.createObjectURL(new Blob([blob], { type: "text/html" })), "_blank");
    });
  }
  const sel = root.querySelector("#compare-with");
  if (sel) {
    sel.addEventListener("change", () => {
      if (sel.value) location.href = `/view/compare/${sel.dataset.id}/${sel.value}`;
    });
  }
}

// Sort the run rows of every group (tbody) by a column; the group's header row stays first
// and its summary row last. Numbers sort numerically, missing values last.
function sortable(table) {
  const heads = [...table.querySelectorAll("thead th")];
  heads.forEach((th, col) => {
    if (!th.classList.contains("sortable")) return;
    th.addEventListener("click", () => {
      const asc = th.dataset.order !== "asc";
      heads.forEach((h) => delete h.dataset.order);
      th.dataset.order = asc ? "asc" : "desc";
      for (const body of table.tBodies) {
        const rows = [...body.querySelectorAll("tr.run")];
        const key = (tr) => {
          const v = tr.children[col].dataset.v;
          return v === undefined ? null : (isNaN(Number(v)) ? v : Number(v));
        };
        rows.sort((x, y) => {
          const a = key(x), b = key(y);
          if (a === null) return 1;
          if (b === null) return -1;
          const c = typeof a === "number" && typeof b === "number" ? a - b :
            String(a).localeCompare(String(b));
          return asc ? c : -c;
        });
        const summary = body.querySelector("tr.group-summary");
        for (const r of rows) body.insertBefore(r, summary);
      }
    });
  });
}

async function render() {
  const view = $("view");
  const err = $("view-error");
  err.hidden = true;
  if (tokenPrompt(tokenInput.value ? null : "missing")) { view.replaceChildren(); return; }
  const path = fragmentPath();
  if (!path) { err.hidden = false; err.textContent = "Unknown view: " + location.pathname; return; }
  try {
    view.innerHTML = await (await api(path)).text();
  } catch (e) {
    if (e.status === 401) { tokenPrompt("refused"); view.replaceChildren(); return; }
    err.hidden = false;
    err.textContent = `could not load ${path}: ${e.message}`;
    return;
  }
  for (const t of view.querySelectorAll("table.metrics")) sortable(t);
  wireLinks(view);
  document.title = `comet-hil · ${view.querySelector("h2")?.textContent || "results"}`;
  document.body.dataset.loaded = "true";
  await loadImages(view);
  document.body.dataset.images = "true";
  // A running campaign: refresh until it finishes.
  const c = view.querySelector("#campaign");
  if (c && ["queued", "running"].includes(c.dataset.status)) setTimeout(render, 3000);
}

onTokenChange(render);
render();
