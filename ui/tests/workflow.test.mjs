// The interactive loop on the 66 real HDM05 clips (3 performers, 11
// classes): learn a template with a calibrated τ_c, annotate and classify
// at each template's own τ ("none of these" when no class reaches it),
// retrieve the class across the whole library (full DP and keyframe
// preselection, cells computed against the total), play hits side by
// side, tick hits and re-learn; a query that finds only its example and
// the relaxations offered for it; editing a template (features, crop,
// cells) saved with PUT and reloaded; axe-core on every view.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { startServer, launchBrowser, testData, screenshot, inkPixels, openPage, axeCheck, seedHdm05, REPO } from './helpers.mjs';

let server, chrome, data;
before(async () => {
  server = await startServer();
  chrome = await launchBrowser();
  if (!testData().real) return;
  data = path.resolve(REPO, process.env.RELMO_DATA_DIR || '../shared/data');
  await seedHdm05(server.url, data);
}, { timeout: 600_000 });
after(async () => { await chrome?.close(); await server?.stop(); });

const api = async (method, p, body) => {
  const res = await fetch(`${server.url}${p}`, { method, headers: body ? { 'content-type': 'application/json' } : {}, body: body ? JSON.stringify(body) : undefined });
  const text = await res.text();
  if (!res.ok) throw new Error(`${method} ${p}: ${res.status} ${text}`);
  return text ? JSON.parse(text) : null;
};
const byName = async (name) => (await api('GET', `/v1/motions?q=${encodeURIComponent(name)}`)).results.find((m) => m.name === name);

async function openByName(page, name) {
  await page.fill('#lib-search', name);
  await page.waitForFunction(() => document.querySelector('#lib-summary').dataset.total === '1');
  await page.waitForSelector(`#motions li[data-index="0"] .open-btn:text-is("${name}")`);
  await page.click('#motions li[data-index="0"] .open-btn');
  await page.waitForFunction((n) => document.querySelector('#motion-name').textContent.includes(n), name);
  await page.fill('#lib-search', '');
}

const HOPS = ['HDM_bd_hopBothLegs1hops_001_120.amc', 'HDM_bk_hopBothLegs1hops_013_120.amc', 'HDM_dg_hopBothLegs1hops_022_120.amc'];

