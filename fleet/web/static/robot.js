// One robot's page: alerts, the history table, per-parameter value/2-sigma plots, z-scores.
"use strict";
const ROBOT = document.getElementById("robot").dataset.robot;
const SVG = "http://www.w3.org/2000/svg";
const W = 360, H = 170, M = { l: 58, r: 10, t: 18, b: 26 };

function svg(tag, attrs = {}, text) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

function frame(title, xs, lo, hi, unit) {
  const x0 = Math.min(...xs), x1 = Math.max(...xs);
  const span = x1 > x0 ? x1 - x0 : 1, pad = (hi - lo) * 0.08 || Math.abs(hi) * 0.01 || 1;
  const ylo = lo - pad, yhi = hi + pad;
  const X = t => M.l + (xs.length > 1 ? (t - x0) / span : 0.5) * (W - M.l - M.r);
  const Y = v => H - M.b - (v - ylo) / (yhi - ylo) * (H - M.t - M.b);
  const root = svg("svg", { class: "plot", width: W, height: H, viewBox: `0 0 ${W} ${H}` });
  root.append(svg("text", { x: M.l, y: 12 }, title + (unit ? " [" + unit + "]" : "")),
    svg("line", { class: "axis", x1: M.l, y1: H - M.b, x2: W - M.r, y2: H - M.b }),
    svg("line", { class: "axis", x1: M.l, y1: M.t, x2: M.l, y2: H - M.b }));
  for (const v of [ylo + pad, (ylo + yhi) / 2, yhi - pad]) {
    root.append(svg("text", { x: 2, y: Y(v) + 4 }, String(Number(v.toPrecision(5)))));
  }
  const day = t => span < 2 * 86400e3 ? new Date(t).toISOString().slice(5, 16).replace("T", " ")
    : new Date(t).toISOString().slice(0, 10);
  root.append(svg("text", { x: X(x0), y: H - 8 }, day(x0)));
  if (xs.length > 1) root.append(svg("text", { x: X(x1), y: H - 8, "text-anchor": "end" }, day(x1)));
  return { root, X, Y };
}

function parameterPlot(name, entries) {
  const [factor, unit] = unitOf(name);
  const pts = entries.filter(e => typeof (e.parameters || {})[name] === "number" && e.created)
    .map(e => ({ t: Date.parse(e.created), v: e.parameters[name] * factor,
                 s: 2 * (((e.uncertainty || {})[name]) || 0) * factor, ok: e.accepted }));
  if (!pts.length) return null;
  const f = frame(name, pts.map(p => p.t), Math.min(...pts.map(p => p.v - p.s)),
                  Math.max(...pts.map(p => p.v + p.s)), unit);
  for (const p of pts) {
    const x = f.X(p.t), y = f.Y(p.v);
    f.root.append(svg("line", { class: "bar", x1: x, x2: x, y1: f.Y(p.v - p.s), y2: f.Y(p.v + p.s) }));
    if (p.ok) f.root.append(svg("circle", { class: "acc", cx: x, cy: y, r: 3.5 }));
    else f.root.append(svg("path", { class: "rej", d: `M${x - 4} ${y - 4}L${x + 4} ${y + 4}M${x - 4} ${y + 4}L${x + 4} ${y - 4}` }));
  }
  f.root.dataset.param = name;
  f.root.dataset.points = pts.length;
  return f.root;
}

function zSeries(robot, windows) {
  // z of each judged window (asked from the robot, when it answers) and of each drift event.
  const series = {};
  const add = (when, z) => {
    if (!when || !z || typeof z !== "object") return;
    for (const [k, v] of Object.entries(z)) {
      if (typeof v === "number") (series[k] = series[k] || []).push({ t: Date.parse(when), v });
    }
  };
  for (const w of windows) add(w.created, w.z);
  for (const d of robot.drifts || []) add(d.since, d.z);
  return series;
}

function zPlot(name, pts) {
  pts.sort((a, b) => a.t - b.t);
  const vs = pts.map(p => p.v);
  const f = frame("z " + name, pts.map(p => p.t), Math.min(-3, ...vs), Math.max(3, ...vs), "σ");
  for (const lim of [-3, 3]) {
    f.root.append(svg("line", { class: "thr", x1: M.l, x2: W - M.r, y1: f.Y(lim), y2: f.Y(lim) }));
  }
  f.root.append(svg("polyline", { class: "zline",
    points: pts.map(p => f.X(p.t) + "," + f.Y(p.v)).join(" ") }));
  for (const p of pts) f.root.append(svg("circle", { class: "acc", cx: f.X(p.t), cy: f.Y(p.v), r: 2.5 }));
  f.root.dataset.param = name;
  return f.root;
}

function historyTable(entries) {
  document.querySelector("#history tbody").replaceChildren(...entries.map(e => el("tr", {},
    el("td", {}, e.id), el("td", { title: e.created || "" }, e.created || ""),
    el("td", { class: e.accepted ? "ok" : "bad" }, e.accepted ? "accepted" : "rejected"),
    el("td", {}, e.trigger || ""), el("td", {}, (e.reasons || []).join("; ")),
    el("td", {}, Object.entries(e.parameters || {}).map(([k, v]) => k + "=" + human(k, v, 3))
      .join(" ")))));
}

let windows = [], polls = 0;

async function refresh() {
  const base = "/api/robots/" + encodeURIComponent(ROBOT);
  const [robot, cals] = await Promise.all([getJSON(base), getJSON(base + "/calibrations")]);
  if (polls++ % 5 === 0 && robot.alive) {  // the robot's own watch windows, every 10 s
    windows = await getJSON(base + "/watch?limit=100").then(w => w.windows).catch(() => windows);
  }
  const st = robot.status || {};
  document.getElementById("summary").textContent = (robot.alive ? "alive" : "offline") +
    " · " + (st.state || "?") + " · calibration in force " + ((robot.in_force || {}).id || "none") +
    " · last seen " + ago(robot.last_seen);
  renderAlerts(document.getElementById("alerts"), robot.alerts, false);
  const entries = cals.entries, oldestFirst = [...entries].reverse();
  historyTable(entries);
  const names = [...new Set(entries.flatMap(e => Object.keys(e.parameters || {})))];
  document.getElementById("plots").replaceChildren(
    ...names.map(n => parameterPlot(n, oldestFirst)).filter(Boolean));
  const z = zSeries(robot, windows);
  const zs = Object.entries(z).map(([k, pts]) => zPlot(k, pts));
  document.getElementById("zplot").replaceChildren(
    ...(zs.length ? zs : [el("p", { class: "muted" }, "no watch window reported yet")]));
}

for (const b of document.querySelectorAll("#actions button")) {
  b.addEventListener("click", async () => {
    const body = { action: b.dataset.action };
    if (body.action === "calibrate") body.seconds = 120;
    if (body.action === "apply") body.id = document.getElementById("apply-id").value;
    const r = await fetch("/api/robots/" + encodeURIComponent(ROBOT) + "/actions", {
      method: "POST", body: JSON.stringify(body), headers: {
        "content-type": "application/json",
        authorization: "Bearer " + document.getElementById("token").value } });
    document.getElementById("action-reply").textContent = JSON.stringify(await r.json(), null, 1);
  });
}
poll(refresh);
