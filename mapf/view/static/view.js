// mapf view: draws the grid and the curves on plain canvases from the /ws pushes (no libraries).
"use strict";

const CURVES = [
  ["completion", "completion"], ["reward_per_agent", "reward per agent"],
  ["epsilon", "ε"], ["env_steps_per_s", "env-steps/s"], ["updates_per_s", "updates/s"],
];
const TEAM_COLORS = ["#1f77b4", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf"];
const COLOR = { bg: "#fafafa", open: "#9ecae1", covered: "#3182bd", wall: "#555",
                agent: "#f28e2b", committed: "#2ca02c" };

const view = { points: [], zeroShot: [], frames: {}, env: null, media: [], updates: 0,
               framesDrawn: 0 };
window.mapfView = view;  // for tests and the console

function bits(b64, n) {
  const raw = atob(b64), out = new Uint8Array(n);
  for (let i = 0; i < n; i++) out[i] = (raw.charCodeAt(i >> 3) >> (7 - (i & 7))) & 1;
  return out;
}

function drawGrid() {
  const f = view.frames[view.env];
  const cv = document.getElementById("grid"), g = cv.getContext("2d");
  g.fillStyle = COLOR.bg;
  g.fillRect(0, 0, cv.width, cv.height);
  if (!f) return;
  const cells = f.height * f.width, cp = Math.max(1, Math.floor(480 / Math.max(f.height, f.width)));
  cv.width = f.width * cp;
  cv.height = f.height * cp;
  g.fillStyle = COLOR.bg;
  g.fillRect(0, 0, cv.width, cv.height);
  const goals = bits(f.goals, cells), covered = bits(f.covered, cells);
  const walls = bits(f.obstacles, cells), committed = bits(f.committed, f.agents.length);
  for (let i = 0; i < cells; i++) {
    if (!goals[i] && !walls[i]) continue;
    g.fillStyle = walls[i] ? COLOR.wall : covered[i] ? COLOR.covered : COLOR.open;
    g.fillRect((i % f.width) * cp, Math.floor(i / f.width) * cp, cp, cp);
  }
  const inset = cp >= 4 ? Math.max(1, Math.floor(cp / 5)) : 0;
  f.agents.forEach((cell, a) => {
    g.fillStyle = committed[a] ? COLOR.committed : COLOR.agent;
    g.fillRect((cell % f.width) * cp + inset, Math.floor(cell / f.width) * cp + inset,
               cp - 2 * inset, cp - 2 * inset);
  });
  const moving = f.agents.length - committed.reduce((s, c) => s + c, 0);
  const info = document.getElementById("frame-info");
  info.className = "";
  info.textContent = `env ${f.env} · episode ${f.episode} · step ${f.step} · ` +
    `${f.height}×${f.width} · ${f.agents.length} agents (${moving} moving) · ` +
    `completion ${f.completion.toFixed(2)} · ε ${f.epsilon.toFixed(3)}`;
  view.framesDrawn++;
}

function fmt(v) {
  if (v === null || v === undefined) return "–";
  if (Number.isInteger(v)) return String(v);
  const a = Math.abs(v);
  return a >= 1000 ? v.toFixed(0) : a >= 10 ? v.toFixed(1) : v.toFixed(a >= 1 ? 2 : 3);
}

function plot(canvas, title, series) {
  const dpr = window.devicePixelRatio || 1, w = canvas.clientWidth, h = canvas.clientHeight;
  canvas.width = w * dpr;
  canvas.height = h * dpr;
  const g = canvas.getContext("2d");
  g.scale(dpr, dpr);
  g.clearRect(0, 0, w, h);
  const L = 46, R = 8, T = 18, B = 20;
  let xs = [], ys = [];
  series.forEach(s => s.pts.forEach(([x, y]) => { xs.push(x); ys.push(y); }));
  g.fillStyle = "#333";
  g.font = "12px system-ui";
  g.fillText(title, L, 12);
  if (!xs.length) { g.fillStyle = "#aaa"; g.fillText("no data yet", L, h / 2); return; }
  let [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  if (x1 === x0) x1 = x0 + 1;
  if (y1 === y0) { y0 -= 0.5; y1 += 0.5; }
  const X = x => L + (x - x0) / (x1 - x0) * (w - L - R);
  const Y = y => h - B - (y - y0) / (y1 - y0) * (h - T - B);
  g.strokeStyle = "#ccc";
  g.strokeRect(L, T, w - L - R, h - T - B);
  g.fillStyle = "#666";
  g.font = "10px system-ui";
  g.fillText(fmt(y1), 2, T + 8);
  g.fillText(fmt(y0), 2, h - B);
  g.fillText(`${fmt(x0)} s`, L, h - 6);
  g.fillText(`${fmt(x1)} s`, w - R - 40, h - 6);
  series.forEach(s => {
    g.strokeStyle = s.color;
    g.lineWidth = 1.5;
    g.beginPath();
    s.pts.forEach(([x, y], i) => (i ? g.lineTo(X(x), Y(y)) : g.moveTo(X(x), Y(y))));
    g.stroke();
    if (s.pts.length < 40) s.pts.forEach(([x, y]) => g.fillRect(X(x) - 1.5, Y(y) - 1.5, 3, 3));
  });
  const last = series.map(s => s.pts.length ? `${s.name} ${fmt(s.pts[s.pts.length - 1][1])}` : "");
  g.fillStyle = "#333";
  g.fillText(last.filter(Boolean).join("  "), L + 130, 12);
}

function smooth(pts, n) {  // a running mean over n points: episodes are noisy
  let sum = 0;
  return pts.map(([x, y], i) => {
    sum += y;
    if (i >= n) sum -= pts[i - n][1];
    return [x, sum / Math.min(i + 1, n)];
  });
}

function drawCurves() {
  const box = document.getElementById("curves");
  const teams = [...new Set(view.points.map(p => p.team))].sort();
  const charts = CURVES.map(([k, t]) => [k, t]);
  if (view.zeroShot.length) charts.push(["zero_shot", "zero-shot completion"]);
  charts.forEach(([key, title]) => {
    let cv = document.getElementById(`curve-${key}`);
    if (!cv) {
      const sec = document.createElement("section");
      cv = document.createElement("canvas");
      cv.id = `curve-${key}`;
      sec.appendChild(cv);
      box.appendChild(sec);
    }
    let series;
    if (key === "zero_shot") {
      const labels = [...new Set(view.zeroShot.map(z => z.label))];
      series = labels.map((l, i) => ({ name: l, color: TEAM_COLORS[i % TEAM_COLORS.length],
        pts: view.zeroShot.filter(z => z.label === l && z.wall_s !== null)
          .map(z => [z.wall_s, z.completion]) }));
    } else {
      series = teams.map((team, i) => {
        const pts = view.points.filter(p => p.team === team && p[key] !== null &&
                                            p.wall_s !== null).map(p => [p.wall_s, p[key]]);
        return { name: `team ${team}`, color: TEAM_COLORS[i % TEAM_COLORS.length],
                 pts: key === "completion" || key === "reward_per_agent" ? smooth(pts, 10) : pts };
      });
    }
    plot(cv, title, series);
  });
}

function drawServices(rows) {
  const body = document.getElementById("services");
  if (!rows.length) return;
  body.innerHTML = "";
  rows.forEach(r => {
    const tr = document.createElement("tr");
    tr.dataset.service = r.service;
    tr.dataset.serviceId = r.id;
    tr.dataset.alive = String(r.alive);
    const cells = [r.service, r.id, `${r.alive ? "up" : "gone"} ${r.for_s.toFixed(1)} s`,
      r.version ?? "–", r.main_name ? `${r.main_name} ${fmt(r.main)}` : "–",
      r.drops, r.rejected, r.seq_gaps];
    cells.forEach((c, i) => {
      const td = document.createElement("td");
      td.textContent = c;
      if (i === 2) td.className = "state";
      if (i >= 5 && r.grew.includes(["drops", "rejected", "seq_gaps"][i - 5])) td.className = "grew";
      tr.appendChild(td);
    });
    body.appendChild(tr);
  });
}

function drawMedia(media) {
  if (media.join() === view.media.join()) return;
  view.media = media;
  const sec = document.getElementById("media"), list = document.getElementById("media-list");
  sec.hidden = !media.length;
  list.innerHTML = "";
  media.forEach(m => {
    const fig = document.createElement("figure"), img = document.createElement("img");
    img.src = `/files/${m}`;
    img.alt = m;
    const cap = document.createElement("figcaption");
    cap.textContent = m;
    fig.append(img, cap);
    list.appendChild(fig);
  });
}

function onFrames(frames) {
  view.frames = frames;
  const sel = document.getElementById("env"), envs = Object.keys(frames).sort();
  if (sel.options.length !== envs.length) {
    sel.innerHTML = envs.map(e => `<option>${e}</option>`).join("");
  }
  if (!view.env || !frames[view.env]) view.env = envs[0];
  sel.value = view.env;
  drawGrid();
}

function onUpdate(m) {
  document.getElementById("run").textContent = m.run || "–";
  if (m.points_from < view.points.length) view.points.length = m.points_from;
  view.points.push(...m.points);
  view.zeroShot.push(...m.zero_shot);
  drawServices(m.services);
  if (m.points.length || m.zero_shot.length || !view.updates) drawCurves();
  drawMedia(m.media);
  view.updates++;
}

function connect() {
  const conn = document.getElementById("conn");
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.onopen = () => { conn.textContent = "live"; conn.className = ""; };
  ws.onmessage = ev => {
    const m = JSON.parse(ev.data);
    if (m.type === "frames") onFrames(m.frames); else if (m.type === "update") onUpdate(m);
  };
  ws.onclose = () => {
    conn.textContent = "disconnected: retrying";
    conn.className = "down";
    view.points = []; view.zeroShot = [];  // the server resends everything on reconnect
    setTimeout(connect, 1000);
  };
}

document.getElementById("env").onchange = e => { view.env = e.target.value; drawGrid(); };
window.addEventListener("resize", drawCurves);
connect();
