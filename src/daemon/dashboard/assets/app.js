// gonio dashboard: logs in with the one-time link, then lives on two server-sent event
// streams — the daemon's snapshot (/v1/events: rig, job list) and the followed job's events
// (/v1/jobs/{id}/events: samples, progress, state) — and drives the ordinary /v1 API.
"use strict";

const $ = (id) => document.getElementById(id);
const FINAL = new Set(["completed", "aborted", "failed", "interrupted"]);

const ui = {
  info: { formats: [], charts: [] },
  status: null,
  jobs: [],
  follow: null, // { id, source: EventSource, plan, samples: Map, progress, view }
  snapshots: null,
  runsKey: "",
  drawPending: false,
};

/** A request to the daemon: the parsed JSON answer, or an Error with its message. */
async function api(method, path, body) {
  const opt = { method, credentials: "same-origin", headers: {} };
  if (body !== undefined) {
    opt.headers["Content-Type"] = "application/json";
    opt.body = JSON.stringify(body);
  }
  const r = await fetch(path, opt);
  const text = await r.text();
  let data = null;
  try { data = JSON.parse(text); } catch (_) { /* not JSON */ }
  if (r.status === 401) showLogin(data && data.error);
  if (!r.ok) throw new Error((data && data.error) || `${r.status} ${r.statusText}`);
  return data;
}

function hms(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return "—";
  s = Math.max(0, Math.round(s));
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), x = s % 60;
  return `${h}:${String(m).padStart(2, "0")}:${String(x).padStart(2, "0")}`;
}

function fmt(v, digits = 2) {
  return typeof v === "number" && Number.isFinite(v) ? v.toFixed(digits) : "—";
}

// ---- login -------------------------------------------------------------------------------

function showLogin(msg) {
  $("app").hidden = true;
  $("logout").hidden = true;
  $("login").hidden = false;
  $("conn").textContent = "not logged in";
  if (msg) $("login-msg").textContent = msg;
  if (ui.snapshots) { ui.snapshots.close(); ui.snapshots = null; }
  unfollow();
}

async function exchangeLink() {
  const secret = location.hash.slice(1);
  history.replaceState(null, "", "/login"); // the secret leaves the address bar at once
  const r = await fetch("/v1/session", {
    method: "POST",
    credentials: "same-origin",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ secret }),
  });
  if (!r.ok) {
    let msg = `login refused (${r.status})`;
    try { msg = (await r.json()).error || msg; } catch (_) { /* keep */ }
    showLogin(msg);
    return false;
  }
  history.replaceState(null, "", "/");
  return true;
}

async function boot() {
  if (location.pathname === "/login" && location.hash.length > 1 && !(await exchangeLink())) return;
  try {
    ui.info = await api("GET", "/v1/dashboard");
  } catch (e) {
    showLogin(e.message);
    return;
  }
  $("login").hidden = true;
  $("app").hidden = false;
  $("logout").hidden = false;
  $("f-name").value = `run-${new Date().toISOString().slice(0, 19).replace(/[-:T]/g, "")}`;
  openSnapshots();
}

function openSnapshots() {
  const es = new EventSource("/v1/events");
  ui.snapshots = es;
  es.addEventListener("snapshot", (ev) => {
    $("conn").textContent = "live";
    onSnapshot(JSON.parse(ev.data));
  });
  es.onerror = () => {
    $("conn").textContent = "reconnecting…";
    if (es.readyState === EventSource.CLOSED) {
      // Refused (logged out or expired) or the daemon went away: ask what it is.
      api("GET", "/v1/dashboard").then(() => setTimeout(openSnapshots, 2000), () => {});
    }
  };
}

// ---- the snapshot: rig and job list -------------------------------------------------------

