// The console page: follows /api/stream (server-sent events), draws the curves and panels, sends commands.
"use strict";
const $ = id => document.getElementById(id);
const rows = {};          // run -> compact metrics rows
let current = null, detailSource = null, lastState = null, demoKey = "", renderShown = null, mode = "run";

// --- token: from the URL fragment (#token=...), kept for this tab -------------------------------------------
(function initToken() {
  const m = location.hash.match(/token=([^&]+)/);
  if (m) sessionStorage.setItem("dexteachToken", decodeURIComponent(m[1]));
  $("token").value = sessionStorage.getItem("dexteachToken") || "";
  if (!$("token").value) $("tokenbox").hidden = false;
  $("token").addEventListener("change", () => sessionStorage.setItem("dexteachToken", $("token").value.trim()));
})();

function feedback(text, ok) {
  const f = $("feedback");
  f.textContent = text;
  f.className = "feedback " + (ok ? "ok" : "err");
}

async function post(url, fields, file) {
  const body = new FormData();
  body.append("run", current);
  for (const [k, v] of Object.entries(fields || {})) body.append(k, v);
  if (file) body.append("file", file);
  const token = $("token").value.trim();
  try {
    const resp = await fetch(url, {method: "POST", body, headers: {"X-Dexteach-Token": token}});
    const data = await resp.json();
    if (!resp.ok) {
      if (resp.status === 403) $("tokenbox").hidden = false;
      feedback("refused: " + data.error, false);
      return null;
    }
    return data;
  } catch (e) {
    feedback("the console server does not answer: " + e, false);
    return null;
  }
}

document.querySelectorAll("button[data-cmd]").forEach(b => b.addEventListener("click", async () => {
  const data = await post("/api/command", {cmd: b.dataset.cmd});
  if (data) feedback(data.merged ? `"${data.sent}" is already on its way: pressed again, it is applied once`
    : `sent "${data.sent}"; the trainer applies it at its next iteration (watch the events)`, true);
}));
$("adddemo").addEventListener("click", async () => {
  if (!$("demofile").value) return feedback("no demo file in this folder", false);
  const data = await post("/api/command", {cmd: "add-demos", file: $("demofile").value});
  if (data) feedback(`checked ${$("demofile").value} and sent add-demos`, true);
});
$("uploadbtn").addEventListener("click", async () => {
  const f = $("upload").files[0];
  if (!f) return feedback("choose a file to upload first", false);
  const data = await post("/api/upload", {}, f);
  if (data) feedback(`uploaded and checked; saved as ${data.file}; sent add-demos`, true);
});
$("synth").addEventListener("click", async () => {
  const st = lastState && lastState.status;
  const data = await post("/api/synth", {subtask: st ? st.waiting_subtask : "", count: $("synthcount").value});
  if (data) feedback(data.text, true);
});

// --- drawing -------------------------------------------------------------------------------------------------
function markersOf(list) {
  const out = [];
  for (const r of list) for (const e of r.events || []) {
    if (["thresholds", "bc_skipped"].includes(e.event)) continue;
    out.push({x: e.iteration, kind: e.event, text: e.reason});
  }
  return out;
}

function curve(list, key) {
  return list.filter(r => "env_steps" in r).map(r => [r.iteration, r[key] === undefined ? null : r[key]]);
}

let drawPending = false;
function redraw() {
  if (drawPending) return;
  drawPending = true;
  requestAnimationFrame(() => {
    drawPending = false;
    drawDetail();
    if (mode === "experiment") drawGroups();
  });
}

function drawDetail() {
  const list = rows[current] || [];
  const mk = markersOf(list);
  drawChart($("c_norm"), {series: [{points: curve(list, "normalised_return"), label: "normalised return"}], markers: mk});
  const hl = lastState && lastState.threshold !== null && lastState.threshold !== undefined
    ? [{y: lastState.threshold, label: `r_thre^${lastState.subtask}`}] : [];
  const onRate = lastState && lastState.measure === "subtask_done_rate";  // the threshold is a share of episodes
  const succ = [{points: curve(list, "success_rate"), label: "success rate", color: "#2e9d4f"}];
  if (list.some(r => typeof r.subtask_done_rate === "number")) {
    succ.push({points: curve(list, "subtask_done_rate"), label: "first subtask completed", color: "#7a52c7"});
  }
  drawChart($("c_succ"), {series: succ, markers: mk, ylo: 0, yhi: 1, hlines: onRate ? hl : [], legend: succ.length > 1});
  drawChart($("c_ret"), {series: [{points: curve(list, "mean_episode_return"), label: "r̄"}], markers: mk,
    hlines: onRate ? [] : hl});
  const last = [...list].reverse().find(r => "env_steps" in r);
  if (last) {
    $("iteration").textContent = last.iteration;
    $("envsteps").textContent = last.env_steps.toLocaleString();
  }
}

