// dronecoach teach: the page. Talks to the API with the session token from its own URL.
"use strict";
const TOKEN = new URLSearchParams(location.search).get("token") || "";
const ACTION_KEYS = { up: "r", down: "f", right: "d", left: "a", forward: "w", back: "s",
  turn_right: "e", turn_left: "q", stop: "x" };
const EVAL_KEYS = { very_bad: "1", bad: "2", well: "3", perfect: "4" };
const LABELS = { turn_right: "turn right", turn_left: "turn left", very_bad: "very bad" };
const KEY_TO_COMMAND = {};
for (const [c, k] of Object.entries({ ...ACTION_KEYS, ...EVAL_KEYS })) KEY_TO_COMMAND[k] = c;
const SPEEDS = (v) => Math.round(10 * Math.pow(10, (v - 20) / 40 + Math.log10(2))) / 10; // 0..100 -> ~0.3..200 steps/s
let state = null;
let dictionary = null;

async function api(path, options = {}) {
  const headers = { "X-Dronecoach-Token": TOKEN, ...(options.headers || {}) };
  let body = options.body;
  if (options.json !== undefined) {
    headers["Content-Type"] = "application/json";
    body = JSON.stringify(options.json);
  }
  const res = await fetch(path, { method: options.method || (body ? "POST" : "GET"), headers, body });
  const data = await res.json().catch(() => ({ detail: res.statusText }));
  if (!res.ok) throw new Error(data.detail || res.statusText);
  return data;
}

function label(c) { return LABELS[c] || c; }

