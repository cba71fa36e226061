// relmo's browser UI: library, motion view (3-D playback + feature matrix),
// query by example, motion templates. Plain ES modules, no build step; every
// request goes to this server's /v1 API.

import * as api from './api.js';
import { $, el, fmtTime, status } from './util.js';
import { Player } from './player.js';
import { Timeline, drawTemplate, drawCurves } from './plots.js';
import { Library, fmtDuration } from './library.js';
import { relaxations, isExample } from './relax.js';
import { TemplateEditor } from './editor.js';

const state = {
  featureSet: null,
  motion: null, // the open MotionRecord
  traj: new Map(), // motion id → trajectories (cache)
  selection: null, // [from, to] native frames
  hits: [],
  examples: [], // {motion_id, from_frame, to_frame, name}
  templates: [],
  template: null,
  annotation: null,
  retrieval: null, // {template, hits} of the last retrieval
};

const fail = (e) => { console.error(e); status(e.message || String(e), true); };

// ---------- library ----------

let library;

/** The library's search, label filter and order, as `GET /v1/motions` parameters. */
function libraryParams() {
  const p = { sort: $('#lib-sort').value, order: $('#lib-order').dataset.order };
  const q = $('#lib-search').value.trim();
  const label = $('#label-filter').value;
  if (q) p.q = q;
  if (label) p.label = label;
  return p;
}

/** Shows the counts of a page and the label filter's options. */
function onLibraryPage(page) {
  const sel = $('#label-filter');
  const label = sel.value;
  const labels = page.labels.map((l) => l.label);
  if (label && !labels.includes(label)) labels.push(label);
  const same = sel.options.length === labels.length + 1 && labels.every((l, i) => sel.options[i + 1].value === l);
  if (!same) {
    sel.replaceChildren(el('option', { value: '', text: 'all labels' }),
      ...page.labels.map((l) => el('option', { value: l.label, text: `${l.label} (${l.n_motions})`, selected: l.label === label })));
    sel.value = label;
  }
  const p = libraryParams();
  const filtered = p.q || p.label;
  const n = page.total.toLocaleString('en');
  $('#lib-summary').textContent = `${n} motion${page.total === 1 ? '' : 's'}${filtered ? ' found' : ''} · ${fmtDuration(page.total_duration_s)} in all`;
  $('#lib-summary').dataset.total = String(page.total);
  $('#motions-empty').hidden = page.total > 0;
  $('#motions-empty').textContent = filtered ? 'No motion matches the search.' : 'No motions yet: upload some above.';
}

async function refreshLibrary({ keepScroll = true } = {}) {
  if (keepScroll) await library.reload(); else await library.reset(libraryParams());
}

async function removeMotion(m) {
  if (!window.confirm(`Delete ${m.name}?`)) return;
  try {
    await api.deleteMotion(m.id);
    state.traj.delete(m.id);
    if (state.motion && state.motion.id === m.id) state.motion = null;
    status(`deleted ${m.name}`);
    await refreshLibrary();
  } catch (e) { fail(e); }
}

/** Groups dropped files into upload requests: each AMC with the ASF whose name prefixes it (else the only/first ASF); BVH files on their own. */
function planUploads(files) {
  const ext = (f) => f.name.split('.').pop().toLowerCase();
  const asfs = files.filter((f) => ext(f) === 'asf');
  const amcs = files.filter((f) => ext(f) === 'amc');
  const bvhs = files.filter((f) => ext(f) === 'bvh' || ext(f) === 'c3d');
  const other = files.filter((f) => !['asf', 'amc', 'bvh', 'c3d'].includes(ext(f)));
  if (other.length) throw new Error(`not a motion file: ${other.map((f) => f.name).join(', ')} (expected .amc, .asf, .bvh or .c3d)`);
  if (amcs.length && !asfs.length) throw new Error('AMC files need their ASF skeleton: drop the .asf together with the .amc files');
  const groups = new Map();
  for (const a of amcs) {
    const stem = (f) => f.name.replace(/\.asf$/i, '').toLowerCase();
    const best = asfs.filter((s) => a.name.toLowerCase().startsWith(stem(s)))
      .sort((x, y) => stem(y).length - stem(x).length)[0] || asfs[0];
    if (!groups.has(best)) groups.set(best, []);
    groups.get(best).push(a);
  }
  const plans = [...groups].map(([skel, motions]) => ({ skel, motions }));
  // BVH and C3D files carry what they need (C3D: the server picks the marker map that fits).
  if (bvhs.length) plans.push({ skel: null, motions: bvhs });
  return plans;
}