function drawGroups() {
  const groups = {};
  for (const r of runsList) (groups[`${r.task} / ${r.method}`] ||= []).push(r);
  const box = $("groups");
  for (const [name, members] of Object.entries(groups)) {
    const id = "g_" + name.replace(/[^a-z0-9]/gi, "_");
    let div = document.getElementById(id);
    if (!div) {
      div = document.createElement("div");
      div.className = "group";
      div.id = id;
      div.innerHTML = `<h2></h2><svg></svg><div class="links"></div>`;
      div.querySelector("h2").textContent = name;
      box.appendChild(div);
    }
    const links = div.querySelector(".links");
    links.innerHTML = "";
    for (const r of members) {
      const a = document.createElement("span");
      a.className = "runlink" + (r.rel === current ? " sel" : "");
      a.textContent = `${r.rel} (seed ${r.seed})`;
      a.onclick = () => select(r.rel);
      links.appendChild(a);
    }
    drawChart(div.querySelector("svg"), {legend: true, series: members.map(r => ({
      label: `seed ${r.seed}`, points: curve(rows[r.rel] || [], "normalised_return")}))});
  }
}

function text(v, digits = 4) {
  return v === null || v === undefined ? "–" : (typeof v === "number" ? +v.toPrecision(digits) : String(v));
}

function eventRows(table, events, none) {
  const tb = table.querySelector("tbody");
  tb.innerHTML = events.length ? "" : `<tr><td></td><td class='kind'>–</td><td>${none}</td></tr>`;
  for (const e of events) {
    const tr = document.createElement("tr");
    tr.className = "k-" + e.event;
    for (const [v, cls] of [[e.iteration, ""], [e.event, "kind"], [e.reason, ""]]) {
      const td = document.createElement("td");
      td.textContent = v;
      if (cls) td.className = cls;
      tr.appendChild(td);
    }
    tb.appendChild(tr);
  }
}

