"use strict";
// The admin view: the server's /admin/<token>/status, redrawn every two seconds.
const body = document.querySelector("#people tbody");
function cell(row, text) { const td = document.createElement("td"); td.textContent = text; row.appendChild(td); }
async function refresh() {
  try {
    const r = await fetch(location.pathname.replace(/\/$/, "") + "/status", {cache: "no-store"});
    if (!r.ok) throw new Error("HTTP " + r.status);
    const s = await r.json();
    const t = s.tick;
    document.getElementById("summary").textContent =
      `${s.live} live at ${s.pace} Hz; tick p50 ${t.p50_ms.toFixed(2)} ms, p99 ${t.p99_ms.toFixed(2)} ms, ` +
      `missed ${t.missed}; dropped messages ${JSON.stringify(s.dropped)}; refused ${JSON.stringify(s.refused)}`;
    body.textContent = "";
    for (const [pid, p] of Object.entries(s.participants)) {
      const row = document.createElement("tr");
      cell(row, pid); cell(row, p.live ? "yes" : ""); cell(row, p.stage || (p.consented ? "" : "not started"));
      cell(row, Object.entries(p.trials).map(([k, v]) => `${k} ${v}`).join(", "));
      cell(row, p.aborted); cell(row, p.rtt_ms ?? ""); cell(row, p.input_age_p50_ms ?? "");
      cell(row, p.dropped ? JSON.stringify(p.dropped) : "");
      body.appendChild(row);
    }
  } catch (e) {
    document.getElementById("summary").textContent = "Cannot reach the server: " + e.message;
  }
}
refresh();
setInterval(refresh, 2000);