function onSnapshot(snap) {
  ui.status = snap.status;
  ui.jobs = snap.jobs || [];
  renderRig(snap.status);
  renderFrame(snap.frame);
  renderJobs(ui.jobs);
  renderRuns(ui.jobs);
  const running = snap.status && snap.status.job;
  const target = running ? running.id : ui.follow ? ui.follow.id : ui.jobs.length ? ui.jobs[ui.jobs.length - 1].id : null;
  if (target && (!ui.follow || ui.follow.id !== target)) follow(target);
  if (ui.follow) {
    const v = ui.jobs.find((j) => j.id === ui.follow.id);
    if (v) { ui.follow.view = v; renderJob(); }
  }
}

/** Updates the row of `key` in `tbody` (created once, so focus and keyboard use survive). */
function row(tbody, key, cells) {
  let tr = tbody.querySelector(`tr[data-key="${CSS.escape(key)}"]`);
  if (!tr) {
    tr = document.createElement("tr");
    tr.dataset.key = key;
    for (let i = 0; i < cells; i++) tr.appendChild(document.createElement("td"));
    tbody.appendChild(tr);
  }
  return tr.children;
}

function renderRig(st) {
  const rig = st && st.rig;
  const tbody = $("axes").tBodies[0];
  const errors = [];
  for (const a of (rig && rig.axes) || []) {
    const td = row(tbody, a.name, 5);
    td[0].textContent = `${a.name} (ID ${a.id})`;
    td[1].textContent = fmt(a.position_deg);
    td[2].textContent = fmt(a.goal_deg);
    td[3].textContent = a.moving ? "moving" : "still";
    td[4].textContent = a.hardware_error || "";
    [1, 2].forEach((i) => td[i].classList.add("num"));
    if (a.hardware_error) errors.push(`${a.name}: ${a.hardware_error}`);
  }
  $("light").textContent = rig ? (rig.light_on ? "on" : "off") : "—";
  $("torque").textContent = rig ? (rig.torque_enabled ? "on" : "off") : "—";
  $("rig-clock").textContent = rig ? hms(rig.rig_time_s) : "—";
  $("rig-read").textContent = st && st.rig_stale ? "(last reading: a capture holds the bus)" : "";
  if (st && st.rig_error) errors.push(st.rig_error);
  $("rig-errors").textContent = errors.join(" · ");
  const dl = $("bus");
  dl.replaceChildren();
  for (const [k, v] of Object.entries((rig && rig.bus) || {})) {
    const dt = document.createElement("dt"), dd = document.createElement("dd");
    dt.textContent = k.replace(/_/g, " ");
    dd.textContent = v;
    dl.append(dt, dd);
  }
}

/** The last frame's picture, fetched again only when the camera took a new one. */
function renderFrame(frame) {
  const img = $("frame");
  if (!frame || img.dataset.number === String(frame.number)) return;
  img.dataset.number = frame.number;
  img.src = `/v1/frame.png?n=${frame.number}`;
  img.hidden = false;
  $("frame-caption").textContent =
    `last frame #${frame.number}: ${frame.width}×${frame.height} px, linear, brightest pixel white; magenta = saturated (of ${frame.max_dn} DN full scale)`;
}

/** Which actions a job in `state` offers. */
function actions(state) {
  return {
    pause: state === "running",
    resume: state === "paused" || state === "interrupted" || state === "aborted" || state === "failed",
    abort: state === "running" || state === "paused" || state === "queued" || state === "waiting_for_operator",
    continue: state === "waiting_for_operator",
  };
}

function act(id, what) {
  const path = what === "estop" ? "/v1/estop" : `/v1/jobs/${encodeURIComponent(id)}/${what}`;
  return api("POST", path).then(
    () => { $("job-msg").textContent = ""; },
    (e) => { $("job-msg").textContent = `${what}: ${e.message}`; },
  );
}

function renderJobs(jobs) {
  const tbody = $("jobs").tBodies[0];
  for (const j of jobs) {
    const td = row(tbody, j.id, 5);
    td[0].textContent = j.id;
    td[1].textContent = j.label && j.label !== j.name ? `${j.name} (${j.label})` : j.name;
    td[2].textContent = j.state.replace(/_/g, " ") + (j.message ? ` — ${j.message}` : "");
    td[3].textContent = `${j.done} / ${j.total}`;
    if (!td[4].childElementCount) {
      for (const what of ["pause", "resume", "abort", "continue"]) {
        const b = document.createElement("button");
        b.type = "button";
        b.textContent = what[0].toUpperCase() + what.slice(1);
        b.dataset.action = what;
        b.setAttribute("aria-label", `${what} job ${j.id}`);
        b.addEventListener("click", () => act(j.id, what));
        td[4].appendChild(b);
      }
    }
    const can = actions(j.state);
    for (const b of td[4].children) b.hidden = !can[b.dataset.action];
  }
}