function showState(s) {
  lastState = s;
  $("runname").textContent = `${s.task || "?"} · ${s.method || "?"} · ${s.run === "." ? rootName : s.run}`;
  $("total").textContent = s.total_iterations ? ` / ${s.total_iterations}` : "";
  let st = s.status.state, label = st;
  if (st === "training" && s.metrics_age_s > 120) { st = "stalled"; label = `no new metrics for ${Math.round(s.metrics_age_s)} s`; }
  if (st === "waiting") label = "waiting for demos";
  $("status").textContent = label;
  $("status").className = "badge " + st;
  // banner
  const banner = $("banner");
  banner.hidden = !(st === "waiting" || st === "paused");
  banner.className = "banner " + st;
  if (st === "waiting") {
    const i = s.status.waiting_subtask, name = (s.subtask === i && s.subtask_name) ? ` (${s.subtask_name})` : "";
    $("bannertext").innerHTML = "";
    $("bannertext").append(`The learner is waiting for demonstrations of subtask ${i}${name}: it has none for it. `,
      "Add a demo file or upload one above, record them here, or press \"Continue without demos\".");
    const have = s.waiting_states && (String(i) in s.waiting_states);
    $("synthbox").hidden = !have;
    if (!have) $("bannertext").append(" (The trainer saved no states for this subtask, so the synthetic teacher cannot start from them.)");
  } else if (st === "paused") {
    $("bannertext").textContent = "Paused by the teacher. Press Resume to go on.";
    $("synthbox").hidden = true;
  }
  $("jobtext").textContent = s.job ? `synthetic teacher: ${s.job.state}: ${s.job.text}` : "";
  // schedule
  const d = $("sched"), rows_ = [];
  const add = (k, v, bar, cls) => rows_.push([k, v, bar, cls]);
  add("method", s.method || "–");
  add("current subtask", s.subtask === null ? "– (this method has no subtasks)" :
    `${s.subtask}${s.subtask_name ? " (" + s.subtask_name + ")" : ""}${s.num_subtasks ? " of " + s.num_subtasks : ""}` +
    (s.subtask_since === null || s.subtask_since === undefined ? "" : `, since iteration ${s.subtask_since}`));
  add("r̄ (mean return, last N episodes)", s.r_bar === null ? "not yet: R_e does not hold N episodes" : text(s.r_bar));
  const lastSub = s.num_subtasks && s.subtask === s.num_subtasks - 1;
  const rate = s.measure === "subtask_done_rate";
  if (rate && !lastSub) add("episodes that completed the first subtask (last N)", s.value === null ? "not yet: R_e does not hold N episodes" : text(s.value));
  add(rate ? "r_thre of this subtask (share of episodes)" : "r_thre of this subtask",
    s.subtask === null ? "–" : lastSub ? "none: the last subtask runs to the iteration budget" : text(s.threshold),
    s.threshold > 0 && s.value !== null && s.value !== undefined ? Math.max(0, Math.min(1, s.value / s.threshold)) : null);
  const su = s.stuck;
  if (su.enabled && s.method === "ibc-rl" && !su.logged) {
    add("stuck window R_u", "not logged by this run's trainer (an older dexteach)");
  } else if (su.enabled && s.method === "ibc-rl") {
    add("stuck window R_u", `${su.filled} of M=${su.window} values of r̄; no improvement for ${su.since_best} iteration(s)` +
      ` (replay fires when R_u is full and its oldest value is still the best)`,
      su.window > 1 ? su.since_best / (su.window - 1) : 0, "ru");
    add("best r̄ in R_u", text(su.best));
  } else {
    add("stuck window R_u", "off for this run");
  }
  if (s.thresholds) add("all thresholds r_thre^i", s.thresholds.map((t, i) => `${i}: ${text(t)}`).join(", "));
  add("status", s.status.text);
  if (s.trainer) add("trainer", s.trainer.text);
  if (s.heartbeat && s.heartbeat.age_s !== undefined) add("trainer heartbeat", `${s.heartbeat.age_s} s ago`);
  if (s.metrics_age_s !== null) add("last metrics line", `${s.metrics_age_s} s ago`);
  d.innerHTML = "";
  for (const [k, v, bar, cls] of rows_) {
    const dt = document.createElement("dt"), dd = document.createElement("dd");
    dt.textContent = k;
    dd.textContent = v;
    if (bar !== null && bar !== undefined) {
      const b = document.createElement("div");
      b.className = "bar " + (cls || "");
      b.innerHTML = "<div></div>";
      b.firstChild.style.width = `${(100 * bar).toFixed(0)}%`;
      dd.appendChild(b);
    }
    d.append(dt, dd);
  }
  // events: the schedule's and the teacher's commands in two lists, so a burst of presses hides no switch
  eventRows($("events"), s.events, "no events yet");
  eventRows($("commands"), s.commands || [], "no teacher commands yet");
  // which buttons mean something for this method
  const noDemos = s.method === "ppo", noSubtasks = s.method !== "ibc-rl";
  for (const [cmd, off, why] of [["replay", noDemos, "ppo uses no demos"], ["next-subtask", noSubtasks,
    "only ibc-rl has subtasks"], ["continue", noDemos, "ppo never waits for demos"]]) {
    const b = document.querySelector(`button[data-cmd="${cmd}"]`);
    b.disabled = off;
    b.dataset.why = off ? why : "";
  }
  const done = st === "finished" || st === "stopped";
  document.querySelectorAll("button[data-cmd], #adddemo, #uploadbtn, #synth").forEach(b => { if (done) b.disabled = true; });
  if (!done) document.querySelectorAll("button[data-cmd='pause'], button[data-cmd='resume'], #adddemo, #uploadbtn, #synth")
    .forEach(b => b.disabled = false);
  $("methodnote").textContent = st === "stopped" ? `${s.status.text}. There is nothing to steer; ` +
    "`dexteach train --resume RUN_DIR` continues it." :
    done ? "This run has finished: there is no trainer to steer (train --resume continues it)." :
    noDemos ? "This is a ppo run: it uses no demos, so only pause and resume act on it." :
    noSubtasks ? "This is a warm-start run: BC once, then PPO; no subtasks." : "";
  // demo choices in the folder
  const sel = $("demofile"), want = s.folder_demos.join("|");
  if (sel.dataset.key !== want) {
    sel.dataset.key = want;
    sel.innerHTML = "";
    for (const f of s.folder_demos) sel.append(new Option(f, f));
    if (!s.folder_demos.length) sel.append(new Option("(no .h5/.hdf5/.npz here)", ""));
  }
  // robot
  const r = s.render || {};
  if (r.iteration !== undefined && r.state === "ok" && renderShown !== `${s.run}:${r.iteration}`) {
    renderShown = `${s.run}:${r.iteration}`;
    $("robotimg").src = `/api/render.png?run=${encodeURIComponent(s.run)}&it=${r.iteration}`;
    $("robotimg").hidden = false;
  }
  $("robotcap").textContent = r.iteration === undefined ? r.state :
    `Checkpoint of iteration ${r.iteration}: ${r.envs} envs (one per row) acting with the policy's mean action; ` +
    `frames at steps ${r.steps.join(", ")} of one episode, left to right. A new picture comes with each checkpoint ` +
    "that is far enough ahead." + (r.state === "ok" ? "" : r.state === "rendering" ? " (Rendering a newer one now.)" :
    ` (${r.state})`);
  // demos
  const key = s.run + "|" + s.demo_paths.join("|");
  if (key !== demoKey) { demoKey = key; loadDemos(s.run); }
  redraw();
}

