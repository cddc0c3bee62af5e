// The operator page: polls /status, keeps one card per robot and one live view per camera,
// and posts a robot's e-stop. Plain DOM, no framework and nothing fetched from elsewhere,
// so the page works offline on the gateway; text only ever goes in through textContent.
"use strict";

const POLL_MS = 500;  // 2 Hz: faster than people read, a small load on the daemon
const RETRY_MS = 2000;  // a live view that failed (503: too many viewers) is tried again

const robotCards = new Map();
const cameraCards = new Map();
let signer = null;  // an OperatorSigner (signing.js) while the operator's key is held
let goalFor = null;  // the robot whose goal the next click on a camera view sets

function el(tag, attrs = {}, text = "") {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs)) node.setAttribute(key, value);
  if (text) node.textContent = text;
  return node;
}

function number(value, digits, unit) {
  return value === null || value === undefined ? "-" : `${value.toFixed(digits)}${unit}`;
}

function field(dl, name) {
  dl.append(el("dt", {}, name));
  const dd = el("dd", { "data-field": name }, "-");
  dl.append(dd);
  return dd;
}

function robotCard(rid) {
  const card = el("article", { class: "card robot", "data-robot": rid });
  const title = el("h3", {}, rid);
  const badge = el("span", { class: "badge" }, "?");
  title.append(badge);
  const dl = el("dl");
  const fields = {};
  for (const name of ["stopped", "lease", "goal", "camera", "fps", "frame→cmd", "unacked", "robot"]) {
    fields[name] = field(dl, name);
  }
  const stops = el("ol", { class: "stops" });
  const button = el("button", { class: "estop", type: "button" }, "E-STOP");
  const note = el("p", { class: "note", role: "status" });
  button.addEventListener("click", () => estop(rid, note));
  const signed = el("div", { class: "signed", hidden: "" });
  const release = el("button", { class: "release", type: "button" }, "release e-stop");
  const goal = el("button", { class: "goal", type: "button" }, "goal");
  release.addEventListener("click", () => sendSigned(rid, note, signer.sign(rid, "clear"), "e-stop release"));
  goal.addEventListener("click", () => {
    goalFor = rid;
    note.textContent = "click the floor in a camera's view";
  });
  signed.append(release, goal);
  const refused = el("p", { class: "note" });
  card.append(title, dl, el("p", { class: "note" }, "last stops, newest first"), stops, button, signed, note, refused);
  document.getElementById("robots").append(card);
  return { card, badge, fields, stops, signed, release, note, refused };
}

function leaseText(lease) {
  if (!lease) return "no lease (one gateway)";
  const holder = lease.held ? "this gateway" : lease.holder ? `session ${lease.holder}` : "none";
  return `${lease.state || "-"}, holder ${holder}`;
}

function showRobot(rid, r) {
  if (!robotCards.has(rid)) robotCards.set(rid, robotCard(rid));
  const { card, badge, fields, stops, signed, release, refused } = robotCards.get(rid);
  const state = r.estop ? "estop" : r.stopped ? "stopped" : "driving";
  card.dataset.state = state;
  badge.className = `badge ${state}`;
  badge.textContent = state;
  fields.stopped.textContent = r.stopped || "-";
  fields.lease.textContent = leaseText(r.lease);
  const last = r.goal?.waypoints?.at(-1);
  fields.goal.textContent = last ? `(${last[0].toFixed(2)}, ${last[1].toFixed(2)}) on ${r.goal.camera}` : "none";
  fields.camera.textContent = r.camera || "-";
  fields.fps.textContent = number(r.camera_fps, 1, "");
  const f2c = r.frame_to_command_ms;
  fields["frame→cmd"].textContent = f2c ? `p50 ${f2c.p50.toFixed(1)} / p99 ${f2c.p99.toFixed(1)} ms` : "-";
  fields.unacked.textContent = number(r.unacked_ms, 0, " ms");
  fields.robot.textContent = `${r.robot_state || "no status"}${r.link_connected ? "" : ", link down"}`;
  stops.replaceChildren(
    ...(r.recent_stops || []).map((s) => el("li", {}, `${s.reason} (${s.age_s.toFixed(0)} s ago)`)),
  );
  signed.hidden = signer === null;
  release.disabled = !r.estop;
  const counts = Object.entries(r.operator_rejected || {});
  refused.textContent = counts.length ? `operator messages refused: ${counts.map(([k, n]) => `${k} ${n}`).join(", ")}` : "";
}