async function uploadFiles(fileList) {
  const files = [...fileList];
  if (!files.length) return;
  let plans;
  try { plans = planUploads(files); } catch (e) { fail(e); return; }
  const label = $('#up-label').value.trim();
  const fps = $('#up-fps').value.trim();
  await Promise.all(plans.map(async ({ skel, motions }) => {
    const form = new FormData();
    for (const m of motions) form.append('motion', m, m.name);
    if (skel) form.append('skeleton', skel, skel.name);
    if (label) form.append('label', label);
    if (fps) form.append('fps', fps);
    const li = el('li', {}, el('span', { text: `${motions.length} file(s): uploading…` }), el('progress', { max: motions.length, value: 0 }));
    $('#tasks').prepend(li);
    try {
      let task = await api.upload(form);
      li.dataset.task = task.id;
      while (task.state === 'enqueued' || task.state === 'processing') {
        li.firstChild.textContent = `task ${task.id}: ${task.state} ${task.progress.done}/${task.progress.total}`;
        li.querySelector('progress').value = task.progress.done;
        await new Promise((r) => setTimeout(r, 150));
        task = await api.getTask(task.id);
      }
      li.querySelector('progress').value = task.progress.total;
      const errs = task.errors.map((e) => `${e.file}${e.line ? `:${e.line}` : ''}: ${e.message}`);
      li.firstChild.textContent = `task ${task.id}: ${task.state} — ${task.motion_ids.length} stored, ${task.duplicates.length} duplicate(s)${errs.length ? `; ${errs.join('; ')}` : ''}`;
      li.dataset.state = task.state;
      if (task.state === 'failed') status(`upload failed: ${errs.join('; ')}`, true);
      else status(`stored ${task.motion_ids.length + task.duplicates.length} motion(s)`);
    } catch (e) {
      li.firstChild.textContent = `upload failed: ${e.message}`;
      li.dataset.state = 'failed';
      fail(e);
    }
  }));
  await refreshLibrary();
}

function setupLibrary() {
  const drop = $('#drop');
  $('#file-input').addEventListener('change', (e) => { uploadFiles(e.target.files); e.target.value = ''; });
  drop.addEventListener('dragover', (e) => { e.preventDefault(); drop.classList.add('over'); });
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => { e.preventDefault(); drop.classList.remove('over'); uploadFiles(e.dataTransfer.files); });
  drop.addEventListener('keydown', (e) => { if (e.key === 'Enter' || e.key === ' ') { e.preventDefault(); $('#file-input').click(); } });
  library = new Library($('#motions-scroll'), $('#motions'), {
    fetchPage: (params, offset, limit) => api.motionPage({ ...params, offset, limit }),
    onOpen: (m) => openMotion(m.id).catch(fail),
    onDelete: (m) => removeMotion(m),
    onPage: onLibraryPage,
  });
  let timer = 0;
  // Any new listing replaces a search still waiting for its debounce (it
  // reads the search box too): a late one would list again from the top
  // under the user's keyboard.
  const again = () => { clearTimeout(timer); refreshLibrary({ keepScroll: false }).catch(fail); };
  $('#lib-search').addEventListener('input', () => { clearTimeout(timer); timer = setTimeout(again, 200); });
  $('#lib-search').addEventListener('keydown', (e) => { if (e.key === 'Enter') again(); });
  $('#label-filter').addEventListener('change', again);
  $('#lib-sort').addEventListener('change', again);
  $('#lib-order').addEventListener('click', () => {
    const b = $('#lib-order');
    const desc = b.dataset.order !== 'desc';
    b.dataset.order = desc ? 'desc' : 'asc';
    b.textContent = desc ? '↓ descending' : '↑ ascending';
    b.title = desc ? 'click for ascending' : 'click for descending';
    again();
  });
}

// ---------- motion view ----------

let player, timeline, cmpQuery, cmpHit, editor;

async function trajOf(id) {
  if (!state.traj.has(id)) state.traj.set(id, await api.trajectories(id));
  return state.traj.get(id);
}

async function openMotion(id) {
  status('loading…');
  const [rec, traj, feats, segs] = await Promise.all([api.getMotion(id), trajOf(id), api.features(id), api.segments(id)]);
  state.motion = rec;
  state.selection = null;
  state.annotation = null;
  $('#curves-box').hidden = true;
  $('#motion-name').textContent = `— ${rec.name}${rec.label ? ` (${rec.label})` : ''}`;
  $('#motion-name').classList.remove('muted');
  library.setOpen(id);
  player.pause();
  player.load(traj);
  const scrub = $('#scrub');
  scrub.max = String(Math.max(0, traj.positions.length - 1));
  $('#n-frames').textContent = String(traj.positions.length);
  timeline.marks = [];
  timeline.load(feats, segs, state.featureSet);
  setSelection(null);
  updatePlayButton();
  status(`opened ${rec.name}: ${rec.n_frames} frames at ${rec.fps} Hz`);
}

