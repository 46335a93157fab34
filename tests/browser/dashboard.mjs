// Real-browser test of the dashboard: headless Chromium driven over the DevTools protocol on a
// pipe (no npm packages). Usage: node dashboard.mjs URL VIEWER_TOKEN SUPERVISOR_TOKEN [SCREENSHOT.png]
// Exits 0 when every check passes; prints one line per check.
import { spawn } from 'node:child_process';
import { mkdtempSync, writeFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

const [url, viewer, supervisor, screenshot] = process.argv.slice(2);
const chromium = process.env.CHROMIUM ?? '/usr/bin/chromium';
const profile = mkdtempSync(join(tmpdir(), 'asha-chromium-'));
const browser = spawn(chromium, [
  '--headless', '--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
  '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run',
  '--disable-quic', `--user-data-dir=${profile}`, '--remote-debugging-pipe', '--window-size=1400,1800', 'about:blank',
], { stdio: ['ignore', 'ignore', 'ignore', 'pipe', 'pipe'] });

let nextId = 1;
const pending = new Map();
let buffer = '';
browser.stdio[4].on('data', (chunk) => {
  buffer += chunk.toString();
  let end;
  while ((end = buffer.indexOf('\0')) >= 0) {
    const message = JSON.parse(buffer.slice(0, end));
    buffer = buffer.slice(end + 1);
    if (message.id && pending.has(message.id)) {
      const { resolve, reject } = pending.get(message.id);
      pending.delete(message.id);
      message.error ? reject(new Error(JSON.stringify(message.error))) : resolve(message.result);
    }
  }
});
function send(method, params = {}, sessionId) {
  const id = nextId++;
  browser.stdio[3].write(JSON.stringify({ id, method, params, sessionId }) + '\0');
  return new Promise((resolve, reject) => {
    pending.set(id, { resolve, reject });
    setTimeout(() => { if (pending.delete(id)) reject(new Error(`${method}: no answer in 30 s`)); }, 30_000);
  });
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const deadline = setTimeout(() => { console.log('FAIL: timed out'); finish(1); }, 240_000);
function finish(code) {
  clearTimeout(deadline);
  browser.kill('SIGKILL');
  try { rmSync(profile, { recursive: true, force: true }); } catch (_) {}
  process.exit(code);
}
function check(ok, what) {
  console.log(`${ok ? 'ok' : 'FAIL'}: ${what}`);
  if (!ok) finish(1);
}

let session;
const evaluate = async (expression) => {
  const result = await send('Runtime.evaluate', { expression, awaitPromise: true, returnByValue: true }, session);
  return result.result.value;
};
async function waitFor(expression, timeoutMs = 45_000) {
  const until = Date.now() + timeoutMs;
  while (Date.now() < until) {
    try { const value = await evaluate(expression); if (value) return value; } catch (_) { /* navigating */ }
    await sleep(200);
  }
  return null;
}
async function login(token) {
  await send('Network.clearBrowserCookies', {}, session);
  await send('Page.navigate', { url: url + 'login' }, session);
  await waitFor(`!!document.getElementById('token')`);
  await evaluate(`document.getElementById('token').value = ${JSON.stringify(token)}; document.querySelector('form').submit(); true`);
  await sleep(500);
  return waitFor(`document.getElementById('frame-seq') && document.getElementById('frame-seq').textContent !== '–' && document.getElementById('role').textContent`);
}
const canvasColours = `(() => {
  const source = document.getElementById('robot3d');
  const copy = document.createElement('canvas'); copy.width = source.width; copy.height = source.height;
  const ctx = copy.getContext('2d'); ctx.drawImage(source, 0, 0);
  const data = ctx.getImageData(0, 0, copy.width, copy.height).data;
  const colours = new Set();
  for (let i = 0; i < data.length; i += 4 * 7) colours.add((data[i] << 16) | (data[i + 1] << 8) | data[i + 2]);
  return colours.size;
})()`;

try {
  const { targetId } = await send('Target.createTarget', { url: 'about:blank' });
  ({ sessionId: session } = await send('Target.attachToTarget', { targetId, flatten: true }));
  await send('Page.enable', {}, session);
  await send('Network.enable', {}, session);
  await send('Emulation.setDeviceMetricsOverride', { width: 1400, height: 1700, deviceScaleFactor: 1, mobile: false }, session);

  // Without a token the page is the login form, with a 401.
  await send('Page.navigate', { url }, session);
  check(!!(await waitFor(`!!document.querySelector('form[action="/login"]')`)), 'no token: the page is the login form');

  check((await login(viewer)) === 'viewer', 'viewer logs in and the page goes live');
  const first = await evaluate(`document.querySelector('#servos tbody').textContent`);
  await sleep(1500);
  const second = await evaluate(`document.querySelector('#servos tbody').textContent`);
  check(first && second && first !== second, 'live joint values change');
  const colours = await waitFor(`${canvasColours} > 8 && ${canvasColours}`);
  check(colours > 8, `the 3D canvas is not blank (${colours} colours)`);
  // The demo's grasp detector runs on its camera's depth: its rectangles are drawn over the preview.
  const drawn = await waitFor(`(() => { const c = document.querySelector('#previews canvas.grasps'); return c && Number(c.dataset.drawn) > 0 && c.dataset.drawn; })()`, 60_000);
  const caption = await evaluate(`document.querySelector('#previews figcaption') ? document.querySelector('#previews figcaption').textContent : ''`);
  check(!!drawn && caption.startsWith('grasps: '), `grasps are drawn over the preview (${drawn} drawn; "${caption}")`);
  const inked = await evaluate(`(() => {
    const c = document.querySelector('#previews canvas.grasps');
    const data = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let green = 0, amber = 0;
    for (let i = 0; i < data.length; i += 4) {
      if (data[i + 3] < 128) continue;
      if (data[i + 1] > 200 && data[i] < 80) green++; else if (data[i] > 200) amber++;
    }
    return { green, amber, width: c.width, height: c.height };
  })()`);
  check(inked.green > 40, `the best grasp is inked green on the ${inked.width}×${inked.height} overlay (${inked.green} green, ${inked.amber} amber pixels)`);
  await evaluate(`document.getElementById('estop').click(); true`);
  const refused = await waitFor(`document.getElementById('command-result').textContent.includes('refused') && document.getElementById('command-result').textContent`);
  check(!!refused && refused.includes('403'), `a viewer's e-stop click is refused: ${refused}`);
  const viewerMode = await evaluate(`document.getElementById('mode').textContent`);
  check(viewerMode !== 'e_stop', `the robot is not e-stopped by the viewer (${viewerMode})`);

  check((await login(supervisor)) === 'supervisor', 'supervisor logs in');
  await waitFor(`document.getElementById('mode').textContent === 'teleop'`, 45_000);
  await sleep(1500);
  if (screenshot) {
    const { data } = await send('Page.captureScreenshot', { format: 'png' }, session);
    writeFileSync(screenshot, Buffer.from(data, 'base64'));
    console.log(`ok: screenshot ${screenshot}`);
  }
  await evaluate(`document.getElementById('estop').click(); true`);
  await waitFor(`document.getElementById('command-result').textContent.startsWith('e_stop: accepted')`, 45_000);
  const mode = await waitFor(`fetch('/api/status').then(r => r.json()).then(s => s.mode === 'e_stop' && s.mode)`, 45_000);
  check(mode === 'e_stop', `the supervisor's e-stop click puts the robot's status in e_stop (${mode})`);
  console.log('browser test: 10 passed, 0 failed');
  finish(0);
} catch (error) {
  console.log(`FAIL: ${error.stack ?? error}`);
  finish(1);
}
