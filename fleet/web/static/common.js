// Shared helpers of the fleet pages: fetching JSON, units for people, small DOM helpers.
"use strict";
const UNITS = JSON.parse(document.getElementById("units").textContent);
const POLL_MS = 2000;

// A laser's parameter (front.laser_yaw, robots with [lasers]) has its base name's unit.
function unitOf(name) { return UNITS[name] || UNITS[name.split(".").pop()] || [1e3, "mm"]; }

function human(name, value, digits = 2) {
  if (typeof value !== "number") return "";
  const [factor, unit] = unitOf(name);
  return (value * factor).toFixed(digits) + (unit ? " " + unit : "");
}

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") node.className = v; else node.setAttribute(k, v);
  }
  for (const c of children) node.append(c instanceof Node ? c : String(c ?? ""));
  return node;
}

function ago(iso) {
  if (!iso) return "";
  const s = Math.max(0, (Date.now() - Date.parse(iso)) / 1000);
  if (isNaN(s)) return "";
  for (const [size, unit] of [[86400, "d"], [3600, "h"], [60, "min"]]) {
    if (s >= size) return Math.round(s / size) + " " + unit + " ago";
  }
  return Math.round(s) + " s ago";
}

async function getJSON(url) {
  const r = await fetch(url, { cache: "no-store" });
  if (!r.ok) throw new Error(url + ": HTTP " + r.status);
  return r.json();
}

function renderAlerts(list, alerts, withRobot) {
  list.replaceChildren(...alerts.map(a => el("li", { class: a.kind, "data-kind": a.kind },
    withRobot ? el("a", { href: "/robots/" + encodeURIComponent(a.robot) }, a.robot) : "",
    withRobot ? ": " : "", a.kind + " — " + a.message,
    a.since ? el("span", { class: "muted" }, " (" + ago(a.since) + ")") : "")));
}

function stamp() {
  document.getElementById("updated").textContent = "updated " + new Date().toLocaleTimeString();
}

function poll(fn) {
  const run = () => fn().then(stamp).catch(e => {
    document.getElementById("updated").textContent = "update failed: " + e.message;
  }).finally(() => setTimeout(run, POLL_MS));
  run();
}
