// The library at archive scale: 5,000 motions (the 66 HDM05 clips and
// 4,934 synthetic crops of them, seeded through the API), searched and
// sorted on the server, drawn as a virtualised list; counts, keyboard
// navigation, the row layout at 1280 and 1920 px, axe-core on the view,
// and the first paint and scrolling measured with the Performance API
// (printed, not asserted beyond very generous bounds: the machine is
// shared and noisy).

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { startServer, launchBrowser, testData, screenshot, openPage, axeCheck, tabStops, seedArchive, seedHdm05, REPO } from './helpers.mjs';

const N = Number(process.env.RELMO_UI_ARCHIVE || 5000);

let server, chrome, seeded;
before(async () => {
  server = await startServer();
  chrome = await launchBrowser();
  const data = testData();
  if (!data.real) return;
  const dir = path.resolve(REPO, process.env.RELMO_DATA_DIR || '../shared/data');
  const t0 = Date.now();
  const real = await seedHdm05(server.url, dir);
  const names = await seedArchive(server.url, N - real.n, dir);
  seeded = { real: real.n, synthetic: names.length, ms: Date.now() - t0 };
  console.log(`seeded ${real.n} HDM05 clips + ${names.length} synthetic copies in ${(seeded.ms / 1000).toFixed(1)} s`);
}, { timeout: 900_000 });
after(async () => { await chrome?.close(); await server?.stop(); });

/** Every motion through the API, in one order (the oracle of the UI's rows). */
async function apiAll(params) {
  const out = [];
  for (let offset = 0; ; offset += 1000) {
    const q = new URLSearchParams({ ...params, offset: String(offset), limit: '1000' });
    const p = await (await fetch(`${server.url}/v1/motions?${q}`)).json();
    out.push(...p.results);
    if (out.length >= p.total || !p.results.length) return { all: out, page: p };
  }
}

/** The names of the rows in the DOM, in row order. */
const rowNames = (page) => page.$$eval('#motions li[data-id]:not([data-id=""])', (ls) => ls
  .map((l) => [Number(l.dataset.index), l.querySelector('.open-btn').textContent])
  .sort((a, b) => a[0] - b[0]).map((x) => x[1]));

const waitRows = (page) => page.waitForFunction(() => {
  const s = document.querySelector('#motions-scroll');
  const rows = [...document.querySelectorAll('#motions li')];
  return rows.length > 0 && rows.every((l) => !l.classList.contains('pending') || Number(l.style.top.slice(0, -2)) > s.scrollTop + s.clientHeight);
});