function onFrame(f) {
  $('#frame').textContent = String(f);
  $('#scrub').value = String(f);
  if (state.motion) $('#time').textContent = fmtTime(f / state.motion.fps);
  timeline.playhead = f;
  timeline.draw();
  if (!player.playing) updatePlayButton();
}

function updatePlayButton() {
  $('#play').textContent = player.playing ? '❚❚ pause' : '▶ play';
  $('#play').setAttribute('aria-pressed', String(player.playing));
}

function setSelection(sel) {
  const n = player.nFrames;
  if (sel) {
    let [a, b] = sel;
    a = Math.max(0, Math.min(n - 1, a)); b = Math.max(0, Math.min(n - 1, b));
    if (a > b) [a, b] = [b, a];
    sel = [a, b];
  }
  state.selection = sel;
  timeline.selection = sel;
  timeline.draw();
  const [a, b] = sel || [0, Math.max(0, n - 1)];
  $('#sel-from').value = String(a);
  $('#sel-to').value = String(b);
  const fps = state.motion ? state.motion.fps : 1;
  $('#sel-info').textContent = state.motion ? `${b - a + 1} frames, ${((b - a + 1) / fps).toFixed(2)} s${sel ? '' : ' (whole)'}` : '';
}

function currentRange() {
  const n = player.nFrames;
  return state.selection || [0, Math.max(0, n - 1)];
}

function setupMotion() {
  player = new Player($('#player'), onFrame);
  timeline = new Timeline($('#timeline'), {
    onSeek: (f) => player.seek(f),
    onSelect: (a, b) => setSelection([a, b]),
    onHover: (t) => { $('#hover').textContent = t || '\u00a0'; $('#timeline').title = t; },
  });
  $('#play').addEventListener('click', () => { player.toggle(); updatePlayButton(); });
  $('#scrub').addEventListener('input', (e) => player.seek(Number(e.target.value)));
  $('#speed').addEventListener('change', (e) => { player.speed = Number(e.target.value); });
  $('#sel-start').addEventListener('click', () => { const [, b] = currentRange(); setSelection([player.frame, Math.max(b, player.frame)]); });
  $('#sel-end').addEventListener('click', () => { const [a] = currentRange(); setSelection([Math.min(a, player.frame), player.frame]); });
  $('#sel-clear').addEventListener('click', () => setSelection(null));
  for (const id of ['#sel-from', '#sel-to']) {
    $(id).addEventListener('change', () => setSelection([Number($('#sel-from').value), Number($('#sel-to').value)]));
  }
  document.addEventListener('keydown', (e) => {
    const t = e.target;
    const typing = (t.tagName === 'INPUT' && t.type !== 'range' && t.type !== 'checkbox') || t.tagName === 'SELECT' || t.tagName === 'TEXTAREA';
    if (typing || !state.motion || e.ctrlKey || e.metaKey || e.altKey) return;
    if (e.key === ' ' && t.tagName !== 'BUTTON' && !t.closest('[role=checkbox]')) {
      e.preventDefault(); player.toggle(); updatePlayButton();
    } else if (e.key === 'Home' || e.key === 'End') {
      e.preventDefault();
      player.pause();
      player.seek(e.key === 'Home' ? 0 : player.nFrames - 1);
      updatePlayButton();
    } else if (e.key === 'ArrowRight' || e.key === 'ArrowLeft') {
      e.preventDefault();
      player.pause();
      player.step((e.key === 'ArrowRight' ? 1 : -1) * (e.shiftKey ? 10 : 1));
      updatePlayButton();
    }
  });
}

// ---------- query ----------

function chosenParts() {
  return [...document.querySelectorAll('input[name=part]:checked')].map((c) => c.value);
}

function syncBody() {
  const parts = new Set(chosenParts());
  document.querySelectorAll('#body .part').forEach((g) => g.setAttribute('aria-checked', String(parts.has(g.dataset.part))));
}

