// Query by example and motion templates in a real browser: upload several
// real clips by drag and drop, select a range, pick the legs on the body
// diagram, run a query and see ranked hits including the example; learn
// templates from hits and selections, see one drawn, annotate a motion and
// see Δ curves and hits, play a hit, classify.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import path from 'node:path';
import { startServer, launchBrowser, testData, screenshot, inkPixels, colourPixels, openPage } from './helpers.mjs';

let server, chrome;
before(async () => { server = await startServer(); chrome = await launchBrowser(); });
after(async () => { await chrome?.close(); await server?.stop(); });

/** Drops files on the drop zone as a real drag and drop would. */
async function dropFiles(page, files) {
  const payload = files.map((f) => ({ name: path.basename(f), b64: readFileSync(f).toString('base64') }));
  const dt = await page.evaluateHandle((items) => {
    const t = new DataTransfer();
    for (const { name, b64 } of items) {
      const bin = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
      t.items.add(new File([bin], name));
    }
    return t;
  }, payload);
  await page.dispatchEvent('#drop', 'dragover', { dataTransfer: dt });
  await page.dispatchEvent('#drop', 'drop', { dataTransfer: dt });
}

async function openByName(page, name) {
  await page.click(`#motions button.open-btn:text-is("${name}")`);
  await page.waitForFunction((n) => document.querySelector('#motion-name').textContent.includes(n), name);
}

