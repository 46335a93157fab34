// The dashboard page: one WebSocket (/ws) of live frames, commands through POST /api/command.
import { RobotView } from './robot3d.js';

const $ = (id) => document.getElementById(id);
const fmt = (v, digits = 2) => (typeof v === 'number' && isFinite(v) ? v.toFixed(digits) : '–');
const esc = (s) => String(s ?? '').replace(/[&<>"]/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' }[c]));

let role = 'viewer';
let requestId = 1;
const history = new Map(); // joint -> [{t, position, commanded}]
const HISTORY_S = 10;
const basePath = [];
const seenEvents = new Map(); // seq -> event
let robotView = null;
let lastPreviewSeq = new Map();

async function whoami() {
  try {
    const response = await fetch('/api/session');
    if (response.ok) role = (await response.json()).role;
  } catch (_) { /* offline: stays viewer */ }
  $('role').textContent = role;
  document.body.classList.toggle('viewer', role !== 'supervisor');
}

async function command(body) {
  const request = {
    header: { seq: requestId, stamp_us: Date.now() * 1000, version: { major: 1, minor: 1 } },
    client_id: 'dashboard',
    request_id: requestId++,
    command: body,
  };
  const result = $('command-result');
  try {
    const response = await fetch('/api/command', {
      method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(request),
    });
    const reply = await response.json();
    if (!response.ok) {
      result.textContent = `${body.type}: refused (${response.status}): ${reply.message}`;
      result.className = 'command-result refused';
    } else if (reply.outcome.status === 'accepted') {
      result.textContent = `${body.type}: accepted`;
      result.className = 'command-result';
    } else {
      result.textContent = `${body.type}: rejected (${reply.outcome.code}): ${reply.outcome.reason}`;
      result.className = 'command-result refused';
    }
  } catch (error) {
    result.textContent = `${body.type}: failed: ${error}`;
    result.className = 'command-result refused';
  }
}

function rows(tbody, items, cells) {
  tbody.innerHTML = items.map((item) => '<tr>' + cells(item).map((c) => `<td>${c}</td>`).join('') + '</tr>').join('');
}

function updateHeader(frame) {
  const status = frame.status;
  if (!status) return;
  $('robot-id').textContent = status.robot_id;
  const mode = $('mode');
  mode.textContent = status.mode;
  mode.className = 'badge ' + status.mode;
  $('pilot').textContent = status.pilot ?? 'none';
  rows($('watchdogs').tBodies[0], status.watchdogs, (w) => [
    esc(w.stream), `<span class="state-${esc(w.state)}">${esc(w.state)}</span>`,
    fmt(w.age_ms, 0), fmt(w.rate_hz, 0), w.rejected]);
  rows($('latency').tBodies[0], status.latency, (l) => [esc(l.stage), fmt(l.p50_us, 0), fmt(l.p99_us, 0), fmt(l.max_us, 0)]);
  rows($('cameras').tBodies[0], status.cameras ?? [], (c) => [
    esc(c.name) + (c.running ? '' : ` <span class="state-lost" title="${esc(c.error ?? '')}">stopped</span>`),
    fmt(c.fps, 0), fmt(c.encode_ms, 1), c.published, c.dropped, c.errors]);
  rows($('audio').tBodies[0], status.audio ? [status.audio] : [], (a) => [
    'operator/audio', a.received, a.lost, a.concealed, a.fec, a.late, a.dropped,
    a.rejected + a.decode_errors, a.buffer_depth]);
  rows($('buses').tBodies[0], status.buses, (b) => [esc(b.name), fmt(b.cycle_hz, 0), b.transactions, b.timeouts, b.checksum_errors, b.retries]);
  $('faults').innerHTML = status.faults.length
    ? status.faults.map((f) => `<li class="level-warn">${esc(f.code)} ${esc(f.source ?? '')}: ${esc(f.message)}</li>`).join('')
    : '<li class="small">none</li>';
}

function updateJoints(frame) {
  const state = frame.joint_state;
  if (!state) return;
  const now = performance.now() / 1000;
  const select = $('joint-select');
  if (select.options.length === 0) {
    for (const joint of state.joints) select.add(new Option(joint.name, joint.name));
    const elbow = state.joints.find((j) => j.name.includes('elbow'));
    if (elbow) select.value = elbow.name;
  }
  for (const joint of state.joints) {
    let series = history.get(joint.name);
    if (!series) history.set(joint.name, (series = []));
    series.push({ t: now, position: joint.position, commanded: joint.commanded });
    while (series.length && series[0].t < now - HISTORY_S) series.shift();
  }
  rows($('servos').tBodies[0], state.joints, (j) => [
    esc(j.name), fmt(j.position, 3), fmt(j.commanded, 3), fmt(j.temperature_c, 1), fmt(j.effort, 2), 'n/a',
    esc(j.health.join(' '))]);
  drawJointPlot(select.value, now);
  if (robotView) robotView.setJoints(state.joints);
}

function drawJointPlot(name, now) {
  const canvas = $('joint-plot');
  const ctx = canvas.getContext('2d');
  const series = history.get(name) ?? [];
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (series.length < 2) return;
  let lo = Infinity, hi = -Infinity;
  for (const s of series) { lo = Math.min(lo, s.position, s.commanded); hi = Math.max(hi, s.position, s.commanded); }
  if (hi - lo < 0.05) { const mid = (hi + lo) / 2; lo = mid - 0.025; hi = mid + 0.025; }
  const x = (t) => ((t - (now - HISTORY_S)) / HISTORY_S) * canvas.width;
  const y = (v) => canvas.height - 10 - ((v - lo) / (hi - lo)) * (canvas.height - 20);
  ctx.strokeStyle = '#2b333d';
  ctx.beginPath(); ctx.moveTo(0, y((lo + hi) / 2)); ctx.lineTo(canvas.width, y((lo + hi) / 2)); ctx.stroke();
  for (const [key, color, dash] of [['commanded', '#ffb74d', [5, 4]], ['position', '#4fc3f7', []]]) {
    ctx.strokeStyle = color; ctx.lineWidth = 2; ctx.setLineDash(dash);
    ctx.beginPath();
    series.forEach((s, i) => (i ? ctx.lineTo(x(s.t), y(s[key])) : ctx.moveTo(x(s.t), y(s[key]))));
    ctx.stroke();
  }
  ctx.setLineDash([]);
  ctx.fillStyle = '#8a96a3';
  ctx.fillText(`${fmt(hi, 3)} rad`, 4, 12);
  ctx.fillText(`${fmt(lo, 3)} rad`, 4, canvas.height - 2);
}

function updatePressure(frame) {
  const p = frame.pressure;
  if (!p) return;
  const fingers = ['thumb', 'index', 'middle', 'ring', 'pinky'];
  const pads = [...p.left.map((pad, i) => ['L ' + fingers[i], pad]), ...p.right.map((pad, i) => ['R ' + fingers[i], pad])];
  $('pressure').innerHTML = pads.map(([name, pad]) =>
    `<span>${name}</span><div class="bar"><div style="width:${Math.min(100, pad.grams / 10)}%"></div></div><span>${fmt(pad.grams, 0)} g</span>`).join('');
}

function updateIk(frame) {
  const ik = frame.ik;
  if (!ik) return;
  const stages = ['tight', 'relaxed', 'best effort'];
  rows($('ik').tBodies[0], [['left', ik.left], ['right', ik.right]], ([arm, s]) => [
    arm, s.active ? stages[s.stage] ?? s.stage : 'idle', fmt(s.position_error_m * 1000, 1), fmt(s.orientation_error_rad * 57.2958, 1),
    fmt(s.solve_time_us, 0), [s.limited && 'jump-limited', s.clamped && 'clamped'].filter(Boolean).join(' ')]);
}

function updateBase(frame) {
  const base = frame.base;
  if (!base) return;
  const last = basePath[basePath.length - 1];
  if (!last || Math.hypot(last.x - base.x_m, last.y - base.y_m) > 0.005) basePath.push({ x: base.x_m, y: base.y_m });
  if (basePath.length > 2000) basePath.shift();
  $('base-velocity').textContent = `x ${fmt(base.x_m)} m  y ${fmt(base.y_m)} m  θ ${fmt(base.theta_rad)} rad · ${fmt(base.linear_mps)} m/s ${fmt(base.angular_radps)} rad/s · ${base.mode}`;
  const canvas = $('base-plot');
  const ctx = canvas.getContext('2d');
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  let span = 1;
  for (const p of basePath) span = Math.max(span, Math.abs(p.x) * 1.2, Math.abs(p.y) * 1.2);
  const sx = (v) => canvas.width / 2 - (v / span) * (canvas.width / 2);   // y left → screen left
  const sy = (v) => canvas.height / 2 - (v / span) * (canvas.height / 2); // x forward → screen up
  ctx.strokeStyle = '#2b333d';
  ctx.strokeRect(sx(1), sy(1), sx(-1) - sx(1), sy(-1) - sy(1));
  ctx.strokeStyle = '#81c784'; ctx.lineWidth = 2;
  ctx.beginPath();
  basePath.forEach((p, i) => (i ? ctx.lineTo(sx(p.y), sy(p.x)) : ctx.moveTo(sx(p.y), sy(p.x))));
  ctx.stroke();
  const [px, py] = [sx(base.y_m), sy(base.x_m)];
  ctx.fillStyle = '#fff';
  ctx.beginPath(); ctx.arc(px, py, 4, 0, 2 * Math.PI); ctx.fill();
  ctx.strokeStyle = '#fff';
  ctx.beginPath(); ctx.moveTo(px, py); ctx.lineTo(px - 14 * Math.sin(base.theta_rad), py - 14 * Math.cos(base.theta_rad)); ctx.stroke();
  ctx.fillStyle = '#8a96a3'; ctx.fillText(`±${fmt(span, 1)} m`, 4, 12);
}

function updateEvents(frame) {
  for (const event of frame.events) seenEvents.set(event.header.seq, event);
  const list = [...seenEvents.values()].sort((a, b) => b.header.seq - a.header.seq).slice(0, 200);
  if (seenEvents.size > 400) for (const key of [...seenEvents.keys()].sort((a, b) => a - b).slice(0, 200)) seenEvents.delete(key);
  rows($('events').tBodies[0], list, (e) => [
    new Date(e.header.stamp_us / 1000).toLocaleTimeString(), `<span class="level-${esc(e.level)}">${esc(e.level)}</span>`,
    esc(e.source), esc(e.message)]);
}

function updateClients(frame) {
  rows($('operators').tBodies[0], frame.operators, (o) => [esc(o.client), o.alive ? 'yes' : 'no', o.pilot ? 'pilot' : '', esc(o.role ?? '')]);
  const d = frame.dashboard;
  $('dashboard-counters').textContent = `dashboard: ${d.clients} browser(s) at ${d.rate_hz} Hz · dropped frames ${d.dropped_frames} · malformed ${d.malformed_messages} · wrong tokens ${d.wrong_tokens} · rate-limited ${d.rate_limited}`;
}

function updatePreviews(frame) {
  const box = $('previews');
  if (!frame.previews.length) return;
  const overlays = new Map((frame.grasps ?? []).map((overlay) => [overlay.camera, overlay]));
  for (const preview of frame.previews) {
    let img = document.getElementById('preview-' + preview.camera);
    if (!img) {
      if (!lastPreviewSeq.size) box.innerHTML = '';
      const figure = document.createElement('figure');
      figure.className = 'preview';
      img = document.createElement('img');
      img.id = 'preview-' + preview.camera;
      img.alt = preview.camera;
      const canvas = document.createElement('canvas');
      canvas.id = 'grasps-' + preview.camera;
      canvas.className = 'grasps';
      const caption = document.createElement('figcaption');
      caption.id = 'grasp-caption-' + preview.camera;
      caption.className = 'small';
      figure.append(img, canvas, caption);
      box.append(figure);
    }
    if (lastPreviewSeq.get(preview.camera) !== preview.seq) {
      lastPreviewSeq.set(preview.camera, preview.seq);
      img.src = `/api/preview/${encodeURIComponent(preview.camera)}?seq=${preview.seq}`;
      img.title = `${preview.camera} ${preview.width}×${preview.height} #${preview.seq}`;
    }
    drawGrasps(preview, overlays.get(preview.camera));
  }
}

// Grasps older than this (against the preview's capture time) are not drawn.
const GRASP_STALE_MS = 2000;

// The detector's rectangles over the preview: the depth image's pixels scaled to the preview's
// (a depth registered with the left view, as the pattern camera's and a ZED's are). The jaws
// (the edges across the closing direction) are thick; the best grasp is green, the others amber.
function drawGrasps(preview, overlay) {
  const canvas = document.getElementById('grasps-' + preview.camera);
  const caption = document.getElementById('grasp-caption-' + preview.camera);
  if (canvas.width !== preview.width || canvas.height !== preview.height) {
    canvas.width = preview.width;
    canvas.height = preview.height;
  }
  const ctx = canvas.getContext('2d');
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  canvas.dataset.drawn = '0';
  if (!overlay) {
    caption.textContent = '';
    return;
  }
  const lagMs = (preview.stamp_us - overlay.frame_stamp_us) / 1000;
  if (lagMs > GRASP_STALE_MS) {
    caption.textContent = `grasps: none in the last ${(GRASP_STALE_MS / 1000).toFixed(0)} s (newest from depth #${overlay.frame_seq}, ${(lagMs / 1000).toFixed(1)} s old)`;
    return;
  }
  const sx = preview.width / overlay.image[0];
  const sy = preview.height / overlay.image[1];
  overlay.grasps.forEach((grasp, index) => {
    const p = grasp.corners.map(([x, y]) => [x * sx, y * sy]);
    ctx.strokeStyle = index === 0 ? 'rgb(0, 255, 0)' : 'rgba(255, 176, 0, 0.9)';
    ctx.lineWidth = 1;
    ctx.beginPath();
    ctx.moveTo(p[0][0], p[0][1]);
    for (const corner of [p[1], p[2], p[3], p[0]]) ctx.lineTo(corner[0], corner[1]);
    ctx.stroke();
    ctx.lineWidth = 3;
    ctx.beginPath();
    ctx.moveTo(p[1][0], p[1][1]); ctx.lineTo(p[2][0], p[2][1]);
    ctx.moveTo(p[3][0], p[3][1]); ctx.lineTo(p[0][0], p[0][1]);
    ctx.stroke();
  });
  canvas.dataset.drawn = String(overlay.grasps.length);
  const best = overlay.grasps[0];
  caption.textContent = overlay.found
    ? `grasps: ${overlay.found} found · best quality ${best.quality.toFixed(2)} · ${overlay.inference_ms.toFixed(1)} ms · depth #${overlay.frame_seq}`
    : `grasps: none found · ${overlay.inference_ms.toFixed(1)} ms · depth #${overlay.frame_seq}`;
}

let recordingsKey = null;
let recordingsFetched = 0;

function formatBytes(bytes) {
  if (bytes >= 1e9) return `${(bytes / 1e9).toFixed(2)} GB`;
  if (bytes >= 1e6) return `${(bytes / 1e6).toFixed(1)} MB`;
  if (bytes >= 1e3) return `${(bytes / 1e3).toFixed(1)} kB`;
  return `${bytes} B`;
}

async function refreshRecordings() {
  const body = $('recording-files').querySelector('tbody');
  try {
    const response = await fetch('/api/recordings');
    const list = await response.json();
    if (!response.ok) {
      body.innerHTML = `<tr><td colspan="3" class="small">${esc(list.message || response.status)}</td></tr>`;
      return;
    }
    body.innerHTML = list.recordings.length ? '' : '<tr><td colspan="3" class="small">no recordings yet</td></tr>';
    for (const file of list.recordings) {
      const row = document.createElement('tr');
      const when = file.modified_unix_ms ? new Date(file.modified_unix_ms).toLocaleString() : '–';
      const name = file.active
        ? `${esc(file.name)} <span class="small">(recording)</span>`
        : `<a href="/api/recordings/${encodeURIComponent(file.name)}" download>${esc(file.name)}</a>`;
      row.innerHTML = `<td>${name}</td><td>${formatBytes(file.size_bytes)}</td><td class="small">${esc(when)}</td>`;
      body.append(row);
    }
  } catch (error) {
    body.innerHTML = `<tr><td colspan="3" class="small">cannot list recordings: ${esc(String(error))}</td></tr>`;
  }
}

function updateRecorder(frame) {
  const recorder = frame.status && frame.status.recorder;
  if (!frame.recorder || !recorder) {
    $('recordings').innerHTML = '<span class="small">no recorder</span>';
    return;
  }
  const state = recorder.file ? `recording into <b>${esc(recorder.file)}</b>` : 'not recording';
  $('recordings').innerHTML = `<span class="small">${state} · ${recorder.received} samples, ${recorder.dropped} dropped · ${recorder.finished} finished, ${recorder.refused} refused requests</span>`;
  $('record-start').disabled = Boolean(recorder.file);
  $('record-stop').disabled = !recorder.file;
  // The file list follows the recorder: at once when a recording starts or finishes, else
  // every 10 s (sizes grow while recording).
  const key = `${recorder.file}|${recorder.finished}`;
  const now = Date.now();
  if (key !== recordingsKey || now - recordingsFetched > 10000) {
    recordingsKey = key;
    recordingsFetched = now;
    refreshRecordings();
  }
}

function onFrame(frame) {
  if (frame.type !== 'live') return;
  $('frame-seq').textContent = frame.seq;
  updateHeader(frame);
  updateJoints(frame);
  updatePressure(frame);
  updateIk(frame);
  updateBase(frame);
  updateEvents(frame);
  updateClients(frame);
  updatePreviews(frame);
  updateRecorder(frame);
}

function connect() {
  const socket = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`);
  socket.onopen = () => { $('link').textContent = 'live'; };
  socket.onmessage = (message) => { try { onFrame(JSON.parse(message.data)); } catch (error) { console.error(error); } };
  socket.onclose = () => { $('link').textContent = 'reconnecting…'; setTimeout(connect, 1000); };
}

async function start() {
  await whoami();
  $('estop').onclick = () => command({ type: 'e_stop' });
  $('release').onclick = () => command({ type: 'release' });
  $('record-start').onclick = () => {
    const name = $('record-name').value.trim();
    command(name ? { type: 'start_recording', name } : { type: 'start_recording' });
  };
  $('record-stop').onclick = () => command({ type: 'stop_recording' });
  for (const button of document.querySelectorAll('[data-command]')) button.onclick = () => command(JSON.parse(button.dataset.command));
  try {
    const urdf = await (await fetch('/api/urdf')).text();
    robotView = new RobotView($('robot3d'), urdf);
  } catch (error) {
    $('robot3d-note').textContent = `3D view unavailable: ${error}`;
  }
  connect();
}

start();
