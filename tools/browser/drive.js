// Runs one browser job for toonprep's tests: Debian's chromium, headless, SwiftShader WebGL, driven by playwright-core.
//
// Usage: node drive.js JOB.json   (the job format is documented in tests/browser.py; the result is one JSON line)
//
// Only 127.0.0.1 / localhost may be reached: every other request is aborted and reported in `blocked`.
'use strict';

const fs = require('fs');
const os = require('os');
const path = require('path');
const { chromium } = require('playwright-core');

const ARGS = [
  '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync',
  '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist',
  '--disable-dev-shm-usage', // containers often have a tiny /dev/shm
];

function isLocal(url) {
  if (url.startsWith('data:') || url.startsWith('blob:') || url.startsWith('about:')) return true;
  try {
    const host = new URL(url).hostname;
    return host === '127.0.0.1' || host === 'localhost';
  } catch (err) {
    return false;
  }
}

async function dropFiles(page, selector, files) {
  // A synthetic drag-and-drop of real file bytes onto `selector` (dragenter, dragover, drop with a DataTransfer).
  const payload = files.map((f) => ({ name: path.basename(f), data: fs.readFileSync(f).toString('base64') }));
  await page.evaluate(({ selector, payload }) => {
    const target = document.querySelector(selector);
    if (!target) throw new Error(`drop target ${selector} not found`);
    const transfer = new DataTransfer();
    for (const { name, data } of payload) {
      const bytes = Uint8Array.from(atob(data), (c) => c.charCodeAt(0));
      transfer.items.add(new File([bytes], name, { type: 'model/gltf-binary' }));
    }
    for (const type of ['dragenter', 'dragover', 'drop']) {
      target.dispatchEvent(new DragEvent(type, { bubbles: true, cancelable: true, dataTransfer: transfer }));
    }
  }, { selector, payload });
}

async function runAction(page, action, job, result) {
  const timeout = action.timeout_ms || job.timeout_ms || 30000;
  if ('wait' in action) {
    await page.waitForFunction(action.wait, null, { timeout, polling: 50 });
  } else if ('eval' in action) {
    const value = await page.evaluate(action.eval);
    if (action.name) result.results[action.name] = value === undefined ? null : value;
  } else if ('screenshot' in action) {
    const file = path.join(job.out_dir, action.screenshot);
    if (action.selector) await page.locator(action.selector).screenshot({ path: file, timeout });
    else await page.screenshot({ path: file, timeout });
    result.screenshots[action.screenshot] = file;
  } else if ('fill' in action) {
    // Set an <input>'s value and fire `input` and `change`, as a user moving a slider would.
    await page.evaluate(({ selector, value }) => {
      const el = document.querySelector(selector);
      if (!el) throw new Error(`input ${selector} not found`);
      if (el.type === 'checkbox') el.checked = Boolean(value);
      else el.value = String(value);
      el.dispatchEvent(new Event('input', { bubbles: true }));
      el.dispatchEvent(new Event('change', { bubbles: true }));
    }, { selector: action.fill, value: action.value });
  } else if ('click' in action) {
    await page.click(action.click, { timeout });
  } else if ('drag' in action) {
    const [x0, y0, x1, y1] = action.drag;
    await page.mouse.move(x0, y0);
    await page.mouse.down();
    await page.mouse.move(x1, y1, { steps: 8 });
    await page.mouse.up();
  } else if ('drop' in action) {
    await dropFiles(page, action.drop, action.files);
  } else if ('sleep_ms' in action) {
    await page.waitForTimeout(action.sleep_ms);
  } else {
    throw new Error(`unknown action ${JSON.stringify(action)}`);
  }
}

async function main() {
  const job = JSON.parse(fs.readFileSync(process.argv[2], 'utf8'));
  const result = { results: {}, screenshots: {}, console: [], page_errors: [], blocked: [], failed: [], error: null };
  const userDataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'toonprep-chromium-'));
  let context;
  try {
    context = await chromium.launchPersistentContext(userDataDir, {
      executablePath: job.executable || '/usr/bin/chromium',
      headless: true,
      args: ARGS.concat(job.extra_args || []),
      viewport: { width: job.viewport[0], height: job.viewport[1] },
      deviceScaleFactor: 1,
      timeout: 60000,
    });
    await context.route('**/*', (route) => {
      const url = route.request().url();
      if (isLocal(url)) return route.continue();
      result.blocked.push(url);
      return route.abort();
    });
    const page = context.pages()[0] || (await context.newPage());
    page.on('console', (msg) => result.console.push({ type: msg.type(), text: msg.text() }));
    page.on('pageerror', (err) => result.page_errors.push(String(err && err.stack ? err.stack : err)));
    // A body read to the end through a stream (three's FileLoader) can still end as ERR_ABORTED once the
    // response arrived: only requests that never got a response, or got an HTTP error, count as failed.
    const answered = new Set();
    page.on('response', (res) => {
      if (res.status() >= 400) result.failed.push(`${res.url()} HTTP ${res.status()}`);
      else answered.add(res.request());
    });
    page.on('requestfailed', (req) => {
      const text = req.failure() ? req.failure().errorText : '';
      if (!(answered.has(req) && text === 'net::ERR_ABORTED')) result.failed.push(`${req.url()} ${text}`);
    });
    await page.goto(job.url, { waitUntil: 'load', timeout: job.timeout_ms || 30000 });
    for (const action of job.actions || []) await runAction(page, action, job, result);
  } catch (err) {
    result.error = String(err && err.message ? err.message : err);
  } finally {
    if (context) await context.close().catch(() => {});
    fs.rmSync(userDataDir, { recursive: true, force: true });
  }
  process.stdout.write(JSON.stringify(result) + '\n');
}

main();