test('query by example, templates, annotation, classification', async () => {
  const data = testData();
  const { page, context, errors } = await openPage(chrome.browser, `${server.url}/`);

  // Drop the ASF and every clip at once: one task for them all.
  const clips = [...data.hop, ...(data.other ? [data.other] : [])];
  await dropFiles(page, [data.asf, ...clips]);
  await page.waitForSelector('#tasks li[data-state]');
  assert.equal(await page.getAttribute('#tasks li', 'data-state'), 'succeeded', await page.textContent('#tasks li'));
  await page.waitForFunction((n) => document.querySelectorAll('#motions li').length === n, clips.length);

  // Open the first hop, select its middle, choose the legs on the body diagram.
  const first = path.basename(data.hop[0]);
  await openByName(page, first);
  const n = Number(await page.textContent('#n-frames'));
  const [a, b] = data.real ? [Math.floor(n * 0.2), Math.floor(n * 0.8)] : [0, n - 1];
  await page.fill('#sel-from', String(a));
  await page.fill('#sel-to', String(b));
  await page.locator('#sel-to').dispatchEvent('change');
  assert.match(await page.textContent('#sel-info'), new RegExp(`^${b - a + 1} frames`));
  await page.click('#body .part[data-part=left-leg]');
  await page.click('#body .part[data-part=right-leg]');
  assert.equal(await page.getAttribute('#body .part[data-part=left-leg]', 'aria-checked'), 'true');
  assert.ok(await page.isChecked('input[name=part][value=right-leg]'), 'the diagram ticks the checkbox');
  await page.selectOption('#mode', 'adaptive');

  // Run the query: ranked hits, the example among them.
  await page.click('#run-query');
  await page.waitForFunction(() => document.querySelector('#hits li') || document.querySelector('#status.error'));
  assert.equal(await page.locator('#status.error').count(), 0, await page.textContent('#status'));
  const hits = page.locator('#hits li');
  const nHits = await hits.count();
  assert.ok(nHits >= 1, 'at least one hit');
  assert.match(await page.textContent('#query-info'), new RegExp(`^${nHits} hit`));
  assert.match(await page.textContent('#query-info'), /left-leg\+right-leg, adaptive/);
  assert.ok(await page.locator('#hits li.self').count() >= 1, 'the example itself is a hit');
  const scores = await hits.evaluateAll((ls) => ls.map((l) => Number(l.textContent.match(/score (-?[\d.]+)/)[1])));
  for (let i = 1; i < scores.length; i++) assert.ok(scores[i - 1] >= scores[i], `hits are ranked by score: ${scores}`);

  // Play a hit side by side with the query.
  await page.click('#hits li button[aria-label="play hit 1"]');
  await page.waitForSelector('#compare:not([hidden])');
  await page.waitForTimeout(300);
  assert.ok(await inkPixels(page, '#cmp-query') > 300, 'query clip drawn');
  assert.ok(await inkPixels(page, '#cmp-hit') > 300, 'hit clip drawn');
  assert.match(await page.textContent('#cmp-hit-cap'), /score/);
  await screenshot(page, 'query-hits');
  await page.click('#cmp-toggle');

  // Templates: the hop class from the checked hits that are hops plus the
  // second hop's whole range; a second class from the other clip.
  await page.click('#tab-templates');
  const hopNames = data.hop.map((f) => path.basename(f));
  await page.click('#tab-query');
  const selfBox = page.locator('#hits li.self input.use').first();
  await selfBox.check();
  await page.click('#tab-templates');
  await page.click('#tpl-add-hits');
  if (data.hop.length > 1) {
    await openByName(page, hopNames[1]);
    await page.click('#sel-clear');
    await page.click('#tpl-add-sel');
  }
  const nEx = await page.locator('#tpl-examples li').count();
  assert.equal(nEx, data.hop.length, 'one example per hop clip');
  await page.fill('#tpl-name', 'hop');
  await page.click('#tpl-learn');
  await page.waitForSelector('#templates li');
  assert.match(await page.textContent('#templates li'), /hop.*frames, \d+ ex\., τ 0\.1/);
  assert.ok(await inkPixels(page, '#tpl-picture') > 1000, 'the template is drawn');
  assert.ok(await colourPixels(page, '#tpl-picture', [0, 0, 0], 10) > 100, 'with black (0) cells');
  assert.ok(await colourPixels(page, '#tpl-picture', [255, 255, 255], 10) > 100, 'and white (1) cells');
  if (data.other) {
    await openByName(page, path.basename(data.other));
    await page.click('#sel-clear');
    await page.click('#tpl-add-sel');
    await page.fill('#tpl-name', 'rotateArms');
    await page.click('#tpl-learn');
    await page.waitForFunction(() => document.querySelectorAll('#templates li').length === 2);
  }

  // Annotate the first hop: Δ curves, τ, hits on the timeline.
  await openByName(page, first);
  await page.click('#annotate');
  await page.waitForSelector('#curves-box:not([hidden])');
  await page.waitForFunction(() => document.querySelector('#status').textContent.includes('template hit'));
  assert.ok(await colourPixels(page, '#curves', [0x1f, 0x5f, 0xbf], 30) > 20, 'the first curve is drawn');
  assert.ok(await colourPixels(page, '#curves', [0xd3, 0x54, 0x00], 30) > 20, 'the τ line is drawn');
  const legend = await page.locator('#curve-legend li').allTextContents();
  assert.deepEqual(legend, data.other ? ['hop (τ 0.1)', 'rotateArms (τ 0.1)'] : ['hop (τ 0.1)'], 'each class at its own τ (uncalibrated: 0.1)');
  const annHits = await page.locator('#ann-hits li').allTextContents();
  assert.ok(annHits.some((t) => t.includes('hop')), `a hop hit in its own training clip: ${annHits}`);
  assert.ok(!annHits.some((t) => t.includes('rotateArms')), 'no rotateArms hit in a hop');
  assert.match(await page.textContent('#status'), new RegExp(`^${annHits.length} template hit`));
  await screenshot(page, 'templates-annotated');

  // Click a template hit: the player jumps into it and plays.
  await page.click('#ann-hits li button');
  await page.waitForFunction(() => /pause/.test(document.querySelector('#play').textContent));
  await page.click('#play');

  // Classify the whole clip: hop first.
  await page.click('#sel-clear');
  await page.click('#classify');
  await page.waitForSelector('#classes li');
  const ranking = await page.locator('#classes li').allTextContents();
  assert.match(ranking[0], /^hop · Δ /);
  assert.equal(ranking.length, data.other ? 2 : 1);
  await screenshot(page, 'templates-classified');
  // The relaxations offered for a query may include some the server
  // refuses (more mismatches than the example has positions: 422, shown
  // as "not possible here"); Chromium logs those refusals.
  assert.deepEqual(errors.filter((e) => !/status of 422/.test(e)), [], 'no page errors');
  await context.close();
});
