// Scripted load client for the editor: the real server and Debian's chromium (headless, software
// WebGL2, playwright-core from tests/web_client) on this machine; drags a photo point of the demo
// for a few seconds and reports, per atlas frame shown, the time from sending the newest edit it
// shows to the frame being on screen (decoded, uploaded, rendered on the next animation frame),
// split into previews (during the drag) and full frames, plus the server's paint time.
//
//   node bench/browser_drag_latency.mjs build/flexistickers [web_client/dist] [seconds=6]
// Bounded: one server on 127.0.0.1, one page, stops by itself.
import {spawn} from 'node:child_process';
import {mkdtempSync, rmSync} from 'node:fs';
import {cpus, tmpdir} from 'node:os';
import {dirname, join} from 'node:path';
import {fileURLToPath} from 'node:url';

const root = join(dirname(fileURLToPath(import.meta.url)), '..');
const [serverBin, webDist = join(root, 'web_client', 'dist'), secondsArg = '6'] = process.argv.slice(2);
if (!serverBin) {
  console.error('usage: node bench/browser_drag_latency.mjs SERVER_BINARY [WEB_DIST] [SECONDS]');
  process.exit(2);
}
const {chromium} = await import(join(root, 'tests', 'web_client', 'node_modules', 'playwright-core', 'index.mjs'));
const seconds = Number(secondsArg);
const data = mkdtempSync(join(tmpdir(), 'flexistickers_bench_'));
const server = spawn(serverBin, ['serve', '--host', '127.0.0.1', '--port', '0', '--data', data, '--web', webDist], {stdio: ['ignore', 'ignore', 'pipe']});
const base = await new Promise((resolve, reject) => {
  let err = '';
  server.stderr.on('data', (c) => {
    err += c;
    const m = err.match(/serving on (http:\/\/\S+)/);
    if (m && /demo session/.test(err)) resolve(m[1]);
  });
  server.on('exit', (code) => reject(new Error(`server exited ${code}: ${err}`)));
  setTimeout(() => reject(new Error('server did not start')), 60_000);
});
const browser = await chromium.launch({executablePath: '/usr/bin/chromium',
                                       args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update']});
try {
  const page = await browser.newPage({viewport: {width: 1366, height: 768}});
  await page.goto(`${base}/`);
  const debug = () => page.evaluate(() => window.flexi?.debug());
  for (let i = 0; i < 300; i++) {
    const d = await debug();
    if (d?.fullShown && !d.busy) break;
    await page.waitForTimeout(100);
  }
  await page.waitForTimeout(500);
  await page.evaluate(() => (window.flexi.stats.frameLog = []));
  const c = await page.evaluate(() => window.flexi.state.stickers[0].constraints[6]);
  const from = await page.evaluate((q) => window.flexi.image.toClient(q), c.image);
  await page.mouse.move(from.x, from.y);
  await page.mouse.down();
  const t0 = Date.now();
  let moves = 0;
  while (Date.now() - t0 < seconds * 1000) {
    const t = (Date.now() - t0) / 1000;
    await page.mouse.move(from.x + 60 * Math.sin(t * 2), from.y + 30 * Math.sin(t * 3));
    moves++;
    await page.waitForTimeout(16);
  }
  await page.mouse.up();
  const dragSeconds = (Date.now() - t0) / 1000;
  for (let i = 0; i < 100; i++) {
    const d = await debug();
    if (!d.busy && !d.framePreview) break;
    await page.waitForTimeout(100);
  }
  const log = await page.evaluate(() => window.flexi.stats.frameLog);
  const q = (xs, p) => (xs.length ? xs.slice().sort((a, b) => a - b)[Math.min(xs.length - 1, Math.floor(p * xs.length))] : NaN);
  const report = (name, frames) => {
    const lat = frames.map((f) => f.latencyMs).filter((x) => x !== null), paint = frames.map((f) => f.paintMs);
    if (!lat.length) return console.log(`${name}: ${frames.length} frames`);
    console.log(`${name}: ${frames.length} frames; edit -> on screen p50 ${q(lat, 0.5)} ms, p90 ${q(lat, 0.9)} ms, max ${Math.max(...lat)} ms; server paint p50 ${q(paint, 0.5)} ms`);
  };
  console.log(`machine: ${cpus().length} x ${cpus()[0].model}; chromium headless, software WebGL2; server and browser on the same machine`);
  console.log(`drag: ${moves} mouse moves in ${dragSeconds.toFixed(1)} s (${(moves / dragSeconds).toFixed(1)}/s), ${log.length} frames shown (${(log.length / dragSeconds).toFixed(1)}/s)`);
  report('previews', log.filter((f) => f.preview));
  report('full frames', log.filter((f) => !f.preview));
} finally {
  await browser.close();
  server.kill('SIGTERM');
  await new Promise((r) => server.once('exit', r));
  rmSync(data, {recursive: true, force: true});
}
