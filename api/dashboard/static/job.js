// Live per-stage progress on the job page: poll the job document (authorised by the session cookie)
// and update the bars in place; once the job has finished, reload so the page shows its bundle.
"use strict";
(function () {
  const root = document.getElementById("job");
  const TERMINAL = ["succeeded", "failed", "cancelled"];
  if (!root || TERMINAL.includes(root.dataset.state)) return;
  const POLL_MS = 1000;

  function setBadge(el, state) {
    el.textContent = state;
    el.className = "badge " + state;
  }

  function showCounters(cell, counters) {
    cell.replaceChildren(...Object.entries(counters || {}).map(([name, value]) => {
      const span = document.createElement("span");
      const b = document.createElement("b");
      span.className = "counter";
      b.textContent = value === null ? "—" : String(value);
      span.append(name + ": ", b);
      return span;
    }));
  }

  function update(job) {
    setBadge(document.getElementById("job-state"), job.state);
    document.getElementById("job-progress").value = job.progress;
    document.getElementById("job-percent").textContent = Math.round(job.progress * 100) + " %";
    const reason = document.getElementById("job-reason");
    reason.textContent = job.reason || "";
    reason.classList.toggle("hidden", !job.reason);
    for (const stage of job.stages) {
      const row = root.querySelector('tr[data-stage="' + CSS.escape(stage.name) + '"]');
      if (!row) continue;
      setBadge(row.querySelector(".state .badge"), stage.state);
      row.querySelector("progress").value = stage.progress;
      row.querySelector(".pct").textContent = Math.round(stage.progress * 100) + " %";
      showCounters(row.querySelector(".counters"), stage.counters);
      row.querySelector(".attempts").textContent = String(stage.attempts);
      row.querySelector(".duration").textContent = stage.duration_s == null ? "—" : stage.duration_s.toFixed(1) + " s";
      row.querySelector(".reason").textContent = stage.reason || "";
    }
  }

  async function poll() {
    try {
      const response = await fetch(root.dataset.progressUrl, { headers: { Accept: "application/json" } });
      if (response.status === 401) {
        window.location.assign("/dashboard/login?next=" + encodeURIComponent(window.location.pathname));
        return;
      }
      if (response.ok) {
        const job = await response.json();
        update(job);
        if (TERMINAL.includes(job.state)) {
          window.location.reload();
          return;
        }
      }
    } catch (err) {
      // A dropped connection (the service restarting): keep polling, the next answer catches up.
    }
    window.setTimeout(poll, POLL_MS);
  }

  window.setTimeout(poll, POLL_MS);
})();
