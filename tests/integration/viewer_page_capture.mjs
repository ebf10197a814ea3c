// Loads paintbrush-viewer's page in headless Chromium over the DevTools protocol, waits until the
// page holds the expected number of blocks (or a timeout), then writes a screenshot and prints
// one JSON line: {"blocks": N, "members": M (cameras drawn), "error": "..."}. Then sends the viewer two malformed WebSocket
// messages from the page (text that is not a report, and bytes), which it must refuse and count.
// Used by viewer_test.cc.
//   node --experimental-websocket viewer_page_capture.mjs URL WIDTH HEIGHT BLOCKS OUT.png
import { spawn } from 'node:child_process';
import { writeFileSync, mkdtempSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

const [url, width, height, wantBlocks, out] = process.argv.slice(2);
const port = 9300 + Math.floor(Math.random() * 600);
const profile = mkdtempSync(join(tmpdir(), 'pb-chromium-'));
const browser = spawn('chromium', [
  '--headless', '--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
  `--remote-debugging-port=${port}`, `--user-data-dir=${profile}`,
  `--window-size=${width},${height}`, 'about:blank'], { stdio: 'ignore' });

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
async function pageSocketUrl() {
  for (let i = 0; i < 100; ++i) {
    try {
      const list = await (await fetch(`http://127.0.0.1:${port}/json/list`)).json();
      const page = list.find((t) => t.type === 'page');
      if (page) return page.webSocketDebuggerUrl;
    } catch { /* not up yet */ }
    await sleep(200);
  }
  throw new Error('chromium did not start');
}

let result = { blocks: -1, members: -1, error: '' };
try {
  const socket = new WebSocket(await pageSocketUrl());
  await new Promise((resolve) => socket.addEventListener('open', resolve));
  let next = 1;
  const pending = new Map();
  socket.addEventListener('message', (event) => {
    const message = JSON.parse(event.data);
    if (pending.has(message.id)) pending.get(message.id)(message.result);
  });
  const call = (method, params = {}) => new Promise((resolve) => {
    const id = next++;
    pending.set(id, resolve);
    socket.send(JSON.stringify({ id, method, params }));
  });
  await call('Emulation.setDeviceMetricsOverride',
             { width: Number(width), height: Number(height), deviceScaleFactor: 1, mobile: false });
  await call('Page.navigate', { url });
  const evaluate = async (expression) =>
    (await call('Runtime.evaluate', { expression, returnByValue: true })).result.value;
  const deadline = Date.now() + 60000;
  while (Date.now() < deadline) {
    const blocks = Number(await evaluate(
        "document.getElementById('blocks') ? document.getElementById('blocks').textContent : -1"));
    result.blocks = blocks;
    if (blocks >= Number(wantBlocks)) break;
    await sleep(250);
  }
  await sleep(1500);  // a few frames after the last block
  result.blocks = Number(await evaluate("document.getElementById('blocks').textContent"));
  result.error = String(await evaluate("document.getElementById('error').textContent"));
  result.members = Number(await evaluate("document.getElementById('follow').options.length - 1"));
  const shot = await call('Page.captureScreenshot', { format: 'png' });
  writeFileSync(out, Buffer.from(shot.data, 'base64'));
  await evaluate("window.paintbrushSocket.send('{\"type\":\"report\",\"blocks\":-3}');" +
                 "window.paintbrushSocket.send(new Uint8Array([1, 2, 3]));");
  await sleep(1000);
  socket.close();
} catch (e) {
  result.error = String(e);
}
browser.kill();
console.log(JSON.stringify(result));
process.exit(0);
