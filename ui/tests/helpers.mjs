// Shared helpers of the browser tests: start a relmo server on 127.0.0.1,
// launch Debian's headless Chromium through playwright-core, find the test
// data, save screenshots, read canvas pixels.

import { spawn } from 'node:child_process';
import { mkdtempSync, rmSync, mkdirSync, existsSync, readFileSync, readdirSync, writeFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

/** The repository root (two levels above this file). */
export const REPO = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');

/** Where screenshots go (gitignored). */
export const ARTIFACTS = path.join(REPO, 'target/ui-artifacts');

/**
 * Starts `relmo serve --addr 127.0.0.1:0` on a fresh data dir; resolves
 * with `{url, stop}` once its stderr names the address.
 */
export async function startServer() {
  const bin = path.resolve(REPO, process.env.RELMO_BIN || 'target/debug/relmo');
  if (!existsSync(bin)) throw new Error(`relmo binary not found at ${bin} (build it with cargo build, or set RELMO_BIN)`);
  const dir = mkdtempSync(path.join(tmpdir(), 'relmo-ui-'));
  const child = spawn(bin, ['serve', '--addr', '127.0.0.1:0', '--data-dir', path.join(dir, 'store')], {
    stdio: ['ignore', 'ignore', 'pipe'],
    env: { ...process.env, RUST_LOG: process.env.RUST_LOG || 'info' },
  });
  let log = '';
  const addr = await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`server did not report its address:\n${log}`)), 30000);
    child.stderr.on('data', (d) => {
      log += d.toString();
      const m = log.match(/addr=(127\.0\.0\.1:\d+)/);
      if (m) { clearTimeout(timer); resolve(m[1]); }
    });
    child.on('exit', (code) => { clearTimeout(timer); reject(new Error(`server exited with ${code}:\n${log}`)); });
  });
  child.stderr.on('data', () => {}); // keep draining
  return {
    url: `http://${addr}`,
    async stop() {
      if (child.exitCode === null) {
        const done = new Promise((r) => child.once('exit', r));
        child.kill('SIGTERM');
        await done;
      }
      rmSync(dir, { recursive: true, force: true });
    },
  };
}

/**
 * Launches headless Chromium (`/usr/bin/chromium` unless CHROMIUM is set).
 * Playwright gives every launch a fresh temporary `--user-data-dir` of its
 * own (and refuses one passed as an argument); the flags keep Chromium from
 * stalling on background network requests on a closed network. `extraArgs`
 * are more Chromium flags (e.g. `--host-resolver-rules=…`).
 */
export async function launchBrowser(extraArgs = []) {
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: [
      '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
      ...extraArgs,
    ],
  });
  return { browser, close: () => browser.close() };
}

/**
 * The clips to upload: HDM05 from the shared corpus (`RELMO_DATA_DIR`,
 * default `../shared/data` beside the repo), or the repo's stick fixture
 * when the corpus is missing (a failure under CI=true).
 */
export function testData() {
  const data = path.resolve(REPO, process.env.RELMO_DATA_DIR || '../shared/data');
  const hdm = path.join(data, 'hdm05');
  if (existsSync(path.join(data, 'labels.csv')) && existsSync(path.join(hdm, 'HDM_bd.asf'))) {
    return {
      real: true,
      asf: path.join(hdm, 'HDM_bd.asf'),
      hop: [
        path.join(hdm, 'hopBothLegs1hops/HDM_bd_hopBothLegs1hops_001_120.amc'),
        path.join(hdm, 'hopBothLegs1hops/HDM_bd_hopBothLegs1hops_002_120.amc'),
      ],
      other: path.join(hdm, 'rotateArmsBothBackward1Reps/HDM_bd_rotateArmsBothBackward1Reps_001_120.amc'),
    };
  }
  if (process.env.CI === 'true') throw new Error(`CI=true but the shared corpus is missing at ${data} (set RELMO_DATA_DIR)`);
  console.log(`notice: no shared corpus at ${data}; using tests/fixtures/stick.*`);
  const fx = path.join(REPO, 'tests/fixtures');
  return { real: false, asf: path.join(fx, 'stick.asf'), hop: [path.join(fx, 'stick.amc')], other: null };
}

/** Saves a full-page screenshot to target/ui-artifacts/NAME.png. */
export async function screenshot(page, name) {
  mkdirSync(ARTIFACTS, { recursive: true });
  await page.screenshot({ path: path.join(ARTIFACTS, `${name}.png`), fullPage: false });
}

/**
 * Counts the pixels of a canvas that differ from its most common colour
 * (the background): a blank canvas gives 0.
 */
export async function inkPixels(page, selector) {
  return page.$eval(selector, (c) => {
    const { width, height } = c;
    if (!width || !height) return 0;
    const d = c.getContext('2d').getImageData(0, 0, width, height).data;
    const counts = new Map();
    for (let i = 0; i < d.length; i += 4) {
      const k = (d[i] << 16) | (d[i + 1] << 8) | d[i + 2];
      counts.set(k, (counts.get(k) || 0) + 1);
    }
    let bg = 0;
    for (const v of counts.values()) bg = Math.max(bg, v);
    return width * height - bg;
  });
}