// ---- live updates ----------------------------------------------------------------------------
function connect() {
  const pill = document.getElementById("connection");
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${location.host}/api/live?token=${encodeURIComponent(TOKEN)}`);
  ws.onopen = () => { pill.textContent = "live"; pill.className = "pill ok"; };
  ws.onmessage = (ev) => render(JSON.parse(ev.data));
  ws.onclose = () => {
    pill.textContent = "reconnecting…"; pill.className = "pill bad";
    setTimeout(connect, 1000);
  };
}

function render(s) {
  state = s;
  const banner = document.getElementById("error");
  banner.hidden = !s.error;
  banner.textContent = s.error
    ? `The learner stopped: ${s.error}. Advice is no longer taken; the session is saved up to its last complete episode — end it with Ctrl-C.`
    : "";
  // A session that takes one kind of advice (teach --advice) shows only that kind's buttons.
  for (const [id, other] of [["actions", "evaluations"], ["evaluations", "actions"]]) {
    const box = document.getElementById(id);
    box.hidden = box.previousElementSibling.hidden = s.advice_taken === other;
  }
  document.getElementById("s-episode").textContent = s.episode;
  document.getElementById("s-step").textContent = s.step;
  document.getElementById("s-return").textContent = s.return.toFixed(1);
  document.getElementById("s-heading").textContent = s.heading ?? "–";
  document.getElementById("s-altitude").textContent = s.altitude == null ? "–" : `${s.altitude.toFixed(2)} m`;
  document.getElementById("s-last").textContent = s.last_action
    ? `${label(s.last_action)} → ${s.last_outcome} (${s.last_reward})` : "–";
  document.getElementById("pause").textContent = s.paused ? "Resume (space)" : "Pause (space)";
  document.getElementById("speed-value").textContent = `${s.speed} steps/s`;
  const slider = document.getElementById("speed");
  if (document.activeElement !== slider) slider.value = Math.max(0, Math.min(100, 20 + 40 * Math.log10(s.speed / 2)));
  drawArena(s);
  drawCurve(s);
  drawQ(s);
  drawLog(s.advice, document.getElementById("log"));
}

// ---- drawing -------------------------------------------------------------------------------
function drawArena(s) {
  const cv = document.getElementById("arena"), g = cv.getContext("2d"), a = s.arena;
  const cell = Math.min(cv.width / a.width, cv.height / a.height);
  const X = (x) => x * cell, Y = (y) => cv.height - y * cell;
  g.clearRect(0, 0, cv.width, cv.height);
  g.strokeStyle = "#e2e8f0";
  for (let i = 0; i <= a.width; i++) { g.beginPath(); g.moveTo(X(i), Y(0)); g.lineTo(X(i), Y(a.height)); g.stroke(); }
  for (let j = 0; j <= a.height; j++) { g.beginPath(); g.moveTo(X(0), Y(j)); g.lineTo(X(a.width), Y(j)); g.stroke(); }
  g.fillStyle = "#bbf7d0"; g.fillRect(X(a.target[0]), Y(a.target[1] + 1), cell, cell);
  g.fillStyle = "#166534"; g.font = `${cell * 0.3}px sans-serif`; g.fillText("EXIT", X(a.target[0]) + cell * 0.12, Y(a.target[1]) - cell * 0.4);
  g.fillStyle = "#e0e7ff"; g.fillRect(X(a.start[0]), Y(a.start[1] + 1), cell, cell);
  g.fillStyle = "#475569";
  for (const [px, py] of a.pillars) { g.beginPath(); g.arc(X(px + 0.5), Y(py + 0.5), cell * 0.4, 0, 2 * Math.PI); g.fill(); }
  // Walls and furniture: a wall fills its cell; furniture is a square shaded by its top, hanging
  // pieces bluish, with its heights in metres written on it (e.g. "0-1").
  for (const o of a.obstacles || []) {
    if (o.kind === "wall") { g.fillStyle = "#334155"; g.fillRect(X(o.x), Y(o.y + 1), cell, cell); continue; }
    g.fillStyle = o.bottom > 0 ? "#bfdbfe" : ["#fde68a", "#fdba74", "#d97706"][Math.min(2, Math.round(o.top) - 1)];
    g.fillRect(X(o.x + 0.1), Y(o.y + 0.9), cell * 0.8, cell * 0.8);
    g.fillStyle = "#1e293b"; g.font = `${cell * 0.26}px sans-serif`;
    g.fillText(`${o.bottom}-${o.top}`, X(o.x + 0.17), Y(o.y + 0.4));
  }
  g.fillStyle = "#475569";
  g.strokeStyle = "#334155"; g.lineWidth = 3; g.strokeRect(1.5, Y(a.height) + 1.5, X(a.width) - 3, a.height * cell - 3);
  g.lineWidth = 1;
  if (s.trail && s.trail.length) {
    g.strokeStyle = "#f97316aa"; g.lineWidth = 2; g.beginPath();
    s.trail.forEach(([x, y], i) => (i ? g.lineTo(X(x), Y(y)) : g.moveTo(X(x), Y(y))));
    g.stroke(); g.lineWidth = 1;
  }
  if (!s.position) return;
  const [x, y] = s.position;
  const angle = { N: 0, E: Math.PI / 2, S: Math.PI, W: -Math.PI / 2 }[s.heading] ?? 0;
  g.save(); g.translate(X(x), Y(y)); g.rotate(angle);
  g.fillStyle = "#dc2626"; g.beginPath();
  g.moveTo(0, -cell * 0.38); g.lineTo(cell * 0.26, cell * 0.28); g.lineTo(0, cell * 0.14); g.lineTo(-cell * 0.26, cell * 0.28);
  g.closePath(); g.fill(); g.restore();
  if ((a.obstacles || []).length && s.altitude != null) {
    g.fillStyle = "#0f172a"; g.font = `${cell * 0.3}px sans-serif`;
    g.fillText(`${Number(s.altitude).toFixed(1)} m`, X(x) + cell * 0.3, Y(y) - cell * 0.3);
  }
}

function drawCurve(s) {
  const cv = document.getElementById("curve"), g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  const series = [];
  if (s.baseline) {
    const colors = { autonomous: "#60a5fa", policy_shaping: "#fb923c", reward_shaping: "#4ade80", policy_and_reward_shaping: "#f87171" };
    for (const [name, ys] of Object.entries(s.baseline)) series.push({ name: name.replaceAll("_", " "), ys, color: colors[name] || "#999", width: 1 });
  }
  series.push({ name: "you (taught)", ys: s.curve, color: "#111", width: 2.5, dots: true });
  const all = series.flatMap((d) => d.ys);
  const n = Math.max(2, ...series.map((d) => d.ys.length));
  const lo = Math.min(0, ...all), hi = Math.max(10, ...all);
  const L = 44, B = 22, W = cv.width - L - 8, H = cv.height - B - 8;
  const X = (i) => L + (W * i) / (n - 1), Y = (v) => 8 + H - (H * (v - lo)) / (hi - lo || 1);
  g.strokeStyle = "#cbd5e1"; g.strokeRect(L, 8, W, H);
  g.fillStyle = "#475569"; g.font = "11px sans-serif";
  g.fillText(hi.toFixed(0), 2, 16); g.fillText(lo.toFixed(0), 2, 8 + H); g.fillText("episode", L + W / 2 - 20, cv.height - 4);
  series.forEach((d, k) => {
    g.strokeStyle = d.color; g.fillStyle = d.color; g.lineWidth = d.width; g.beginPath();
    d.ys.forEach((v, i) => (i ? g.lineTo(X(i), Y(v)) : g.moveTo(X(i), Y(v))));
    g.stroke();
    if (d.dots) d.ys.forEach((v, i) => { g.beginPath(); g.arc(X(i), Y(v), 3, 0, 7); g.fill(); });
    g.fillText(d.name, L + W - 150, 8 + H - 8 - 13 * (series.length - 1 - k)); // legend, lower right
  });
  g.lineWidth = 1;
  if (!s.curve.length) { g.fillStyle = "#64748b"; g.fillText("no episode finished yet", L + W / 2 - 50, 8 + H / 2); }
}

function drawQ(s) {
  const body = document.querySelector("#qtable tbody");
  const max = Math.max(1e-9, ...s.q.map(Math.abs));
  body.innerHTML = "";
  s.actions.forEach((a, i) => {
    const tr = document.createElement("tr");
    if (s.greedy_actions.includes(a) && s.greedy_actions.length < s.actions.length) tr.className = "greedy";
    const v = s.q[i];
    tr.innerHTML = `<td>${label(a)}</td><td class="v">${v.toFixed(2)}</td><td><div class="bar${v < 0 ? " neg" : ""}"></div></td>`;
    tr.querySelector(".bar").style.width = `${(100 * Math.abs(v)) / max}%`;
    body.appendChild(tr);
  });
  const cap = document.querySelector("#qtable caption") || document.getElementById("qtable").createCaption();
  cap.textContent = `greedy: ${s.greedy_actions.length === s.actions.length ? "any (all equal)" : s.greedy_actions.map(label).join(", ")}`;
}

function drawLog(rows, list) {
  list.innerHTML = "";
  for (const r of [...rows].reverse()) {
    const li = document.createElement("li");
    li.className = r.status;
    const what = r.command ? label(r.command) : "—";
    const heard = r.heard != null ? ` heard “${r.heard}”` : "";
    const conf = r.confidence != null ? ` (${(100 * r.confidence).toFixed(0)} %)` : "";
    const where = r.step != null ? ` at episode ${r.episode} step ${r.step}` : "";
    li.textContent = `${r.source}:${heard} ${what}${conf} — ${r.status}${where}${r.reason ? ": " + r.reason : ""}`;
    list.appendChild(li);
  }
}

// ---- advice ------------------------------------------------------------------------------------
async function advise(command, source) {
  const btn = document.querySelector(`[data-command="${command}"]`);
  if (btn) { btn.classList.add("flash"); setTimeout(() => btn.classList.remove("flash"), 250); }
  try {
    const r = await api("/api/advice", { json: { command, source } });
    if (!r.applied) showHeard(`${label(command)}: not applied — ${r.reason}`, "rejected");
  } catch (e) { showHeard(`error: ${e.message}`, "rejected"); }
}

function showHeard(text, cls) {
  const el = document.getElementById("heard");
  el.textContent = text; el.className = `heard ${cls || ""}`;
}

function buildButtons() {
  const make = (parent, commands, keys) => {
    for (const c of commands) {
      const b = document.createElement("button");
      b.dataset.command = c;
      b.innerHTML = `${label(c)} <kbd>${keys[c].toUpperCase()}</kbd>`;
      b.addEventListener("click", () => advise(c, "button"));
      parent.appendChild(b);
    }
  };
  make(document.getElementById("actions"), Object.keys(ACTION_KEYS), ACTION_KEYS);
  make(document.getElementById("evaluations"), Object.keys(EVAL_KEYS), EVAL_KEYS);
}

// ---- microphone: push-to-talk, 16 kHz mono WAV ------------------------------------------------
class Mic {
  // The microphone is opened only while the button or key is held, and closed on release.
  async start() {
    this.chunks = [];
    this.stream = await navigator.mediaDevices.getUserMedia({ audio: {
      channelCount: 1, echoCancellation: false, noiseSuppression: false, autoGainControl: false } });
    this.ctx = new AudioContext({ sampleRate: 16000 });
    await this.ctx.audioWorklet.addModule("/static/recorder.js");
    this.source = this.ctx.createMediaStreamSource(this.stream);
    this.node = new AudioWorkletNode(this.ctx, "capture");
    this.node.port.onmessage = (e) => this.chunks.push(e.data);
    this.source.connect(this.node);
    this.node.connect(this.ctx.destination); // the processor outputs silence; this keeps it pulled
  }
  async stop() {
    await new Promise((r) => setTimeout(r, 60));
    this.stream.getTracks().forEach((t) => t.stop());
    const rate = this.ctx.sampleRate;
    await this.ctx.close();
    const n = this.chunks.reduce((k, c) => k + c.length, 0);
    const pcm = new Float32Array(n);
    let off = 0;
    for (const c of this.chunks) { pcm.set(c, off); off += c.length; }
    return wav(pcm, rate);
  }
}

function wav(samples, rate) {
  const buf = new ArrayBuffer(44 + samples.length * 2), v = new DataView(buf);
  const str = (o, s) => [...s].forEach((ch, i) => v.setUint8(o + i, ch.charCodeAt(0)));
  str(0, "RIFF"); v.setUint32(4, 36 + samples.length * 2, true); str(8, "WAVE");
  str(12, "fmt "); v.setUint32(16, 16, true); v.setUint16(20, 1, true); v.setUint16(22, 1, true);
  v.setUint32(24, rate, true); v.setUint32(28, rate * 2, true); v.setUint16(32, 2, true); v.setUint16(34, 16, true);
  str(36, "data"); v.setUint32(40, samples.length * 2, true);
  samples.forEach((x, i) => v.setInt16(44 + 2 * i, Math.max(-1, Math.min(1, x)) * 0x7fff, true));
  return new Blob([buf], { type: "audio/wav" });
}

// One push-to-talk control (button + T key) calling `done(wavBlob)` on release.
function pushToTalk(button, isActive, done) {
  let mic = null, starting = null;
  const down = async () => {
    if (mic || button.disabled) return;
    mic = new Mic(); button.classList.add("live");
    starting = mic.start().catch((e) => { showHeard(`microphone: ${e.message}`, "rejected"); mic = null; button.classList.remove("live"); });
    await starting;
  };
  const up = async () => {
    if (!mic) return;
    const m = mic; await starting; mic = null; button.classList.remove("live");
    if (!m.ctx) return;
    done(await m.stop());
  };
  button.addEventListener("pointerdown", down);
  button.addEventListener("pointerup", up);
  button.addEventListener("pointerleave", up);
  document.addEventListener("keydown", (e) => { if (e.key === "t" && !e.repeat && isActive() && !typing(e)) { e.preventDefault(); down(); } });
  document.addEventListener("keyup", (e) => { if (e.key === "t" && isActive()) up(); });
}

function typing(e) { return ["INPUT", "SELECT", "TEXTAREA"].includes(e.target.tagName) && e.target.type !== "range"; }

async function sendSpeech(blob) {
  const lang = document.getElementById("lang").value;
  showHeard("listening…");
  try {
    const r = await api(`/api/speech?lang=${encodeURIComponent(lang)}`, { body: blob, headers: { "Content-Type": "audio/wav" } });
    const conf = `confidence ${(100 * r.confidence).toFixed(0)} %`;
    if (r.command && r.applied) showHeard(`heard “${r.text}” → ${label(r.command)} (${conf})`, "accepted");
    else if (r.command) showHeard(`heard “${r.text}” → ${label(r.command)} (${conf}), not applied: ${r.reason}`, "rejected");
    else showHeard(`heard “${r.text}” — rejected: ${r.reason}`, "rejected");
  } catch (e) { showHeard(`error: ${e.message}`, "rejected"); }
}

// ---- the browser route (Web Speech API; audio goes to the browser vendor) --------------------
function browserSpeech() {
  const SR = window.SpeechRecognition || window.webkitSpeechRecognition;
  if (!SR) return; // no such recogniser here: the offline push-to-talk only
  document.getElementById("browser-speech").hidden = false;
  const button = document.getElementById("bsr");
  const listen = () => {
    const lang = document.getElementById("lang").value;
    const r = new SR();
    r.lang = lang === "es" ? "es-ES" : lang === "en" ? "en-US" : lang;
    r.interimResults = false; r.maxAlternatives = 1;
    r.onresult = (e) => sendHypothesis(e.results[0][0].transcript, lang);
    r.onerror = (e) => showHeard(`browser speech: ${e.error}`, "rejected");
    showHeard("listening (browser speech)…");
    r.start();
  };
  button.addEventListener("click", listen);
  document.addEventListener("keydown", (e) => { if (e.key === "b" && !e.repeat && activeTab() === "teach" && !typing(e)) { e.preventDefault(); listen(); } });
}

async function sendHypothesis(text, lang) {
  try {
    const r = await api("/api/hypothesis", { json: { text, lang } });
    const conf = `match ${(100 * r.confidence).toFixed(0)} %`;
    if (r.command && r.applied) showHeard(`browser heard “${r.text}” → ${label(r.command)} (${conf})`, "accepted");
    else if (r.command) showHeard(`browser heard “${r.text}” → ${label(r.command)} (${conf}), not applied: ${r.reason}`, "rejected");
    else showHeard(`browser heard “${r.text}” — rejected: ${r.reason}`, "rejected");
  } catch (e) { showHeard(`error: ${e.message}`, "rejected"); }
}

// ---- recording tab ---------------------------------------------------------------------------
const rec = { queue: [], index: 0 };

function startRecording() {
  const lang = document.getElementById("rec-lang").value;
  const takes = Math.max(1, parseInt(document.getElementById("rec-takes").value, 10) || 1);
  const wanted = document.getElementById("rec-commands").value.split(/[\s,]+/).filter(Boolean);
  const commands = dictionary.commands.filter((c) => !wanted.length || wanted.includes(c));
  rec.queue = [];
  for (let t = 0; t < takes; t++) for (const c of commands) rec.queue.push({ lang, command: c, take: t });
  rec.index = 0;
  document.getElementById("rec-ptt").disabled = document.getElementById("rec-skip").disabled = !rec.queue.length;
  prompt();
}

function prompt() {
  const el = document.getElementById("rec-prompt");
  if (rec.index >= rec.queue.length) {
    el.textContent = rec.queue.length ? "Done: every prompt recorded." : "No command matches.";
    document.getElementById("rec-ptt").disabled = document.getElementById("rec-skip").disabled = true;
    return;
  }
  const p = rec.queue[rec.index];
  const phrases = dictionary.phrases[p.lang][p.command];
  el.textContent = `Say “${phrases[p.take % phrases.length]}” (${label(p.command)}) — ${rec.index + 1} of ${rec.queue.length}`;
  el.dataset.command = p.command;
}

async function saveTake(blob) {
  const p = rec.queue[rec.index];
  if (!p) return;
  const status = document.getElementById("rec-status");
  try {
    const r = await api(`/api/record?lang=${encodeURIComponent(p.lang)}&command=${encodeURIComponent(p.command)}`,
      { body: blob, headers: { "Content-Type": "audio/wav" } });
    status.textContent = `saved ${r.saved} (${r.seconds} s)`; status.className = "heard accepted";
    const li = document.createElement("li"); li.textContent = r.saved; li.className = "applied";
    document.getElementById("rec-log").prepend(li);
    rec.index++; prompt();
  } catch (e) { status.textContent = `not saved: ${e.message} — try again`; status.className = "heard rejected"; }
}

// ---- wiring ----------------------------------------------------------------------------------
function activeTab() { return document.querySelector(".panel.active").id; }

async function main() {
  buildButtons();
  document.querySelectorAll(".tab").forEach((t) => t.addEventListener("click", () => {
    document.querySelectorAll(".tab, .panel").forEach((x) => x.classList.remove("active"));
    t.classList.add("active"); document.getElementById(t.dataset.tab).classList.add("active");
  }));
  const control = (json) => api("/api/control", { json }).catch((e) => showHeard(`error: ${e.message}`, "rejected"));
  document.getElementById("pause").addEventListener("click", () => control({ action: state && state.paused ? "resume" : "pause" }));
  document.getElementById("step").addEventListener("click", () => control({ action: "step" }));
  document.getElementById("reset").addEventListener("click", () => control({ action: "reset" }));
  const speed = document.getElementById("speed");
  speed.addEventListener("input", () => { document.getElementById("speed-value").textContent = `${SPEEDS(speed.value)} steps/s`; });
  speed.addEventListener("change", () => control({ speed: SPEEDS(speed.value) }));
  document.addEventListener("keydown", (e) => {
    if (activeTab() !== "teach" || typing(e) || e.ctrlKey || e.metaKey || e.altKey || e.repeat) return;
    if (e.key === " ") { e.preventDefault(); control({ action: state && state.paused ? "resume" : "pause" }); }
    else if (e.key === "n") control({ action: "step" });
    else if (KEY_TO_COMMAND[e.key]) advise(KEY_TO_COMMAND[e.key], "key");
  });
  pushToTalk(document.getElementById("ptt"), () => activeTab() === "teach", sendSpeech);
  pushToTalk(document.getElementById("rec-ptt"), () => activeTab() === "record", saveTake);
  browserSpeech();
  document.getElementById("rec-start").addEventListener("click", startRecording);
  document.getElementById("rec-skip").addEventListener("click", () => { rec.index++; prompt(); });
  try {
    dictionary = await api("/api/dictionary");
    for (const id of ["lang", "rec-lang"]) {
      const sel = document.getElementById(id);
      for (const lg of dictionary.languages) sel.add(new Option(lg, lg, lg === dictionary.lang, lg === dictionary.lang));
    }
    document.getElementById("rec-takes").value = dictionary.takes;
    render(await api("/api/state"));
  } catch (e) {
    showHeard(`cannot reach the session: ${e.message} (open the URL the command printed, with its token)`, "rejected");
    return;
  }
  connect();
}

main();