async function sendSigned(rid, note, framing, what) {
  note.textContent = `signing ${what}...`;
  try {
    const answer = await fetch(`/robots/${encodeURIComponent(rid)}/operator`, {
      method: "POST",
      headers: { "Content-Type": "application/octet-stream" },
      body: await framing,
    });
    note.textContent = answer.ok ? `${what} sent for verification` : `${what} refused: ${answer.status} ${await answer.text()}`;
  } catch (error) {
    note.textContent = `${what} not sent: ${error}`;
  }
}

async function clickGoal(camera, img, event) {
  if (goalFor === null || signer === null) return;
  const rid = goalFor;
  goalFor = null;
  const { note } = robotCards.get(rid);
  const box = img.getBoundingClientRect();
  const u = ((event.clientX - box.left) * img.naturalWidth) / box.width;
  const v = ((event.clientY - box.top) * img.naturalHeight) / box.height;
  const answer = await fetch(`/live/${encodeURIComponent(camera)}/floor?u=${u}&v=${v}`);
  if (!answer.ok) {
    note.textContent = `no floor there: ${await answer.text()}`;
    return;
  }
  const p = await answer.json();
  await sendSigned(rid, note, signer.goal(rid, camera, p.x, p.y), `goal (${p.x.toFixed(2)}, ${p.y.toFixed(2)}) on ${camera}`);
}

function cameraCard(name) {
  const card = el("article", { class: "card camera", "data-camera": name });
  const title = el("h3", {}, name);
  const badge = el("span", { class: "badge" }, "?");
  const fps = el("span", { class: "note" });
  title.append(badge, fps);
  const img = el("img", { alt: `live view of ${name}` });
  const stream = `/live/${encodeURIComponent(name)}/stream.mjpg`;
  img.addEventListener("load", () => { card.dataset.frame = `${img.naturalWidth}x${img.naturalHeight}`; });
  img.addEventListener("error", () => setTimeout(() => { img.src = `${stream}?retry=${Date.now()}`; }, RETRY_MS));
  img.src = stream;
  img.addEventListener("click", (event) => clickGoal(name, img, event));
  card.append(title, img);
  document.getElementById("cameras").append(card);
  return { badge, fps };
}

function showCamera(name, c) {
  if (!cameraCards.has(name)) cameraCards.set(name, cameraCard(name));
  const { badge, fps } = cameraCards.get(name);
  const state = !c.connected ? "not_open" : c.fps > 0 ? "streaming" : "no_frames";
  badge.className = `badge ${state}`;
  badge.textContent = state;
  fps.textContent = `${c.fps.toFixed(1)} fps, ${c.drops} dropped`;
}

async function estop(rid, note) {
  note.textContent = "sending e-stop...";
  try {
    const answer = await fetch(`/robots/${encodeURIComponent(rid)}/estop`, { method: "POST" });
    note.textContent = answer.ok ? `e-stop latched at ${new Date().toLocaleTimeString()}` : `e-stop refused: ${answer.status}`;
  } catch (error) {
    note.textContent = `e-stop not sent: ${error}`;
  }
}

async function poll() {
  const summary = document.getElementById("summary");
  try {
    const s = await (await fetch("/status", { cache: "no-store" })).json();
    document.getElementById("gateway").textContent = s.gateway || "gateway";
    const bundle = s.bundle.ok ? `bundle ${(s.bundle.sha256 || "").slice(0, 12)}` : `bundle refused: ${s.bundle.error}`;
    summary.textContent = `${s.ready ? "ready" : "not ready"}; ${bundle}; up ${s.uptime_s.toFixed(0)} s`;
    for (const [rid, r] of Object.entries(s.robots)) showRobot(rid, r);
    for (const [name, c] of Object.entries(s.cameras)) showCamera(name, c);
    document.body.dataset.polled = String(Number(document.body.dataset.polled || 0) + 1);
  } catch (error) {
    summary.textContent = `status: ${error}`;
  }
  setTimeout(poll, POLL_MS);
}

function keyForm() {
  const form = document.getElementById("key-form");
  const input = document.getElementById("operator-key");
  const hold = document.getElementById("hold-key");
  const forget = document.getElementById("forget-key");
  const note = document.getElementById("key-note");
  if (!window.isSecureContext || !window.crypto?.subtle) {
    input.disabled = true;
    note.textContent = "signing needs https or http on 127.0.0.1 / localhost: e-stop only";
    return;
  }
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    try {
      signer = await OperatorSigner.fromHex(input.value);
      note.textContent = "key held in this tab: e-stop release and goals";
      forget.hidden = false;
      hold.hidden = true;
      input.hidden = true;
    } catch (error) {
      note.textContent = `${error.message}`;
    }
    input.value = "";
  });
  forget.addEventListener("click", () => {
    signer = null;
    goalFor = null;
    forget.hidden = true;
    hold.hidden = false;
    input.hidden = false;
    note.textContent = "no key: e-stop only";
  });
}

keyForm();
poll();