function setupQuery() {
  document.querySelectorAll('#body .part').forEach((g) => {
    const flip = () => {
      const box = document.querySelector(`input[name=part][value="${g.dataset.part}"]`);
      box.checked = !box.checked;
      syncBody();
    };
    g.addEventListener('click', flip);
    g.addEventListener('keydown', (e) => { if (e.key === ' ' || e.key === 'Enter') { e.preventDefault(); flip(); } });
  });
  document.querySelectorAll('input[name=part]').forEach((c) => c.addEventListener('change', syncBody));
  $('#run-query').addEventListener('click', () => runQuery().catch(fail));
  $('#cmp-close').addEventListener('click', () => { cmpQuery.pause(); cmpHit.pause(); $('#compare').hidden = true; });
  $('#cmp-toggle').addEventListener('click', () => {
    const on = !(cmpQuery.playing || cmpHit.playing);
    for (const p of [cmpQuery, cmpHit]) if (on) p.play(); else p.pause();
    $('#cmp-toggle').textContent = on ? 'pause both' : 'play both';
  });
}

function queryBody() {
  if (!state.motion) throw new Error('open a motion first, then select a range of it');
  const [a, b] = currentRange();
  const body = { example: { motion_id: state.motion.id, from_frame: a, to_frame: b }, mode: $('#mode').value, rank: $('#rank').value, limit: 100 };
  const ids = $('#feature-ids').value.trim();
  const parts = chosenParts();
  if (ids) {
    const list = ids.split(/[\s,]+/).filter(Boolean).map((s) => s.replace(/^F/i, ''));
    if (list.some((s) => !/^\d+$/.test(s))) throw new Error(`feature ids: "${ids}" is not a list of numbers like 17,18,20`);
    body.features = list.map(Number);
  } else if (parts.length) body.body_part = parts.join('+');
  const k = Number($('#mismatches').value || 0);
  if (k > 0) body.mismatches = k;
  return body;
}

async function runQuery() {
  const body = queryBody();
  status('querying…');
  const res = await api.query(body);
  state.hits = res.hits;
  const ex = body.example;
  $('#query-info').textContent = `${res.n_hits} hit(s)${res.n_hits > res.hits.length ? `, best ${res.hits.length} shown` : ''} in ${(res.took_us / 1000).toFixed(1)} ms — ${body.body_part || (body.features ? `F${body.features.join(',F')}` : 'all features')}, ${body.mode}${body.mismatches ? `, ${body.mismatches} mismatch(es)` : ''}, frames ${ex.from_frame}–${ex.to_frame}`;
  $('#query-info').dataset.hits = String(res.n_hits);
  $('#hits').replaceChildren(...res.hits.map((h, i) => {
    const self = isExample(h, ex);
    return el('li', { class: self ? 'self' : '', 'data-motion': h.motion_id, 'data-start': h.start_frame, 'data-end': h.end_frame },
      el('input', { type: 'checkbox', class: 'use', 'aria-label': `use hit ${i + 1} for a template` }), ' ',
      el('button', { type: 'button', 'aria-label': `play hit ${i + 1}`, onclick: () => compareHit(h).catch(fail) }, '▶'), ' ',
      `${h.name} ${fmtTime(h.start_s)}–${fmtTime(h.end_s)} · score ${h.score.toFixed(3)}${self ? ' (the example)' : ''}`);
  }));
  status(`${res.n_hits} hit(s)`);
  await offerRelaxations(body, res);
}

/**
 * When a query finds nothing or only its own example: looser variants,
 * each with the number of hits it gives, one click to run it.
 */
async function offerRelaxations(body, res) {
  const box = $('#relax');
  const others = res.hits.filter((h) => !isExample(h, body.example)).length;
  const gen = (state.relaxGen = (state.relaxGen || 0) + 1);
  if (others > 0) { box.hidden = true; return; }
  box.hidden = false;
  box.dataset.state = 'counting';
  $('#relax-h').textContent = res.n_hits ? 'Only the example itself was found — try a looser query:' : 'Nothing found — try a looser query:';
  const cands = relaxations(body);
  const items = cands.map((c) => {
    const b = el('button', { type: 'button', disabled: true, 'data-kind': c.kind }, `${c.label}: counting…`);
    b.addEventListener('click', () => applyRelaxation(c.body).catch(fail));
    return { c, li: el('li', {}, b), b };
  });
  $('#relax-list').replaceChildren(...items.map((x) => x.li));
  await Promise.all(items.map(async (x) => {
    try {
      const r = await api.query({ ...x.c.body, limit: 1000 });
      x.n = r.n_hits;
      x.others = r.hits.filter((h) => !isExample(h, x.c.body.example)).length;
      x.b.textContent = `${x.c.label}: ${r.n_hits} hit${r.n_hits === 1 ? '' : 's'}${r.n_hits ? ` (${x.others} besides the example)` : ''}`;
      x.b.dataset.hits = String(r.n_hits);
      x.b.disabled = false;
    } catch (e) {
      // e.g. more mismatches than the example has positions (422 invalid_query)
      x.n = -1; x.others = -1;
      x.b.textContent = `${x.c.label}: not possible here — ${e.body && e.body.message ? e.body.message : e.message}`;
      x.b.dataset.hits = '';
    }
  }));
  if (gen !== state.relaxGen) return;
  // Most new hits first.
  items.sort((p, q) => q.others - p.others || q.n - p.n);
  $('#relax-list').replaceChildren(...items.map((x) => x.li));
  box.dataset.state = 'ready';
}