function renderRuns(jobs) {
  const done = jobs.filter((j) => FINAL.has(j.state) && j.done > 0);
  const key = done.map((j) => `${j.name}:${j.updated_unix_s}`).join(",");
  if (key === ui.runsKey) return;
  ui.runsKey = key;
  const list = $("runs-list");
  list.replaceChildren();
  for (const j of done.reverse()) {
    const div = document.createElement("div");
    div.className = "run";
    div.dataset.run = j.name;
    const h = document.createElement("h3");
    h.textContent = `${j.name} — ${j.state.replace(/_/g, " ")}, ${j.done} / ${j.total} poses`;
    const links = document.createElement("p");
    links.className = "links";
    const base = `/v1/runs/${encodeURIComponent(j.name)}`;
    for (const f of ui.info.formats) {
      const a = document.createElement("a");
      a.href = `${base}/download/${f.name}`;
      a.download = `${j.name}.${f.ext}`;
      a.textContent = f.name.toUpperCase();
      a.title = f.label;
      links.appendChild(a);
    }
    div.append(h, links);
    for (const c of ui.info.charts) {
      const img = document.createElement("img");
      img.src = `${base}/charts/${c}.png?v=${j.updated_unix_s}`;
      img.alt = `${c} chart of ${j.name}`;
      img.loading = "lazy";
      img.width = 500;
      div.appendChild(img);
    }
    list.appendChild(div);
  }
  if (!done.length) list.innerHTML = '<p class="muted">none yet</p>';
}

// ---- the followed job: its events, the map and the slices --------------------------------

function unfollow() {
  if (ui.follow && ui.follow.source) ui.follow.source.close();
  ui.follow = null;
}

function follow(id) {
  unfollow();
  const f = { id, source: null, plan: null, samples: new Map(), progress: null, view: ui.jobs.find((j) => j.id === id) };
  ui.follow = f;
  const base = `/v1/jobs/${encodeURIComponent(id)}`;
  api("GET", `${base}/plan`).then((p) => { f.plan = p; draw(); }, () => {});
  // What the run holds already (the event stream replays only its recent history).
  api("GET", `${base}/samples`).then((list) => {
    for (const s of list) if (!f.samples.has(s.plan_index)) f.samples.set(s.plan_index, s);
    draw();
  }, () => {});
  const es = new EventSource(`${base}/events`);
  f.source = es;
  es.addEventListener("sample", (ev) => {
    const s = JSON.parse(ev.data);
    f.samples.set(s.plan_index, s);
    draw();
  });
  es.addEventListener("progress", (ev) => { f.progress = JSON.parse(ev.data); renderJob(); });
  es.addEventListener("started", (ev) => {
    const s = JSON.parse(ev.data);
    if (f.view) Object.assign(f.view, { done: s.done, total: s.total });
    renderJob();
  });
  es.addEventListener("state", (ev) => {
    f.view = JSON.parse(ev.data).job;
    renderJob();
    if (FINAL.has(f.view.state)) es.close(); // the stream ends here; do not reconnect
  });
  renderJob();
  draw();
}

