// Drives the HairNet page in real headless Chromium (Debian's /usr/bin/chromium through
// playwright-core from web/node_modules; Playwright never downloads a browser here).
// Run by tests/web/test_page.py, which starts the service and checks the pictures:
//
//   node tests/web/drive.mjs CONFIG.json
//
// CONFIG: { base_url, portraits: [path, path], no_face: path (optional),
//           orientation_input: bool, out_dir, screenshot, mask_screenshot, chromium,
//           timeout_ms }
// Writes into out_dir: empty.png, hair.png, bust-only.png, blend-0.png, blend-1.png,
// blend-half.png (canvas pixels, read with toDataURL right after a render), the files
// of the four download buttons (download-FORMAT-NAME), the body of the reconstruction
// request that carried the painted mask (sent-mask-request.bin, multipart), and
// result.json (what the page showed, console errors). Exits non-zero on a failed step,
// with the step's name in result.json.

import { createRequire } from 'node:module';
import { mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const ROOT = resolve(dirname(fileURLToPath(import.meta.url)), '..', '..');
const require = createRequire(join(ROOT, 'web', 'package.json'));
const { chromium } = require('playwright-core');

const cfg = JSON.parse(readFileSync(process.argv[2], 'utf8'));
const out = cfg.out_dir;
mkdirSync(out, { recursive: true });
const TIMEOUT = cfg.timeout_ms ?? 120000;
const result = { steps: [], console: [], errors: [] };
let step = 'launch';

function saveDataUrl(name, url) {
  writeFileSync(join(out, name), Buffer.from(url.split(',')[1], 'base64'));
}

async function snapshot(page, name, opts = {}) {
  const url = await page.evaluate((o) => window.hairnet.viewer.snapshot(o), opts);
  saveDataUrl(name, url);
}

const frameVersion = (page) => page.evaluate(() => window.hairnet.viewer.version);

// Wait until the 3D view shows a hairstyle newer than `version` and nothing is in flight.
async function waitForFrame(page, version) {
  await page.waitForFunction(
    (v) => {
      const h = window.hairnet;
      return h.viewer.version > v && !h.state.busy && !h.state.blend.inFlight && !h.state.blend.dirty;
    },
    version,
    { timeout: TIMEOUT, polling: 100 },
  );
  // let the render scheduled by showGlb land (it runs on the next animation frame)
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}

async function failIfError(page) {
  const err = await page.evaluate(() => {
    const box = document.querySelector('#error');
    return box.hidden ? null : `${box.querySelector('#error-title').textContent}: ${box.querySelector('#error-detail').textContent}`;
  });
  if (err) throw new Error(`the page shows an error: ${err}`);
}

async function errorText(page) {
  return page.evaluate(() => `${document.querySelector('#error-title').textContent} | ${document.querySelector('#error-body').textContent}`);
}

async function reconstruct(page, file) {
  const before = await frameVersion(page);
  await page.setInputFiles('#image', file);
  await page.click('#go');
  await Promise.race([
    waitForFrame(page, before),
    page.waitForSelector('#error:not([hidden])', { timeout: TIMEOUT }).then(() => failIfError(page)),
  ]);
  await failIfError(page);
}

// Click a download button; save the file as out_dir/download-FORMAT-NAME.
async function download(page, format) {
  const [dl] = await Promise.all([
    page.waitForEvent('download', { timeout: TIMEOUT }),
    page.click(`.downloads button[data-format="${format}"]`),
  ]);
  const name = dl.suggestedFilename();
  await dl.saveAs(join(out, `download-${format}-${name}`));
  await failIfError(page);
  return name;
}

async function setSlider(page, selector, value) {
  const before = await frameVersion(page);
  await page.evaluate(([sel, v]) => {
    const el = document.querySelector(sel);
    el.value = String(v);
    el.dispatchEvent(new Event('input', { bubbles: true }));
  }, [selector, value]);
  await waitForFrame(page, before);
  await failIfError(page);
}

// Drag the mask brush along photo-px points (the canvas is scaled by CSS: map them).
async function brushStroke(page, points) {
  const box = await page.evaluate(() => {
    const c = document.querySelector('#mask-canvas');
    const r = c.getBoundingClientRect();
    return { left: r.left, top: r.top, sx: r.width / c.width, sy: r.height / c.height };
  });
  const screen = points.map(([x, y]) => [box.left + x * box.sx, box.top + y * box.sy]);
  await page.mouse.move(...screen[0]);
  await page.mouse.down();
  for (const p of screen.slice(1)) await page.mouse.move(...p, { steps: 8 });
  await page.mouse.up();
}

async function main() {
  const browser = await chromium.launch({
    executablePath: cfg.chromium || '/usr/bin/chromium',
    headless: true,
    // Playwright gives every launch a fresh, empty profile (its own --user-data-dir).
    args: [
      '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
      '--enable-unsafe-swiftshader', // WebGL 2 on the CPU (SwiftShader) without a GPU
    ],
  });
  try {
    const page = await browser.newPage({ viewport: { width: 1440, height: 960 }, deviceScaleFactor: 1 });
    page.on('console', (m) => { if (m.type() === 'error' || m.type() === 'warning') result.console.push(`${m.type()}: ${m.text()}`); });
    page.on('pageerror', (e) => result.errors.push(String(e)));
    page.on('requestfailed', (r) => result.console.push(`request failed: ${r.url()} ${r.failure()?.errorText}`));

    step = 'open';
    await page.goto(cfg.base_url, { waitUntil: 'load' });
    await page.waitForSelector('#service-status[data-state="ready"]', { timeout: TIMEOUT });
    result.webgl = await page.evaluate(() => !!window.hairnet.viewer);
    if (!result.webgl) throw new Error('the page found no WebGL 2');
    result.steps.push(step);

    step = 'empty';
    await snapshot(page, 'empty.png');
    result.steps.push(step);

    if (cfg.orientation_input) {
      await page.click('.advanced summary');
      await page.check('#orientation-input');
    }

    if (cfg.no_face) { // the real service's answer for a photo without a face
      step = 'error-no-face';
      await page.setInputFiles('#image', cfg.no_face);
      await page.click('#go');
      await page.waitForSelector('#error:not([hidden])', { timeout: TIMEOUT });
      result.error_no_face = await errorText(page);
      await page.waitForFunction(() => !window.hairnet.state.busy);
      result.steps.push(step);
    }

    step = 'error-too-large'; // answers the service gives under load or limits, simulated
    await page.route('**/reconstruct', (route) => route.fulfill({
      status: 413, contentType: 'application/json',
      body: JSON.stringify({ error: { code: 'too_large', message: 'image is larger than the 20971520-byte limit' } }),
    }), { times: 1 });
    await page.setInputFiles('#image', cfg.portraits[0]);
    await page.click('#go');
    await page.waitForSelector('#error:not([hidden])', { timeout: TIMEOUT });
    result.error_too_large = await errorText(page);
    await page.waitForFunction(() => !window.hairnet.state.busy);
    result.steps.push(step);

    // the first hairstyle without fitting: the blend at t = 0 decodes its latent code, which
    // carries no fitting, and must give back exactly this picture
    await page.evaluate(() => { document.querySelector('.advanced').open = true; });
    await page.uncheck('#fit');

    step = 'reconstruct-1'; // first answer 503 busy: the page says so and retries by itself
    await page.route('**/reconstruct', (route) => route.fulfill({
      status: 503, contentType: 'application/json', headers: { 'Retry-After': '1' },
      body: JSON.stringify({ error: { code: 'overloaded', message: 'the model queue is full (64 requests waiting); retry after 1 s' } }),
    }), { times: 1 });
    const v0 = await frameVersion(page);
    await page.click('#go');
    await page.waitForSelector('#error[data-code="overloaded"]:not([hidden])', { timeout: TIMEOUT });
    result.error_busy = await errorText(page);
    await waitForFrame(page, v0);
    await failIfError(page);
    await snapshot(page, 'hair.png');
    await snapshot(page, 'bust-only.png', { hair: false });
    result.stats_1 = await page.textContent('#stats');
    result.timings_1 = await page.evaluate(() => [...document.querySelectorAll('#timing-list dt')].map((d) => d.textContent));
    result.steps.push(step);

    step = 'debug-image';
    await page.waitForSelector('#debug-img:not([hidden])', { timeout: TIMEOUT });
    result.debug_tabs = await page.evaluate(() => [...document.querySelectorAll('#tabs [role="tab"]')].map((t) => t.dataset.key));
    result.steps.push(step);

    step = 'download-reconstruction'; // GLB: the file on screen; .data: POST /reconstruct
    result.downloads = [await download(page, 'glb'), await download(page, 'data')];
    result.steps.push(step);

    step = 'reconstruct-2'; // fitted, as the page does by default
    await page.check('#fit');
    await reconstruct(page, cfg.portraits[1]);
    result.stats_2 = await page.textContent('#stats');
    await page.waitForSelector('#blend2:not([hidden])', { timeout: 5000 });
    result.tray = await page.evaluate(() => window.hairnet.state.tray.length);
    result.steps.push(step);

    step = 'blend';
    await setSlider(page, '#blend-t', 0);
    await snapshot(page, 'blend-0.png');
    await setSlider(page, '#blend-t', 1);
    await snapshot(page, 'blend-1.png');
    await setSlider(page, '#blend-t', 0.5);
    await snapshot(page, 'blend-half.png');
    result.blend_status = await page.textContent('#blend-status');
    result.stats_blend = await page.textContent('#stats');
    result.steps.push(step);

    step = 'download-blend'; // POST /interpolate with the blend's weights
    result.downloads.push(await download(page, 'hair'), await download(page, 'usd'));
    result.steps.push(step);

    step = 'over-photo'; // the toggle beside the 3D view: the strands over the photo
    await page.waitForSelector('#over-photo:not([disabled])', { timeout: TIMEOUT });
    await page.check('#over-photo');
    await page.waitForSelector('#photo-view:not([hidden])', { timeout: 5000 });
    result.over_photo = await page.evaluate(() => {
      const img = document.querySelector('#photo-view-img');
      return { key: img.dataset.key, width: img.naturalWidth, height: img.naturalHeight, keys: Object.keys(window.hairnet.state.debugImages) };
    });
    await page.uncheck('#over-photo');
    await page.waitForSelector('#photo-view[hidden]', { state: 'attached', timeout: 5000 });
    result.steps.push(step);

    step = 'mask-editor'; // on the second portrait: automatic mask, clear, paint, erase, undo
    await page.waitForSelector('#mask-editor:not([hidden])', { timeout: 5000 });
    await page.click('#mask-auto');
    await page.waitForFunction(() => window.hairnet.maskEditor.edits > 0, null, { timeout: TIMEOUT });
    const ed = () => page.evaluate(() => {
      const m = window.hairnet.maskEditor;
      return { width: m.width, height: m.height, pixels: m.hairPixels(), brush_px: m.brushPx(), undo: m.undoStack.length };
    });
    result.mask_auto = await ed();
    if (cfg.mask_screenshot) { // the automatic mask, as a user first sees it
      mkdirSync(dirname(cfg.mask_screenshot), { recursive: true });
      await page.locator('#mask-editor').screenshot({ path: cfg.mask_screenshot });
    }
    if (cfg.screenshot) { // the whole page with the automatic mask's answer, before the edits
      await page.waitForSelector('#debug-img:not([hidden])', { timeout: TIMEOUT });
      await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
      mkdirSync(dirname(cfg.screenshot), { recursive: true });
      await page.screenshot({ path: cfg.screenshot, fullPage: true });
    }
    await page.click('#mask-clear-all');
    result.mask_cleared = await ed();
    await page.evaluate(() => { // the slider, as a user moves it
      const el = document.querySelector('#mask-brush');
      el.value = '30';
      el.dispatchEvent(new Event('input', { bubbles: true }));
    });
    const { width: w, height: h } = result.mask_cleared;
    const A = [[0.25 * w, 0.5 * h], [0.5 * w, 0.5 * h], [0.75 * w, 0.5 * h]]; // painted
    const E = [[0.5 * w, 0.5 * h]]; // erased: one dab on A's middle
    const B = [[0.4 * w, 0.15 * h], [0.4 * w, 0.3 * h]]; // painted, then undone
    await brushStroke(page, A);
    await page.click('label[for="mm-erase"]');
    await brushStroke(page, E);
    await page.click('label[for="mm-add"]');
    await brushStroke(page, B);
    result.mask_with_b = await ed();
    await page.focus('#mask-canvas');
    await page.keyboard.press('Control+z'); // undo B, from the keyboard
    result.mask_painted = await ed();
    result.mask_strokes = { A, E, B };
    result.mask_use = await page.isChecked('#mask-use');
    let sent = null;
    await page.route('**/reconstruct', async (route) => {
      const req = route.request();
      if (!sent) {
        sent = req.postDataBuffer();
        result.sent_content_type = req.headers()['content-type'];
        writeFileSync(join(out, 'sent-mask-request.bin'), sent);
      }
      await route.continue();
    });
    const vm = await frameVersion(page);
    await page.click('#mask-run');
    await Promise.race([
      waitForFrame(page, vm),
      page.waitForSelector('#error:not([hidden])', { timeout: TIMEOUT }).then(() => failIfError(page)),
    ]);
    await failIfError(page);
    await page.unroute('**/reconstruct');
    if (!sent) throw new Error('"Run again with this mask" sent no request');
    result.steps.push(step);

    step = 'screenshot'; // the masked run's stage images arrive too
    await page.waitForSelector('#debug-img:not([hidden])', { timeout: TIMEOUT });
    result.steps.push(step);
    step = 'done';
  } finally {
    result.step = step;
    writeFileSync(join(out, 'result.json'), JSON.stringify(result, null, 2));
    await browser.close();
  }
}

main().catch((e) => {
  result.step = step;
  result.failure = `${step}: ${e.message}`;
  writeFileSync(join(out, 'result.json'), JSON.stringify(result, null, 2));
  console.error(result.failure);
  process.exit(1);
});