/** Puts a relaxed query's settings into the form and runs it. */
async function applyRelaxation(b) {
  document.querySelectorAll('input[name=part]').forEach((c) => { c.checked = b.body_part ? b.body_part.split('+').includes(c.value) : false; });
  syncBody();
  $('#feature-ids').value = b.features ? b.features.join(',') : '';
  $('#mode').value = b.mode;
  $('#mismatches').value = String(b.mismatches || 0);
  setSelection([b.example.from_frame, b.example.to_frame]);
  await runQuery();
}

/** Plays two ranges side by side: `left`, `right` = {motion_id, range: [from, to], caption}. */
async function compare(left, right) {
  $('#compare').hidden = false;
  cmpQuery.load(await trajOf(left.motion_id), left.range);
  cmpHit.load(await trajOf(right.motion_id), right.range);
  $('#cmp-query-cap').textContent = left.caption;
  $('#cmp-hit-cap').textContent = right.caption;
  cmpQuery.play(); cmpHit.play();
  $('#cmp-toggle').textContent = 'pause both';
  $('#compare').scrollIntoView({ block: 'nearest' });
}

/** A query hit beside the query range. */
function compareHit(hit) {
  const [a, b] = currentRange();
  return compare({ motion_id: state.motion.id, range: [a, b], caption: `query: ${state.motion.name} ${a}–${b}` },
    { motion_id: hit.motion_id, range: [hit.start_frame, hit.end_frame], caption: `hit: ${hit.name} ${hit.start_frame}–${hit.end_frame} (score ${hit.score.toFixed(3)})` });
}

// ---------- templates ----------

function renderExamples() {
  $('#tpl-examples').replaceChildren(...state.examples.map((x, i) => el('li', {},
    el('span', { text: `${x.name} ${x.from_frame}–${x.to_frame}` }),
    el('button', { type: 'button', 'aria-label': `remove example ${i + 1}`, onclick: () => { state.examples.splice(i, 1); renderExamples(); } }, '✕'))));
  $('#tpl-learn').disabled = state.examples.length === 0;
}

/** A template's own threshold: τ_c when calibrated (at its δ), else the fixed 0.1. */
function ownTau(t) {
  const c = t.template.calibration;
  return c && c.delta === t.delta && Number.isFinite(c.tau) && c.tau >= 0 ? c.tau : 0.1;
}

function tauText(t) {
  const c = t.template.calibration;
  if (c && c.delta === t.delta) return `τ_c = ${+c.tau.toFixed(4)} (calibrated: F1 ${c.f1.toFixed(2)}, ${c.true_positives}/${c.positives} positives, ${c.false_positives}/${c.negatives} negatives below)`;
  return `τ = 0.1 (fixed; ${t.calibration_reason || 'not calibrated'})`;
}

async function renderTemplates() {
  state.templates = await api.listTemplates();
  if (state.template) state.template = state.templates.find((t) => t.id === state.template.id) || null;
  $('#templates').replaceChildren(...state.templates.map((t) => el('li', { class: state.template && state.template.id === t.id ? 'active' : '', 'data-id': t.id },
    el('button', { type: 'button', class: 'tpl-open', 'aria-pressed': String(!!(state.template && state.template.id === t.id)), onclick: () => showTemplate(t) }, t.name),
    el('span', { class: 'muted', text: `${t.template.matrix.length} frames, ${t.examples.length} ex., τ${t.template.calibration ? '_c' : ''} ${+ownTau(t).toFixed(3)}` }),
    el('button', { type: 'button', 'aria-label': `delete template ${t.name}`, onclick: async () => { try { await api.deleteTemplate(t.id); if (state.template && state.template.id === t.id) state.template = null; await renderTemplates(); } catch (e) { fail(e); } } }, '✕'))));
  const sel = $('#ret-template');
  const keep = sel.value;
  sel.replaceChildren(...state.templates.map((t) => el('option', { value: t.id, text: `${t.name} (${t.examples.length} examples)` })));
  sel.value = state.template ? state.template.id : keep;
  if (!sel.value && state.templates.length) sel.value = state.templates[0].id;
  $('#ret-run').disabled = !state.templates.length;
  if (state.template) showTemplate(state.template); else { $('#tpl-info').textContent = ''; $('#tpl-edit').disabled = true; $('#tpl-find').disabled = true; }
}

