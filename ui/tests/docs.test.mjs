// The API docs (Swagger UI at /docs) are air-gapped: opened under a host
// name that is not loopback (Swagger UI's online validator is only skipped
// for localhost), the page renders the spec and makes no request to any
// other host, and nothing on it links or loads from another host.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { startServer, launchBrowser, screenshot } from './helpers.mjs';

// A made-up lab host name that Chromium resolves to the loopback server.
const HOST = 'relmo.lab';

let server, chrome;
before(async () => {
  server = await startServer();
  chrome = await launchBrowser([`--host-resolver-rules=MAP ${HOST} 127.0.0.1`]);
});
after(async () => { await chrome?.close(); await server?.stop(); });

test('/docs under a lab host name asks no other host', async () => {
  const port = new URL(server.url).port;
  const origin = `http://${HOST}:${port}`;
  const context = await chrome.browser.newContext({ viewport: { width: 1280, height: 800 } });
  const page = await context.newPage();
  const requests = [];
  const errors = [];
  page.on('request', (r) => requests.push(r.url()));
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(`${origin}/docs/`);
  // The spec is rendered: the title and the operations of every tag.
  await page.waitForSelector('.information-container .title');
  assert.match(await page.textContent('.information-container .title'), /relmo/);
  await page.waitForSelector('.opblock-tag');
  assert.ok(await page.locator('.opblock').count() > 20, 'the operations are listed');
  // Open one operation (its schemas and examples render) and let the page settle.
  await page.click('#operations-queries-run_query .opblock-summary');
  await page.waitForSelector('#operations-queries-run_query .opblock-body');
  await page.waitForLoadState('networkidle');
  await screenshot(page, 'docs');

  assert.ok(requests.some((u) => u === `${origin}/openapi.json`), `the spec was fetched: ${requests}`);
  const foreign = requests.filter((u) => !u.startsWith(`${origin}/`) && !u.startsWith('data:'));
  assert.deepEqual(foreign, [], 'no request left the server');
  // Nothing on the page names another host: links, images, scripts, styles.
  const named = await page.$$eval('[href], [src], [action]', (els) => els
    .flatMap((e) => ['href', 'src', 'action'].map((a) => e.getAttribute(a)).filter(Boolean)));
  const elsewhere = named.filter((u) => /^([a-z]+:)?\/\//i.test(u) && !u.startsWith(`${origin}/`));
  assert.deepEqual(elsewhere, [], 'no element refers to another host');
  assert.equal(await page.locator('.validator-badge, img[src*="validator"]').count(), 0, 'no validator badge');
  assert.deepEqual(errors, [], 'no page errors');
  await context.close();
});