test('5,000 motions: counts, search, sort, scrolling, keyboard, layout, axe', { timeout: 600_000 }, async (t) => {
  if (!seeded) { t.skip('no shared corpus: the archive test needs the HDM05 clips'); return; }
  const { page, context, errors } = await openPage(chrome.browser, `${server.url}/`);
  const total = (await apiAll({ limit: 1 })).page;
  assert.equal(total.total, N);

  // Counts: motions and total duration, as the API sums them.
  await page.waitForFunction(() => document.querySelector('#lib-summary').dataset.total);
  const summary = await page.textContent('#lib-summary');
  assert.match(summary, new RegExp(`^${N.toLocaleString('en')} motions · `), summary);
  const hms = summary.match(/· ([\d:]+) in all/)[1].split(':').map(Number);
  const secs = hms.reduce((a, v) => a * 60 + v, 0);
  assert.ok(Math.abs(secs - total.total_duration_s) <= 1, `${summary} vs ${total.total_duration_s} s`);
  const labels = await page.locator('#label-filter option').allTextContents();
  assert.equal(labels.length, 1 + total.labels.length);
  assert.ok(labels.includes('hopBothLegs1hops (506)') || labels.some((l) => /^hopBothLegs1hops \(\d+\)$/.test(l)), labels.join());

  // The default order is by name: the first screen equals the API's first rows.
  await waitRows(page);
  const byName = (await apiAll({ sort: 'name' })).all;
  const first = await rowNames(page);
  assert.ok(first.length >= 10 && first.length < 60, `only a screenful of rows is in the DOM (${first.length})`);
  assert.deepEqual(first, byName.slice(0, first.length).map((m) => m.name));

  // First paint after the API answered (Performance API; printed).
  const fp = await page.evaluate(() => performance.getEntriesByName('library-first-paint').map((e) => e.duration));
  console.log(`library first paint after the API answered (ms): ${fp.map((x) => x.toFixed(1)).join(', ')}`);
  assert.ok(fp.length >= 1 && fp[0] < 3000, `first paint ${fp} ms (a very generous bound; the target is 300 ms)`);

  // Layout at 1280 px: one line per field, nothing cut off or outside the panel.
  await screenshot(page, 'archive-1280');
  const layout = async () => page.evaluate(() => {
    const lib = document.querySelector('#motions-scroll').getBoundingClientRect();
    return [...document.querySelectorAll('#motions li[data-id]:not([data-id=""])')].slice(0, 20).map((li) => {
      const r = li.getBoundingClientRect();
      const del = li.querySelector('.del').getBoundingClientRect();
      const name = li.querySelector('.open-btn');
      const skel = li.querySelector('.skel').getBoundingClientRect();
      return { h: r.height, inside: del.right <= lib.right + 0.5 && skel.right <= lib.right + 0.5 && del.left >= lib.left,
        delVisible: del.width > 10 && del.height > 10, nameOneLine: name.getBoundingClientRect().height < 24, skelW: skel.width };
    });
  });
  for (const w of [1280, 1920]) {
    await page.setViewportSize({ width: w, height: w === 1280 ? 800 : 1080 });
    await page.waitForTimeout(100);
    for (const r of await layout()) {
      assert.equal(r.h, 44, `rows keep their height at ${w} px`);
      assert.ok(r.inside && r.delVisible && r.nameOneLine && r.skelW > 20, `row layout at ${w} px: ${JSON.stringify(r)}`);
    }
    await screenshot(page, `archive-${w}`);
  }
  await page.setViewportSize({ width: 1280, height: 800 });

  // axe-core on the library view.
  assert.deepEqual(await axeCheck(page, 'archive-library'), [], 'no serious or critical accessibility violations');

  // Scroll through the whole list: long tasks (Performance API) and frame gaps.
  const scroll = await page.evaluate(async () => {
    const s = document.querySelector('#motions-scroll');
    const long = [];
    const obs = new PerformanceObserver((l) => { for (const e of l.getEntries()) long.push(e.duration); });
    obs.observe({ type: 'longtask', buffered: false });
    const gaps = [];
    let last = performance.now();
    const steps = 120;
    for (let i = 1; i <= steps; i++) {
      s.scrollTop = (s.scrollHeight - s.clientHeight) * (i / steps);
      await new Promise((r) => requestAnimationFrame(r));
      const now = performance.now();
      gaps.push(now - last);
      last = now;
    }
    await new Promise((r) => setTimeout(r, 300));
    obs.disconnect();
    gaps.sort((a, b) => a - b);
    return { long, maxRender: Number(document.querySelector('#motions').dataset.maxRenderMs), maxGap: gaps[gaps.length - 1], p95Gap: gaps[Math.floor(gaps.length * 0.95)], medianGap: gaps[gaps.length >> 1], domRows: document.querySelectorAll('#motions li').length };
  });
  console.log(`scrolling 5,000 rows top to bottom in 120 steps: long tasks ${scroll.long.length} (max ${scroll.long.length ? Math.max(...scroll.long).toFixed(1) : 0} ms), frame gap median ${scroll.medianGap.toFixed(1)} ms, p95 ${scroll.p95Gap.toFixed(1)} ms, max ${scroll.maxGap.toFixed(1)} ms, rows in the DOM ${scroll.domRows}; the list's own longest render ${scroll.maxRender} ms`);
  assert.ok(scroll.domRows < 80, 'the list stays virtual');
  assert.ok(scroll.long.every((d) => d < 1000), `no task blocked for a second (very generous; the target is 50 ms): ${scroll.long}`);
  await waitRows(page);
  const last = await rowNames(page);
  assert.deepEqual(last.slice(-3), byName.slice(-3).map((m) => m.name), 'the last rows are the last names');
  await screenshot(page, 'archive-scrolled-end');

  // Sort by each key and order: the first rows are the API's.
  for (const [sort, order] of [['duration', 'desc'], ['duration', 'asc'], ['label', 'asc'], ['created', 'desc'], ['name', 'desc']]) {
    await page.selectOption('#lib-sort', sort);
    const want = order === 'desc' ? 'desc' : 'asc';
    if ((await page.getAttribute('#lib-order', 'data-order')) !== want) await page.click('#lib-order');
    await page.waitForFunction(() => document.querySelector('#motions-scroll').scrollTop === 0);
    const oracle = (await apiAll({ sort, order })).all.map((m) => m.name);
    await page.waitForFunction((n) => document.querySelector('#motions li[data-index="0"] .open-btn')?.textContent === n, oracle[0]);
    await waitRows(page);
    const got = await rowNames(page);
    assert.deepEqual(got, oracle.slice(0, got.length), `${sort} ${order}`);
  }
  const durs = (await apiAll({ sort: 'duration', order: 'asc' })).all.map((m) => m.duration_s);
  for (let i = 1; i < durs.length; i++) assert.ok(durs[i - 1] <= durs[i], 'the API sorts by duration');
  await page.click('#lib-order'); // back to ascending
  await page.selectOption('#lib-sort', 'name');

  // Search by name and by label: counts and rows as the API gives them.
  for (const q of ['HDM_bk_squat', 'rotatearms', 'syn_kick']) {
    await page.fill('#lib-search', q);
    const oracle = await apiAll({ q, sort: 'name' });
    await page.waitForFunction((n) => document.querySelector('#lib-summary').dataset.total === String(n), oracle.page.total);
    assert.ok(oracle.page.total > 0, q);
    assert.match(await page.textContent('#lib-summary'), new RegExp(`^${oracle.page.total.toLocaleString('en')} motions? found`));
    await waitRows(page);
    const got = await rowNames(page);
    assert.deepEqual(got, oracle.all.slice(0, got.length).map((m) => m.name), q);
    for (const m of oracle.all) assert.ok(m.name.toLowerCase().includes(q.toLowerCase()) || (m.label || '').toLowerCase().includes(q.toLowerCase()), `${q}: ${m.name}`);
  }
  await page.fill('#lib-search', 'HDM_bk_squat');
  await page.waitForFunction(() => document.querySelector('#lib-summary').dataset.total === '2');
  await screenshot(page, 'archive-search');
  await page.fill('#lib-search', 'no such motion anywhere');
  await page.waitForFunction(() => document.querySelector('#lib-summary').dataset.total === '0');
  assert.equal(await page.isVisible('#motions-empty'), true);
  await page.fill('#lib-search', '');
  await page.selectOption('#label-filter', 'squat1Reps');
  const squats = (await apiAll({ label: 'squat1Reps', sort: 'name' })).page.total;
  await page.waitForFunction((n) => document.querySelector('#lib-summary').dataset.total === String(n), squats);
  await page.selectOption('#label-filter', '');
  await page.waitForFunction((n) => document.querySelector('#lib-summary').dataset.total === String(n), N);

  // Keyboard: Tab reaches the list, ↓/End/Home move, Enter opens.
  await waitRows(page);
  await page.focus('#motions li[data-index="0"] .open-btn');
  for (let i = 0; i < 5; i++) await page.keyboard.press('ArrowDown');
  assert.equal(await page.evaluate(() => document.activeElement.closest('li').dataset.index), '5');
  await page.keyboard.press('End');
  await page.waitForFunction((n) => document.activeElement.closest('li')?.dataset.index === String(n - 1), N);
  await page.waitForFunction(() => document.activeElement.closest('li')?.classList.contains('pending') === false);
  assert.equal(await page.evaluate(() => document.activeElement.textContent), byName[N - 1].name);
  await page.keyboard.press('Home');
  await page.keyboard.press('ArrowDown');
  await page.keyboard.press('Enter');
  await page.waitForFunction((n) => document.querySelector('#motion-name').textContent.includes(n), byName[1].name);
  assert.equal(await page.evaluate(() => document.querySelector('#motions li.open').dataset.index), '1');
  assert.equal(await page.evaluate(() => document.activeElement.closest('li')?.dataset.index), '1', 'focus stays on the row');
  // Only one row is in the tab order: Tab goes from its open to its delete button, then on.
  await page.keyboard.press('Tab');
  assert.match(await page.evaluate(() => document.activeElement.getAttribute('aria-label')), /^delete /);
  await page.keyboard.press('Tab');
  assert.equal(await page.evaluate(() => document.activeElement.closest('#motions')), null, 'Tab leaves the list');

  // Focus order over the page: header, library, motion view, side panel.
  // (up to the point where Tab wraps around to the top again)
  const all = await tabStops(page, 60);
  const wrap = all.findIndex((s, i) => i > 0 && s && all[0] && s.section === all[0].section && s.name === all[0].name);
  const stops = (wrap > 0 ? all.slice(0, wrap) : all).filter(Boolean);
  console.log(`focus order (${stops.length} stops): ${stops.map((s) => `${s.section}:${s.id || s.cls || s.tag}`).join(' ')}`);
  assert.ok(stops.some((s) => s.section === 'side'), 'Tab reaches the side panel');
  const order = ['header', 'library', 'motion', 'side'];
  let at = 0;
  for (const s of stops) {
    const k = order.indexOf(s.section);
    assert.ok(k >= at, `focus order goes header → library → motion → side: ${JSON.stringify(s)} after ${order[at]}`);
    at = k;
    assert.ok(s.visible, `focused element is visible: ${JSON.stringify(s)}`);
    assert.ok(s.outline, `focused element shows its focus: ${JSON.stringify(s)}`);
    assert.ok(s.name, `focused element has a name: ${JSON.stringify(s)}`);
  }
  assert.equal(stops.filter((s) => s.cls === 'open-btn').length, 1, 'one library row in the tab order');
  assert.deepEqual(errors, [], 'no page errors');
  await context.close();
});