function showTemplate(t) {
  state.template = t;
  drawTemplate($('#tpl-picture'), t, state.featureSet);
  $('#tpl-info').textContent = `${t.name}: ${t.template.features.length} features × ${t.template.matrix.length} columns, δ = ${t.delta}, ${t.examples.length} example(s); ${tauText(t)}`;
  $('#tpl-edit').disabled = false;
  $('#tpl-find').disabled = false;
  document.querySelectorAll('#templates li').forEach((li) => {
    li.classList.toggle('active', li.dataset.id === t.id);
    li.querySelector('.tpl-open').setAttribute('aria-pressed', String(li.dataset.id === t.id));
  });
}

async function learn() {
  const name = $('#tpl-name').value.trim();
  if (!name) throw new Error('give the class a name');
  if (!state.examples.length) throw new Error('add examples first (a selection or checked hits)');
  status('learning…');
  const body = { name, examples: state.examples.map(({ motion_id, from_frame, to_frame }) => ({ motion_id, from_frame, to_frame })) };
  if ($('#tpl-calibrate').checked) body.negatives = 'labelled';
  const rec = await api.learnTemplate(body);
  state.examples = [];
  renderExamples();
  state.template = rec;
  await renderTemplates();
  status(`learnt template ${rec.name} (${rec.template.matrix.length} frames); ${tauText(rec)}`);
}

/** The τ typed in an input, or undefined (then the server uses each template's own τ_c). */
function typedTau(sel) {
  const v = $(sel).value.trim();
  if (!v) return undefined;
  const t = Number(v);
  if (!(t >= 0)) throw new Error(`τ "${v}" is not a number ≥ 0`);
  return t;
}