test('templates, retrieval, open-set results, relaxations, editing — on HDM05', { timeout: 900_000 }, async (t) => {
  if (!data) { t.skip('no shared corpus: this test needs the HDM05 clips'); return; }
  const { page, context, errors } = await openPage(chrome.browser, `${server.url}/`);
  const bodies = [];
  page.on('request', (r) => { if (r.method() === 'POST') bodies.push({ url: r.url(), body: r.postData() }); });
  assert.deepEqual(await axeCheck(page, 'start'), []);

  // ---- learn a hop template from three performers, τ_c calibrated on the other labelled clips
  for (const n of HOPS) {
    await openByName(page, n);
    await page.click('#sel-clear');
    await page.click('#tab-templates');
    await page.click('#tpl-add-sel');
  }
  assert.equal(await page.locator('#tpl-examples li').count(), 3);
  await page.fill('#tpl-name', 'hopBothLegs1hops');
  await page.check('#tpl-calibrate');
  await page.click('#tpl-learn');
  await page.waitForSelector('#templates li');
  await page.waitForFunction(() => /τ/.test(document.querySelector('#tpl-info').textContent));
  const [tpl] = (await api('GET', '/v1/templates')).results;
  const cal = tpl.template.calibration;
  const info = await page.textContent('#tpl-info');
  if (cal) {
    assert.match(info, new RegExp(`τ_c = ${+cal.tau.toFixed(4)} \\(calibrated`), info);
  } else {
    assert.match(info, /τ = 0\.1 \(fixed; /, info);
    console.log(`note: the hop template was not calibrated: ${tpl.calibration_reason}`);
  }
  const ownTau = cal ? cal.tau : 0.1;
  console.log(`hop template: ${tpl.template.matrix.length} columns, own τ ${ownTau}; UI: ${info}`);
  await screenshot(page, 'workflow-template-calibrated');
  assert.deepEqual(await axeCheck(page, 'templates'), []);

  // ---- annotate at the template's own τ (the request carries no τ), classify
  await openByName(page, HOPS[0]);
  await page.click('#annotate');
  await page.waitForFunction(() => /template hit/.test(document.querySelector('#status').textContent));
  const ann = bodies.filter((b) => b.url.endsWith('/v1/annotations')).pop();
  assert.equal(JSON.parse(ann.body).tau, undefined, `annotation uses each template's own τ: ${ann.body}`);
  assert.match(await page.textContent('#status'), /own τ/);
  assert.deepEqual(await page.locator('#curve-legend li').allTextContents(), [`hopBothLegs1hops (τ ${+ownTau.toFixed(3)})`]);
  assert.ok(await page.locator('#ann-hits li').count() >= 1, 'the hop is found in its own clip');
  await page.click('#classify');
  await page.waitForFunction(() => document.querySelector('#class-result').textContent);
  assert.equal(await page.getAttribute('#class-result', 'data-label'), 'hopBothLegs1hops');
  // A clip of another class: the API's open-set answer is "none of these"; so is the UI's.
  let other = null;
  for (const n of ['HDM_bd_lieDownFloor_001_120.amc', 'HDM_bd_rotateArmsBothBackward1Reps_001_120.amc', 'HDM_bd_squat1Reps_001_120.amc']) {
    const m = await byName(n);
    if ((await api('POST', '/v1/classifications', { motion_id: m.id })).label === null) { other = n; break; }
  }
  assert.ok(other, 'some clip of another class reaches no template');
  await openByName(page, other);
  await page.click('#sel-clear');
  await page.click('#classify');
  await page.waitForFunction(() => document.querySelector('#class-result').dataset.label === '');
  assert.match(await page.textContent('#class-result'), /^None of these/);
  assert.equal(await page.locator('#classes li.none-of-these').count(), 1);
  assert.match(await page.textContent('#classes li'), new RegExp(`> τ ${+ownTau.toFixed(3)}`));
  await screenshot(page, 'workflow-none-of-these');

  // ---- retrieval across the library: full DP, then keyframes
  await page.click('#tpl-find');
  await page.waitForSelector('#panel-retrieve:not([hidden])');
  await page.selectOption('#ret-preselect', 'none');
  await page.click('#ret-run');
  await page.waitForFunction(() => document.querySelector('#ret-info').dataset.hits);
  const full = await api('POST', `/v1/templates/${tpl.id}/retrieve`, { preselect: 'none', limit: 100 });
  assert.equal(Number(await page.getAttribute('#ret-info', 'data-hits')), full.hits.length);
  assert.ok(full.hits.length >= 3, `the class is found across the library: ${full.hits.length} hits`);
  assert.equal(full.cells_computed, full.cells_total, 'full DP computes every cell');
  const retInfo = await page.textContent('#ret-info');
  assert.ok(retInfo.includes(`${full.cells_total.toLocaleString('en')} of ${full.cells_total.toLocaleString('en')} cells computed (100.0 %)`), retInfo);
  const rows = await page.locator('#ret-hits li .hit-text').allTextContents();
  const costs = rows.map((r) => Number(r.match(/Δ ([\d.]+)/)[1]));
  for (let i = 1; i < costs.length; i++) assert.ok(costs[i - 1] <= costs[i], `ranked by cost: ${costs}`);
  const names = await Promise.all(full.hits.map(async (h) => (await api('GET', `/v1/motions/${h.motion_id}`)).name));
  rows.forEach((r, i) => assert.ok(r.startsWith(names[i]), `${r} is ${names[i]}`));
  const hopHits = names.filter((n) => n.includes('hopBothLegs')).length;
  console.log(`retrieval (full DP, own τ ${full.tau}): ${full.hits.length} hits, ${hopHits} of them hops; cells ${full.cells_computed}/${full.cells_total}`);
  // each hit plays beside the template's first example
  await page.click('#ret-hits li button[aria-label="play hit 1"]');
  await page.waitForSelector('#compare:not([hidden])');
  await page.waitForTimeout(300);
  assert.ok(await inkPixels(page, '#cmp-query') > 300 && await inkPixels(page, '#cmp-hit') > 300, 'both clips drawn');
  assert.match(await page.textContent('#cmp-hit-cap'), new RegExp(`^hit: ${names[0]}`));
  assert.match(await page.textContent('#cmp-query-cap'), /^example: HDM_bd_hopBothLegs1hops_001_120/);
  const last = full.hits.length;
  await page.click(`#ret-hits li button[aria-label="play hit ${last}"]`);
  await page.waitForFunction((n) => document.querySelector('#cmp-hit-cap').textContent.startsWith(`hit: ${n}`), names[last - 1]);
  await screenshot(page, 'workflow-retrieval-full');
  assert.deepEqual(await axeCheck(page, 'retrieval'), []);

  await page.selectOption('#ret-preselect', 'keyframes');
  await page.click('#ret-run');
  await page.waitForFunction(() => /keyframes/.test(document.querySelector('#ret-info').textContent));
  const kf = await api('POST', `/v1/templates/${tpl.id}/retrieve`, { preselect: 'keyframes', limit: 100 });
  assert.ok(kf.cells_computed < kf.cells_total, `keyframes compute fewer cells (${kf.cells_computed} of ${kf.cells_total})`);
  const kfInfo = await page.textContent('#ret-info');
  assert.ok(kfInfo.includes(`${kf.cells_computed.toLocaleString('en')} of ${kf.cells_total.toLocaleString('en')} cells`), kfInfo);
  console.log(`retrieval (keyframes): ${kf.hits.length} hits; cells ${kf.cells_computed}/${kf.cells_total} (${(100 * kf.cells_computed / kf.cells_total).toFixed(1)} %)`);
  // a τ typed in is sent
  await page.selectOption('#ret-preselect', 'none');
  await page.fill('#ret-tau', String(+(ownTau * 1.5).toFixed(4)));
  await page.click('#ret-run');
  await page.waitForFunction((t) => document.querySelector('#ret-info').textContent.includes(`τ = ${t} ·`), +(ownTau * 1.5).toFixed(4));
  const wide = await api('POST', `/v1/templates/${tpl.id}/retrieve`, { preselect: 'none', limit: 100, tau: +(ownTau * 1.5).toFixed(4) });
  assert.equal(Number(await page.getAttribute('#ret-info', 'data-hits')), wide.hits.length);
  assert.ok(wide.hits.length >= full.hits.length);

  // tick two hits that are not examples, re-learn: the template has 5 examples
  const boxes = page.locator('#ret-hits li:not(.self) input.use');
  assert.ok(await boxes.count() >= 2, 'hits besides the examples');
  await boxes.nth(0).check();
  await boxes.nth(1).check();
  assert.match(await page.textContent('#ret-relearn'), /Add 2 ticked/);
  await page.click('#ret-relearn');
  await page.waitForFunction(() => /re-learnt/.test(document.querySelector('#status').textContent));
  const after = (await api('GET', '/v1/templates')).results;
  assert.equal(after.length, 1, 'the re-learnt template replaces the old one');
  assert.equal(after[0].examples.length, 5);
  assert.notEqual(after[0].id, tpl.id);
  assert.match(await page.textContent('#ret-info'), /5 examples \(was 3\)/);
  await page.click('#ret-run');
  await page.waitForFunction(() => document.querySelector('#ret-info').dataset.hits && /cells computed/.test(document.querySelector('#ret-info').textContent));
  assert.ok(await page.locator('#ret-hits li.self').count() >= 1, 'the new examples are marked among the hits');
  await page.click('#cmp-close');

  // ---- a query that finds only its example, and the relaxations
  let lone = null;
  for (const n of [HOPS[0], 'HDM_bd_squat1Reps_001_120.amc', 'HDM_bd_kickLFront1Reps_001_120.amc', 'HDM_bd_lieDownFloor_001_120.amc']) {
    const m = await byName(n);
    const r = await api('POST', '/v1/queries', { example: { motion_id: m.id, from_frame: 0, to_frame: m.n_frames - 1 }, mode: 'exact', limit: 100 });
    if (r.hits.every((h) => h.motion_id === m.id)) { lone = { n, m, r }; break; }
  }
  assert.ok(lone, 'some whole clip, exact on all features, finds only itself');
  await openByName(page, lone.n);
  await page.click('#tab-query');
  await page.click('#sel-clear');
  await page.selectOption('#mode', 'exact');
  await page.click('#run-query');
  await page.waitForFunction(() => document.querySelector('#relax[data-state=ready]'));
  assert.equal(Number(await page.getAttribute('#query-info', 'data-hits')), lone.r.n_hits);
  const offers = await page.$$eval('#relax-list button', (bs) => bs.map((b) => ({ kind: b.dataset.kind, text: b.textContent, hits: Number(b.dataset.hits) })));
  console.log(`relaxations of an exact whole-clip query on ${lone.n} (${lone.r.n_hits} hit): ${offers.map((o) => o.text).join(' | ')}`);
  for (const k of ['part', 'mismatch', 'mode', 'range']) assert.ok(offers.some((o) => o.kind === k), `a ${k} relaxation is offered`);
  const best = offers.reduce((a, b) => (b.hits > a.hits ? b : a));
  assert.ok(best.hits > lone.r.n_hits, `some relaxation finds more: ${best.text}`);
  await screenshot(page, 'workflow-relaxations');
  assert.deepEqual(await axeCheck(page, 'query-relaxations'), []);
  await page.click(`#relax-list button:text-is("${best.text}")`);
  await page.waitForFunction((n) => document.querySelector('#query-info').dataset.hits === String(n), best.hits);
  assert.ok(await page.locator('#hits li').count() > 1, 'the relaxed query lists more hits');

  // ---- edit the template: legs only, crop, set cells; save; reload
  const cur = after[0];
  await page.click('#tab-templates');
  await page.click(`#templates li[data-id="${cur.id}"] .tpl-open`);
  await page.click('#tpl-edit');
  await page.waitForSelector('#tpl-editor[open]');
  assert.deepEqual(await axeCheck(page, 'editor'), []);
  const ink0 = await inkPixels(page, '#ed-picture');
  await page.click('#tpl-editor button[data-part="legs"]');
  const legs = [15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 29, 30].filter((id) => cur.template.features.includes(id));
  assert.match(await page.textContent('#ed-shape'), new RegExp(`^${legs.length} of ${cur.template.features.length} features`));
  const k = cur.template.matrix.length;
  await page.fill('#ed-from', '2');
  await page.fill('#ed-to', String(k - 3));
  await page.click('#ed-crop');
  assert.match(await page.textContent('#ed-shape'), new RegExp(`× ${k - 4} of ${k} columns`));
  await page.selectOption('#ed-value', '1');
  await page.fill('#ed-cell-features', '15,16');
  await page.fill('#ed-cell-from', '0');
  await page.fill('#ed-cell-to', '3');
  await page.click('#ed-set');
  // and by dragging: the first kept row, columns 5..6, to 0
  await page.selectOption('#ed-value', '0');
  const box = await page.locator('#ed-picture').boundingBox();
  // the editor's layout: a 52 px gutter, 7 px rows from y = 14 (inside a 1 px border)
  const colW = (box.width - 2 - 52) / (k - 4);
  const firstId = legs[0];
  const x = (c) => box.x + 1 + 52 + colW * c;
  const y = box.y + 1 + 14 + 3;
  await page.mouse.move(x(5.5), y);
  await page.mouse.down();
  await page.mouse.move(x(6.5), y);
  await page.mouse.up();
  assert.match(await page.textContent('#ed-info'), /^set 1 feature\(s\) × 2 column\(s\) to 0/);
  const ink1 = await inkPixels(page, '#ed-picture');
  assert.notEqual(ink1, ink0, 'the pictures follow the edits');
  await screenshot(page, 'workflow-editor');
  await page.fill('#ed-name', 'hop (legs)');
  await page.click('#ed-save');
  await page.waitForFunction(() => !document.querySelector('#tpl-editor').open);
  await page.waitForFunction(() => /saved template/.test(document.querySelector('#status').textContent));
  const saved = await api('GET', `/v1/templates/${cur.id}`);
  assert.equal(saved.name, 'hop (legs)');
  assert.deepEqual(saved.template.features, legs);
  assert.equal(saved.template.matrix.length, k - 4);
  assert.deepEqual(saved.template.weights, cur.template.weights.slice(2, k - 2));
  const col = (rec, c, id) => rec.template.matrix[c][rec.template.features.indexOf(id)];
  for (let c = 0; c < k - 4; c++) {
    for (const id of legs) {
      let want = col(cur, c + 2, id);
      if ((id === 15 || id === 16) && c <= 3) want = 1;
      if (id === firstId && (c === 5 || c === 6)) want = 0;
      assert.equal(col(saved, c, id), want, `cell F${id}, column ${c}`);
    }
  }
  // reloaded: the page shows the saved template
  await page.reload();
  await page.waitForSelector('body[data-ready=true]');
  await page.click('#tab-templates');
  await page.waitForSelector(`#templates li[data-id="${cur.id}"]`);
  await page.click(`#templates li[data-id="${cur.id}"] .tpl-open`);
  assert.match(await page.textContent('#tpl-info'), new RegExp(`^hop \\(legs\\): ${legs.length} features × ${k - 4} columns`));
  assert.match(await page.textContent('#tpl-info'), /τ = 0\.1 \(fixed; not calibrated: the template's cells were edited/);
  await page.click('#tpl-edit');
  await page.waitForSelector('#tpl-editor[open]');
  assert.match(await page.textContent('#ed-shape'), new RegExp(`^${legs.length} of ${legs.length} features × ${k - 4} of ${k - 4} columns`));
  await screenshot(page, 'workflow-editor-reloaded');
  await page.click('#ed-cancel');
  await screenshot(page, 'workflow-template-saved');
  assert.deepEqual(await axeCheck(page, 'templates-after-edit'), []);
  // Relaxations the server refuses (422: more mismatches than the
  // example's positions) are shown as "not possible here"; Chromium logs them.
  assert.deepEqual(errors.filter((e) => !/status of 422/.test(e)), [], 'no page errors');
  await context.close();
});