/** Counts pixels of a canvas close to an RGB colour (within `tol` per channel). */
export async function colourPixels(page, selector, rgb, tol = 40) {
  return page.$eval(selector, (c, [r, g, b, t]) => {
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) {
      if (Math.abs(d[i] - r) <= t && Math.abs(d[i + 1] - g) <= t && Math.abs(d[i + 2] - b) <= t) n++;
    }
    return n;
  }, [...rgb, tol]);
}

/**
 * Development aid: answers `/` and `/ui/*` from the files of a `ui/`
 * folder instead of those embedded in the binary (RELMO_UI_DIR=ui), so a
 * change to the UI is tested without rebuilding the server. CI leaves it
 * unset and tests the embedded files.
 */
async function serveUiFrom(page, dir) {
  const root = path.resolve(REPO, dir);
  const types = { '.html': 'text/html; charset=utf-8', '.js': 'text/javascript; charset=utf-8', '.css': 'text/css; charset=utf-8' };
  await page.route((u) => u.pathname === '/' || u.pathname.startsWith('/ui/'), (route) => {
    const u = new URL(route.request().url());
    const file = path.join(root, u.pathname === '/' ? 'index.html' : u.pathname.slice(4));
    if (!file.startsWith(root) || !existsSync(file)) return route.fulfill({ status: 404, body: 'not found' });
    return route.fulfill({ status: 200, contentType: types[path.extname(file)], body: readFileSync(file) });
  });
}

/**
 * Opens a page at 1280×800 that records every request and every console
 * error; `requests` lets a test check that nothing left 127.0.0.1.
 */
export async function openPage(browser, url, viewport = { width: 1280, height: 800 }) {
  const context = await browser.newContext({ viewport });
  const page = await context.newPage();
  const requests = [];
  const errors = [];
  page.on('request', (r) => requests.push(r.url()));
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('dialog', (d) => d.accept());
  if (process.env.RELMO_UI_DIR) await serveUiFrom(page, process.env.RELMO_UI_DIR);
  await page.goto(url);
  await page.waitForSelector('body[data-ready=true]');
  return { page, context, requests, errors };
}

/**
 * Runs axe-core (the npm package pinned in package.json, injected from
 * node_modules) on the page as it is now: WCAG 2.x A/AA rules and best
 * practices, colour contrast and labels included. Writes the report to
 * target/ui-artifacts/axe-NAME.json, prints every violation, and returns
 * the serious and critical ones (the tests want none).
 */
export async function axeCheck(page, name) {
  if (!(await page.evaluate(() => typeof window.axe === 'object'))) {
    await page.addScriptTag({ path: createRequire(import.meta.url).resolve('axe-core/axe.min.js') });
  }
  const res = await page.evaluate(() => window.axe.run(document, {
    runOnly: { type: 'tag', values: ['wcag2a', 'wcag2aa', 'wcag21a', 'wcag21aa', 'wcag22aa', 'best-practice'] },
    resultTypes: ['violations'],
  }));
  mkdirSync(ARTIFACTS, { recursive: true });
  writeFileSync(path.join(ARTIFACTS, `axe-${name}.json`), JSON.stringify(res.violations, null, 1));
  for (const v of res.violations) {
    console.log(`axe ${name}: ${v.impact} ${v.id} (${v.nodes.length}): ${v.help} — ${v.nodes.slice(0, 3).map((n) => n.target.join(' ')).join(' | ')}`);
  }
  console.log(`axe ${name}: ${res.violations.length} violation(s), ${res.passes ? res.passes.length : '?'} rules passed`);
  return res.violations.filter((v) => v.impact === 'serious' || v.impact === 'critical')
    .map((v) => `${v.id}: ${v.help} — ${v.nodes.map((n) => n.target.join(' ')).join(' | ')}`);
}

/**
 * Presses Tab `n` times from the top of the page and returns, per stop,
 * the focused element's section, accessible text and whether it showed a
 * focus outline: the focus order a keyboard user meets.
 */
export async function tabStops(page, n) {
  // Focus a marker at the very start of the body: Tab goes on from there.
  await page.evaluate(() => {
    const m = document.createElement('span');
    m.id = 'tab-start';
    m.tabIndex = -1;
    document.body.prepend(m);
    m.focus();
    m.addEventListener('blur', () => m.remove(), { once: true });
  });
  const stops = [];
  for (let i = 0; i < n; i++) {
    await page.keyboard.press('Tab');
    stops.push(await page.evaluate(() => {
      const e = document.activeElement;
      if (!e || e === document.body) return null;
      const sec = e.closest('header, #library, #motion, #side, dialog');
      const cs = getComputedStyle(e);
      const r = e.getBoundingClientRect();
      const lab = e.getAttribute('aria-label') || (e.labels && e.labels[0] && e.labels[0].textContent) || e.textContent || e.getAttribute('title') || '';
      return { tag: e.tagName.toLowerCase(), id: e.id, cls: e.getAttribute('class') || '', section: sec ? (sec.id || sec.tagName.toLowerCase()) : '', name: lab.trim().slice(0, 60),
        // an outline, or (the body diagram's SVG parts) a thick focus stroke
        outline: (cs.outlineStyle !== 'none' && parseFloat(cs.outlineWidth) >= 2)
          || (e instanceof SVGElement && parseFloat(getComputedStyle(e.firstElementChild || e).strokeWidth) >= 3),
        visible: r.width > 0 && r.height > 0 };
    }));
  }
  return stops;
}

