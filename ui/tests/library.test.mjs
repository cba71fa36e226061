// Library and motion view in a real browser: upload a real clip through the
// file input, see it listed, open it, play (the playhead advances), scrub
// with the keyboard, hover the feature matrix, delete it; every request
// stays on the server's own host.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { startServer, launchBrowser, testData, screenshot, inkPixels, openPage } from './helpers.mjs';

let server, chrome;
before(async () => { server = await startServer(); chrome = await launchBrowser(); });
after(async () => { await chrome?.close(); await server?.stop(); });

const frame = (page) => page.$eval('#frame', (e) => Number(e.textContent));

test('upload, play, scrub, delete', async () => {
  const data = testData();
  const { page, context, requests, errors } = await openPage(chrome.browser, `${server.url}/`);
  assert.match(await page.title(), /relmo/);
  assert.equal(await page.locator('#motions li').count(), 0, 'a fresh server has no motions');

  // Upload one clip with its ASF and a label, through the file input.
  await page.fill('#up-label', 'hop');
  await page.setInputFiles('#file-input', [data.asf, data.hop[0]]);
  await page.waitForSelector('#tasks li[data-state]');
  assert.equal(await page.getAttribute('#tasks li', 'data-state'), 'succeeded', await page.textContent('#tasks li'));
  assert.match(await page.textContent('#tasks li'), /1 stored/);
  const rows = page.locator('#motions li');
  await rows.first().waitFor();
  assert.equal(await rows.count(), 1);
  const name = path.basename(data.hop[0]);
  const row = await rows.first().innerText();
  assert.ok(row.includes(name), `library row shows the file name: ${row}`);
  assert.ok(row.includes('hop'), 'and the label');
  assert.ok(row.includes('120'), 'and the frame rate');
  const meta = await (await page.request.get(`${server.url}/v1/motions`)).json();
  const rec = meta.results[0];
  assert.ok(row.includes(rec.skeleton_name), 'and the skeleton');
  assert.ok(row.includes(rec.duration_s.toFixed(1)), 'and the duration');

  // Filter by label: the server's label list, then the filtered page.
  assert.deepEqual(await page.locator('#label-filter option').allTextContents(), ['all labels', 'hop (1)']);
  assert.match(await page.textContent('#lib-summary'), new RegExp(`^1 motion · 0:0${Math.round(rec.duration_s)} in all$`));
  await page.selectOption('#label-filter', 'hop');
  await page.waitForFunction(() => document.querySelector('#label-filter').value === 'hop');
  assert.equal(await rows.count(), 1);

  // Open it: player, timeline with the feature matrix.
  await page.click(`#motions li button.open-btn`);
  await page.waitForFunction(() => document.querySelector('#n-frames').textContent !== '0');
  assert.equal(Number(await page.textContent('#n-frames')), rec.n_frames);
  assert.ok(await inkPixels(page, '#player') > 500, 'the skeleton is drawn');
  assert.ok(await inkPixels(page, '#timeline') > 2000, 'the feature matrix is drawn');
  assert.equal(await frame(page), 0);

  // Hover the matrix: a feature name shows up.
  const box = await page.locator('#timeline').boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + 16);
  assert.match(await page.textContent('#hover'), /^F\d+ /);

  // Keyboard: → one frame, Shift+→ ten, ← one back.
  await page.locator('#player').click(); // focus leaves the inputs
  await page.keyboard.press('ArrowRight');
  assert.equal(await frame(page), 1);
  await page.keyboard.press('Shift+ArrowRight');
  assert.equal(await frame(page), Math.min(11, rec.n_frames - 1));
  await page.keyboard.press('ArrowLeft');
  assert.equal(await frame(page), Math.min(11, rec.n_frames - 1) - 1);
  await screenshot(page, 'library-opened');

  // Space plays: the playhead advances.
  await page.keyboard.press('Home');
  const start = await frame(page);
  await page.keyboard.press('Space');
  assert.match(await page.textContent('#play'), /pause/);
  await page.waitForFunction((s) => Number(document.querySelector('#frame').textContent) > s + 3 || Number(document.querySelector('#frame').textContent) === Number(document.querySelector('#n-frames').textContent) - 1, start);
  await screenshot(page, 'library-playing');
  await page.keyboard.press('Space');
  await page.waitForFunction(() => /play/.test(document.querySelector('#play').textContent));
  const paused = await frame(page);
  assert.ok(paused > start, `playing moved the playhead (${start} → ${paused})`);

  // Speed control and the scrub bar.
  await page.selectOption('#speed', '2');
  await page.$eval('#scrub', (e, v) => { e.value = String(v); e.dispatchEvent(new Event('input', { bubbles: true })); }, Math.floor(rec.n_frames / 2));
  assert.equal(await frame(page), Math.floor(rec.n_frames / 2));

  // A second viewport size keeps everything visible.
  await page.setViewportSize({ width: 1440, height: 900 });
  await screenshot(page, 'library-1440x900');
  for (const sel of ['#library', '#motion', '#side', '#play', '#timeline']) {
    const b = await page.locator(sel).boundingBox();
    assert.ok(b && b.x >= 0 && b.x + b.width <= 1441, `${sel} fits the width`);
  }

  // Delete it.
  await page.click('#motions li button[aria-label^="delete"]');
  await page.waitForFunction(() => document.querySelectorAll('#motions li').length === 0);
  const after = await (await page.request.get(`${server.url}/v1/motions`)).json();
  assert.equal(after.total, 0, 'the motion is gone from the server too');

  // The air gap: every request went to this server.
  const origin = new URL(server.url).origin;
  const foreign = requests.filter((u) => !u.startsWith(origin) && !u.startsWith('data:'));
  assert.deepEqual(foreign, [], 'no request left the server');
  assert.deepEqual(errors, [], 'no page errors');
  await context.close();
});

test('a bad upload shows the server error and stores nothing', async () => {
  const data = testData();
  const { page, context } = await openPage(chrome.browser, `${server.url}/`);
  await page.setInputFiles('#file-input', [data.hop[0]]); // AMC without its ASF
  await page.waitForFunction(() => document.querySelector('#status').classList.contains('error'));
  assert.match(await page.textContent('#status'), /ASF/);
  await page.setInputFiles('#file-input', [{ name: 'broken.bvh', mimeType: 'text/plain', buffer: Buffer.from('HIERARCHY\nROOT Hips\n{\n') }]);
  await page.waitForSelector('#tasks li[data-state=failed]');
  assert.match(await page.textContent('#tasks li'), /broken\.bvh/);
  assert.equal(await page.locator('#motions li').count(), 0);
  await context.close();
});
