// Shared helpers of the browser tests: start a relmo server on 127.0.0.1,
// launch Debian's headless Chromium through playwright-core, find the test
// data, save screenshots, read canvas pixels.

import { spawn } from 'node:child_process';
import { mkdtempSync, rmSync, mkdirSync, existsSync } from 'node:fs';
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
  await page.goto(url);
  await page.waitForSelector('body[data-ready=true]');
  return { page, context, requests, errors };
}