/** Posts an upload form and waits for its task; throws unless it succeeded. */
async function uploadForm(url, form) {
  const res = await fetch(`${url}/v1/motions`, { method: 'POST', body: form });
  if (res.status !== 202) throw new Error(`seed upload: ${res.status} ${await res.text()}`);
  let task = await res.json();
  while (task.state === 'enqueued' || task.state === 'processing') {
    await new Promise((r) => setTimeout(r, 150));
    task = await (await fetch(`${url}/v1/tasks/${task.id}`)).json();
  }
  if (task.state !== 'succeeded') throw new Error(`seed task: ${JSON.stringify(task).slice(0, 500)}`);
  return task;
}

/**
 * Seeds a server with `n` synthetic motions fast, through the API: crops
 * of real HDM05 clips (10 classes, 3 performers), every 4th frame (sent as
 * 30 Hz), 8–40 frames long from varying starts, each with a comment line
 * of its own so that content addressing keeps every copy. Up to 1000 files
 * per upload request, one label per request. Returns the names uploaded.
 */
export async function seedArchive(url, n, data) {
  const classes = ['hopBothLegs1hops', 'jogLeftCircle4StepsRstart', 'squat1Reps', 'kickLFront1Reps', 'rotateArmsBothBackward1Reps',
    'grabHighR', 'depositFloorR', 'sneak2StepsLStart', 'throwBasketball', 'elbowToKnee1RepsLelbowStart'];
  const hdm = path.join(data, 'hdm05');
  const sources = classes.map((c) => {
    const file = readdirSync(path.join(hdm, c)).sort()[0];
    const text = readFileSync(path.join(hdm, c, file), 'latin1');
    const lines = text.split(/\r?\n/);
    const header = [];
    const frames = [];
    for (const l of lines) {
      if (/^\d+\s*$/.test(l)) frames.push([]);
      else if (frames.length) { if (l.trim()) frames[frames.length - 1].push(l); } else if (!l.startsWith('#')) header.push(l);
    }
    const every4 = frames.filter((_, i) => i % 4 === 0);
    return { label: c, asf: path.join(hdm, `${file.slice(0, 6)}.asf`), header: header.join('\n'), frames: every4 };
  });
  const names = [];
  const perClass = Math.ceil(n / sources.length);
  for (let c = 0; c < sources.length; c++) {
    const src = sources[c];
    const count = Math.min(perClass, n - c * perClass);
    for (let from = 0; from < count; from += 1000) {
      const form = new FormData();
      for (let i = from; i < Math.min(count, from + 1000); i++) {
        const len = Math.min(src.frames.length, 8 + (i * 7) % 33);
        const start = (i * 5) % Math.max(1, src.frames.length - len + 1);
        let body = `# relmo synthetic copy ${c}-${i}\n${src.header}\n`;
        for (let f = 0; f < len; f++) body += `${f + 1}\n${src.frames[start + f].join('\n')}\n`;
        const name = `syn_${src.label}_${String(i).padStart(4, '0')}.amc`;
        names.push(name);
        form.append('motion', new Blob([body]), name);
      }
      form.append('skeleton', new Blob([readFileSync(src.asf)]), path.basename(src.asf));
      form.append('label', src.label);
      form.append('fps', '30');
      const task = await uploadForm(url, form);
      if (task.duplicates.length) throw new Error(`seed task stored duplicates: ${JSON.stringify(task).slice(0, 500)}`);
    }
  }
  return names;
}

/**
 * Uploads every HDM05 clip of the corpus (66 clips, with their three ASF
 * skeletons and their labels from labels.csv) through the API.
 */
export async function seedHdm05(url, data) {
  const rows = readFileSync(path.join(data, 'labels.csv'), 'utf8').trim().split('\n').slice(1)
    .map((l) => l.split(',')).filter((c) => c[0].startsWith('hdm05/') && c[1] === 'amc');
  const groups = new Map();
  for (const c of rows) {
    const key = `${c[2]}\t${c[5]}`;
    if (!groups.has(key)) groups.set(key, []);
    groups.get(key).push(c[0]);
  }
  const ids = [];
  for (const [key, files] of groups) {
    const [skel, label] = key.split('\t');
    const form = new FormData();
    for (const f of files) form.append('motion', new Blob([readFileSync(path.join(data, f))]), path.basename(f));
    form.append('skeleton', new Blob([readFileSync(path.join(data, skel))]), path.basename(skel));
    form.append('label', label);
    const task = await uploadForm(url, form);
    ids.push(...task.motion_ids);
  }
  return { n: rows.length, ids };
}