function renderJob() {
  const f = ui.follow, v = f && f.view;
  const p = f && f.progress;
  $("job-name").textContent = v ? `${v.id} · ${v.name}` : "—";
  $("job-state").textContent = v ? v.state.replace(/_/g, " ") : "";
  const done = p ? Math.max(p.done, v ? v.done : 0) : v ? v.done : 0;
  const total = v ? v.total : p ? p.total : 0;
  $("poses-done").textContent = done;
  $("poses-total").textContent = total;
  $("progress").max = Math.max(total, 1);
  $("progress").value = done;
  const rig = p ? p.rig_time_s : v ? v.rig_time_s : null;
  $("rig-time").textContent = hms(rig);
  $("estimate").textContent = v && v.estimate_rig_s ? hms(v.estimate_rig_s) : "—";
  if (p && v && !FINAL.has(v.state) && p.rig_time_s > 0) {
    const wallPerRig = p.wall_time_s / p.rig_time_s;
    const at = new Date(Date.now() + p.eta_rig_s * wallPerRig * 1000);
    $("eta").textContent = `${at.toLocaleTimeString()} (${hms(p.eta_rig_s)} rig time left)`;
  } else {
    $("eta").textContent = v && v.state === "completed" ? "done" : "—";
  }
  const can = actions(v ? v.state : "");
  for (const what of ["pause", "resume", "abort"]) $(what).disabled = !can[what];
  const waiting = v && v.state === "waiting_for_operator" && v.operator;
  $("operator").hidden = !waiting;
  if (waiting) $("operator-text").textContent = v.operator.instruction;
}

/** Redraws the map and the slices, at most ten times a second however fast samples come. */
function draw() {
  if (ui.drawPending) return;
  ui.drawPending = true;
  setTimeout(() => {
    ui.drawPending = false;
    const f = ui.follow;
    const samples = f ? [...f.samples.values()] : [];
    let thetaI = null;
    if (samples.length) {
      thetaI = samples.reduce((a, b) => (b.rig_time_s > a.rig_time_s ? b : a)).nominal.theta_i_deg;
    } else if (f && f.plan && f.plan.poses.length) {
      thetaI = f.plan.poses[0].theta_i_deg;
    }
    const done = new Set(f ? f.samples.keys() : []);
    GonioCharts.hemisphere($("hemisphere"), f && f.plan, done, thetaI);
    $("map-theta-i").textContent = thetaI === null ? "—" : fmt(thetaI, 1);
    GonioCharts.slices($("slices"), samples);
  }, 100);
}

// ---- controls ----------------------------------------------------------------------------

async function estop() {
  const msg = $("estop-msg");
  msg.hidden = false;
  msg.textContent = "E-STOP sent…";
  try {
    const r = await api("POST", "/v1/estop");
    const m = r.motion || {};
    msg.textContent = m.error ? `E-STOP: ${m.error}` : `E-STOP: motion stopped${m.stopped && m.stopped.still ? ", every axis still" : ""}${r.stopped_job ? `; job ${r.stopped_job} interrupted` : ""}.`;
  } catch (e) {
    msg.textContent = `E-STOP failed: ${e.message}`;
  }
}

function wire() {
  $("estop").addEventListener("click", estop);
  document.addEventListener("keydown", (ev) => {
    if (ev.key === "Escape") { ev.preventDefault(); estop(); }
  });
  for (const what of ["pause", "resume", "abort", "continue"]) {
    $(what).addEventListener("click", () => ui.follow && act(ui.follow.id, what));
  }
  $("logout").addEventListener("click", async () => {
    try { await api("POST", "/v1/session/logout"); } finally { showLogin("logged out"); }
  });
  $("submit-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const step = Number($("f-step").value);
    const req = {
      name: $("f-name").value.trim(),
      label: $("f-label").value.trim() || undefined,
      strategy: {
        kind: "grid",
        theta_i_step_deg: step,
        theta_o_step_deg: step,
        phi_d_step_deg: Number($("f-phi").value),
        in_plane: $("f-inplane").checked,
        theta_max_deg: Number($("f-max").value),
      },
    };
    $("submit-msg").textContent = "submitting…";
    try {
      const v = await api("POST", "/v1/jobs", req);
      $("submit-msg").textContent = `job ${v.id} queued: ${v.total} poses, about ${hms(v.estimate_rig_s)} of rig time`;
      follow(v.id);
    } catch (e) {
      $("submit-msg").textContent = `refused: ${e.message}`;
    }
  });
}

wire();
boot();