async function loadDemos(run) {
  const data = await (await fetch(`/api/demos?run=${encodeURIComponent(run)}`)).json();
  const box = $("demotables");
  box.innerHTML = "";
  let total = 0;
  for (const f of data.files) {
    const h = document.createElement("h3");
    h.textContent = f.error ? `${f.file}: cannot read (${f.error})` :
      `${f.file}: ${f.demos} demo(s)` + (f.success === null ? "" : `, ${Math.round(100 * f.success)}% end in success`);
    box.appendChild(h);
    if (f.error) continue;
    total += f.demos;
    const t = document.createElement("table");
    t.innerHTML = "<thead><tr><th>subtask</th><th>demos</th><th>length (steps): mean [min, max]</th>" +
      "<th>return: mean [min, max]</th></tr></thead>";
    const tb = document.createElement("tbody");
    for (const s of f.subtasks) {
      const tr = document.createElement("tr");
      const st = x => x ? `${text(x.mean, 3)} [${text(x.min, 3)}, ${text(x.max, 3)}]` : "–";
      for (const v of [`${s.subtask} (${s.name})`, s.count, st(s.length), st(s.return)]) {
        const td = document.createElement("td");
        td.textContent = v;
        tr.appendChild(td);
      }
      tb.appendChild(tr);
    }
    t.appendChild(tb);
    box.appendChild(t);
    if (f.pca) {
      const img = document.createElement("img");
      img.className = "pca";
      img.alt = "Fig. 4: first principal component of each demo's actions, raw and filtered";
      img.src = `/api/pca.png?run=${encodeURIComponent(run)}&i=${f.index}`;
      box.appendChild(img);
    }
  }
  $("demostotal").dataset.count = String(total);
  $("demostotal").textContent = data.files.length ?
    `The learner's demos D: ${total} demo(s) in ${data.files.length} file(s) (added files count once the trainer applied add-demos).` :
    "This run has no demonstrations (ppo, or none given yet).";
}

// --- streams -------------------------------------------------------------------------------------------------
let runsList = [], rootName = "";
function onRows(ev) {
  const msg = JSON.parse(ev.data);
  (rows[msg.run] ||= []).push(...msg.rows);
  redraw();
}
function onReset(ev) { rows[JSON.parse(ev.data).run] = []; }

function select(rel) {
  current = rel;
  renderShown = null;
  demoKey = "";
  if (detailSource) detailSource.close();
  if (mode === "run") rows[rel] = [];
  const src = new EventSource(`/api/stream?run=${encodeURIComponent(rel)}`);
  if (mode === "run") { src.addEventListener("rows", onRows); src.addEventListener("reset", onReset); }
  src.addEventListener("state", ev => showState(JSON.parse(ev.data)));
  src.onopen = () => $("live").className = "live on";
  src.onerror = () => $("live").className = "live";
  detailSource = src;
  redraw();
}

async function start() {
  const info = await (await fetch("/api/runs")).json();
  mode = info.mode;
  rootName = info.root;
  runsList = info.runs;
  if (mode === "experiment") {
    $("experiment").hidden = false;
    const all = new EventSource("/api/stream?run=*");
    all.addEventListener("rows", onRows);
    all.addEventListener("reset", onReset);
    all.addEventListener("runs", ev => { runsList = JSON.parse(ev.data); redraw(); });
  }
  if (runsList.length) select(runsList[0].rel);
}
window.addEventListener("resize", redraw);
start();
