// The fleet table: one row a robot, sortable by a click on a header, filtered as you type.
"use strict";
const KEY_PARAMS = ["wheel_diameter", "wheelbase", "steering_offset", "laser_yaw"];
let rows = [], sortKey = "robot", sortDesc = false;

function rowOf(r) {
  const st = r.status || {}, cal = r.in_force || {}, last = r.last_result, drift = r.drift;
  const params = cal.parameters || {};
  const shown = Object.keys(params).filter(k => KEY_PARAMS.includes(k));
  return {
    robot: r.robot, alive: r.alive ? "yes" : "no",
    state: (st.state || "?") + (st.armed ? " (armed)" : ""),
    in_force: cal.id || "", when: cal.created || "",
    params: shown.map(k => k + "=" + human(k, params[k])).join(" "),
    result: last ? (last.accepted ? "accepted " : "rejected ") + last.id : "",
    reasons: last && !last.accepted ? (last.reasons || []).join("; ") : "",
    accepted: last ? last.accepted : null,
    drift: drift && !drift.applied ? (drift.drifted || []).join(", ") : "",
    watch: ((st.watch || {}).last || {}).verdict || "",
    alerts: r.alerts.map(a => a.kind).join(" "), alertList: r.alerts,
  };
}

function draw() {
  const q = document.getElementById("filter").value.trim().toLowerCase();
  const shown = rows.filter(r => !q || [r.robot, r.state, r.in_force, r.result, r.reasons,
    r.drift, r.watch, r.alerts].join(" ").toLowerCase().includes(q));
  shown.sort((a, b) => {
    const x = String(a[sortKey]), y = String(b[sortKey]);
    return (x < y ? -1 : x > y ? 1 : 0) * (sortDesc ? -1 : 1);
  });
  const body = document.querySelector("#fleet tbody");
  body.replaceChildren(...shown.map(r => el("tr", { "data-robot": r.robot },
    el("td", {}, el("a", { href: "/robots/" + encodeURIComponent(r.robot) }, r.robot)),
    el("td", { class: r.alive === "yes" ? "ok" : "bad" }, r.alive),
    el("td", {}, r.state), el("td", {}, r.in_force),
    el("td", { title: r.when }, ago(r.when)), el("td", {}, r.params),
    el("td", { class: r.accepted === false ? "bad" : "ok" }, r.result,
      r.reasons ? el("div", { class: "muted" }, r.reasons) : ""),
    el("td", { class: r.drift ? "warn" : "muted" }, r.drift || r.watch),
    el("td", {}, ...r.alertList.map(a => el("span", { class: "tag " + a.kind }, a.kind))))));
  document.getElementById("robot-count").textContent = shown.length + " of " + rows.length;
  for (const th of document.querySelectorAll("#fleet th")) {
    th.classList.toggle("sorted", th.dataset.key === sortKey);
    th.classList.toggle("desc", th.dataset.key === sortKey && sortDesc);
  }
}

async function refresh() {
  const data = await getJSON("/api/robots");
  rows = data.robots.map(rowOf);
  const alerts = data.robots.flatMap(r => r.alerts);
  renderAlerts(document.getElementById("alerts"), alerts, true);
  document.getElementById("alert-count").textContent = alerts.length;
  draw();
}

for (const th of document.querySelectorAll("#fleet th")) {
  th.addEventListener("click", () => {
    sortDesc = th.dataset.key === sortKey ? !sortDesc : false;
    sortKey = th.dataset.key;
    draw();
  });
}
document.getElementById("filter").addEventListener("input", draw);
poll(refresh);