async function annotate() {
  if (!state.motion) throw new Error('open a motion to annotate');
  const tau = typedTau('#tau');
  status('annotating…');
  const body = { motion_id: state.motion.id };
  if (tau !== undefined) body.tau = tau;
  const ann = await api.annotate(body);
  state.annotation = ann;
  $('#curves-box').hidden = false;
  const colours = drawCurves($('#curves'), ann, tau ?? ann.taus, state.motion.n_frames / state.motion.fps);
  $('#curves-box').scrollIntoView({ block: 'nearest' });
  $('#curve-legend').replaceChildren(...[...colours].map(([l, c]) => el('li', { style: `--c:${c}`, text: `${l} (τ ${+ann.taus[l].toFixed(3)})` })));
  timeline.marks = ann.hits.map((h) => [h.start_frame, h.end_frame]);
  timeline.draw();
  $('#ann-hits').replaceChildren(...ann.hits.map((h, i) => el('li', {},
    el('button', { type: 'button', 'aria-label': `play template hit ${i + 1}`, onclick: () => {
      const r = timeline.marks[i];
      player.setRange(r); player.seek(r[0]); player.play(); updatePlayButton();
    } }, '▶'), ` ${h.label} ${fmtTime(h.start_s)}–${fmtTime(h.end_s)} · Δ ${h.cost.toFixed(3)} (τ ${+ann.taus[h.label].toFixed(3)})`)));
  const taus = [...new Set(Object.values(ann.taus))];
  status(`${ann.hits.length} template hit(s) below ${tau !== undefined ? `τ = ${tau}` : taus.length === 1 ? `each template's own τ (${+taus[0].toFixed(3)})` : "each template's own τ_c"}`);
}

async function classify() {
  if (!state.motion) throw new Error('open a motion to classify');
  const [a, b] = currentRange();
  const body = { motion_id: state.motion.id, from_frame: a, to_frame: b };
  const tau = typedTau('#tau');
  if (tau !== undefined) body.tau = tau;
  const res = await api.classify(body);
  const rows = res.ranking.map((r) => el('li', { class: r.label === res.label ? 'winner' : '', text: `${r.label} · ${r.cost === null ? 'too short' : `Δ ${r.cost.toFixed(3)}`} ${r.cost !== null && r.cost <= r.tau ? '≤' : '>'} τ ${+r.tau.toFixed(3)}${r.label === res.label ? ' ← the class' : ''}` }));
  if (res.ranking.length && res.label === null) rows.push(el('li', { class: 'none-of-these winner', text: 'none of these ← the answer: no class reaches its own τ (or another class undercuts it)' }));
  $('#classes').replaceChildren(...rows);
  const out = $('#class-result');
  if (!res.ranking.length) { out.textContent = ''; status('no templates to classify with: learn one first', true); return; }
  out.textContent = res.label === null ? `None of these (best: ${res.ranking[0].label}, Δ ${res.ranking[0].cost === null ? '—' : res.ranking[0].cost.toFixed(3)} against its τ ${+res.ranking[0].tau.toFixed(3)})` : `Class: ${res.label}`;
  out.dataset.label = res.label ?? '';
  $('#classes').scrollIntoView({ block: 'nearest' });
  status(res.label === null ? 'none of these' : `class: ${res.label}`);
}

// ---------- retrieval across the library ----------

const motionCache = new Map();
/** Motion records by id (cached), for naming hits. */
async function motionsById(ids) {
  const missing = [...new Set(ids)].filter((id) => !motionCache.has(id));
  for (let i = 0; i < missing.length; i += 16) {
    await Promise.all(missing.slice(i, i + 16).map(async (id) => motionCache.set(id, await api.getMotion(id))));
  }
  return motionCache;
}

async function retrieve() {
  const t = state.templates.find((x) => x.id === $('#ret-template').value);
  if (!t) throw new Error('learn a template first');
  const body = { preselect: $('#ret-preselect').value, limit: Number($('#ret-limit').value || 100) };
  const tau = typedTau('#ret-tau');
  if (tau !== undefined) body.tau = tau;
  status(`retrieving ${t.name}…`);
  $('#ret-run').disabled = true;
  let res;
  try { res = await api.retrieve(t.id, body); } finally { $('#ret-run').disabled = false; }
  const names = await motionsById(res.hits.map((h) => h.motion_id));
  state.retrieval = { template: t, hits: res.hits };
  const pct = res.cells_total ? (100 * res.cells_computed) / res.cells_total : 0;
  const own = t.examples.map((x) => x.motion_id);
  $('#ret-info').textContent = `${res.hits.length} hit(s) of ${t.name} below τ = ${+res.tau.toFixed(4)}${tau === undefined ? ' (its own)' : ''} · ${body.preselect === 'keyframes' ? 'keyframes' : 'full DP'}: ${res.cells_computed.toLocaleString('en')} of ${res.cells_total.toLocaleString('en')} cells computed (${pct.toFixed(1)} %) in ${(res.took_us / 1000).toFixed(1)} ms`;
  $('#ret-info').dataset.hits = String(res.hits.length);
  $('#ret-hits').replaceChildren(...res.hits.map((h, i) => {
    const m = names.get(h.motion_id);
    const isEx = own.includes(h.motion_id);
    return el('li', { 'data-motion': h.motion_id, class: isEx ? 'self' : '' },
      el('input', { type: 'checkbox', class: 'use', 'aria-label': `add hit ${i + 1} to the examples`, disabled: isEx }), ' ',
      el('button', { type: 'button', 'aria-label': `play hit ${i + 1}`, onclick: () => playRetrieved(h).catch(fail) }, '▶'), ' ',
      el('span', { class: 'hit-text', text: `${m.name}${m.label ? ` [${m.label}]` : ''} ${fmtTime(h.start_s)}–${fmtTime(h.end_s)} · Δ ${h.cost.toFixed(3)}${isEx ? ' (an example)' : ''}` }));
  }));
  updateRelearn();
  status(`${res.hits.length} hit(s) of ${t.name} in the library`);
}

function updateRelearn() {
  const n = document.querySelectorAll('#ret-hits input.use:checked').length;
  $('#ret-relearn').disabled = n === 0;
  $('#ret-relearn').textContent = n ? `Add ${n} ticked hit(s) to the examples and re-learn` : 'Add ticked hits to the examples and re-learn';
}

/** A retrieved hit beside the template's first example. */
async function playRetrieved(h) {
  const t = state.retrieval.template;
  const ex = t.examples[0];
  const exRec = (await motionsById([ex.motion_id])).get(ex.motion_id);
  const from = ex.from_frame ?? 0;
  const to = ex.to_frame ?? exRec.n_frames - 1;
  const m = motionCache.get(h.motion_id);
  await compare({ motion_id: ex.motion_id, range: [from, to], caption: `example: ${exRec.name} ${from}–${to}` },
    { motion_id: h.motion_id, range: [h.start_frame, h.end_frame], caption: `hit: ${m.name} ${h.start_frame}–${h.end_frame} (Δ ${h.cost.toFixed(3)})` });
}

/** Learns the template again from its examples and the ticked hits (the paper's interactive loop); the new one replaces it. */
async function relearn() {
  const { template: t, hits } = state.retrieval;
  const ticked = [...document.querySelectorAll('#ret-hits li')].map((li, i) => [li, hits[i]]).filter(([li]) => li.querySelector('input.use').checked).map(([, h]) => h);
  if (!ticked.length) return;
  const examples = [...t.examples, ...ticked.map((h) => ({ motion_id: h.motion_id, from_frame: h.start_frame, to_frame: h.end_frame }))];
  const body = { name: t.name, examples, delta: t.delta };
  if (t.template.calibration) body.negatives = 'labelled';
  status(`re-learning ${t.name} from ${examples.length} examples…`);
  const rec = await api.learnTemplate(body);
  await api.deleteTemplate(t.id);
  state.template = rec;
  await renderTemplates();
  $('#ret-template').value = rec.id;
  status(`re-learnt ${rec.name} from ${rec.examples.length} examples (was ${t.examples.length}); ${tauText(rec)}`);
  $('#ret-info').textContent = `re-learnt ${rec.name}: ${rec.examples.length} examples (was ${t.examples.length}); retrieve again to see its hits`;
  $('#ret-hits').replaceChildren();
  updateRelearn();
}

function setupTemplates() {
  $('#tpl-add-sel').addEventListener('click', () => {
    if (!state.motion) { fail(new Error('open a motion first')); return; }
    const [a, b] = currentRange();
    state.examples.push({ motion_id: state.motion.id, from_frame: a, to_frame: b, name: state.motion.name });
    renderExamples();
  });
  $('#tpl-add-hits').addEventListener('click', () => {
    document.querySelectorAll('#hits li').forEach((li) => {
      if (!li.querySelector('input.use').checked) return;
      const h = state.hits.find((x) => x.motion_id === li.dataset.motion && String(x.start_frame) === li.dataset.start);
      if (h) state.examples.push({ motion_id: h.motion_id, from_frame: h.start_frame, to_frame: h.end_frame, name: h.name });
    });
    renderExamples();
  });
  $('#tpl-clear').addEventListener('click', () => { state.examples = []; renderExamples(); });
  $('#tpl-learn').addEventListener('click', () => learn().catch(fail));
  $('#annotate').addEventListener('click', () => annotate().catch(fail));
  $('#classify').addEventListener('click', () => classify().catch(fail));
  $('#tpl-edit').addEventListener('click', () => editor.open(state.template));
  $('#tpl-find').addEventListener('click', () => { $('#ret-template').value = state.template.id; selectTab('#tab-retrieve'); });
  $('#ret-run').addEventListener('click', () => retrieve().catch(fail));
  $('#ret-hits').addEventListener('change', updateRelearn);
  $('#ret-relearn').addEventListener('click', () => relearn().catch(fail));
  renderExamples();
}

// ---------- tabs, start ----------

const TABS = [['#tab-query', '#panel-query'], ['#tab-templates', '#panel-templates'], ['#tab-retrieve', '#panel-retrieve']];

function selectTab(t) {
  for (const [t2, p2] of TABS) {
    $(t2).setAttribute('aria-selected', String(t2 === t));
    $(t2).tabIndex = t2 === t ? 0 : -1;
    $(p2).hidden = t2 !== t;
  }
  if (t !== '#tab-query') renderTemplates().catch(fail);
}

function setupTabs() {
  TABS.forEach(([t], i) => {
    $(t).addEventListener('click', () => selectTab(t));
    $(t).addEventListener('keydown', (e) => {
      const d = { ArrowRight: 1, ArrowLeft: -1 }[e.key];
      if (!d) return;
      e.preventDefault(); e.stopPropagation();
      const next = TABS[(i + d + TABS.length) % TABS.length][0];
      selectTab(next);
      $(next).focus();
    });
  });
  selectTab('#tab-query');
}

async function main() {
  setupLibrary();
  setupMotion();
  setupQuery();
  setupTemplates();
  setupTabs();
  cmpQuery = new Player($('#cmp-query'));
  cmpHit = new Player($('#cmp-hit'));
  try {
    state.featureSet = await api.featureSet();
    editor = new TemplateEditor({
      featureSet: state.featureSet,
      save: (id, body) => api.editTemplate(id, body),
      saved: async (rec) => {
        state.template = rec;
        await renderTemplates();
        status(`saved template ${rec.name}: ${rec.template.features.length} features × ${rec.template.matrix.length} columns; ${tauText(rec)}`);
      },
      fail,
    });
    await refreshLibrary({ keepScroll: false });
    player.draw();
    document.body.dataset.ready = 'true';
    status('ready');
  } catch (e) { fail(e); }
}

main();
