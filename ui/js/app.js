// relmo's browser UI: library, motion view (3-D playback + feature matrix),
// query by example, motion templates. Plain ES modules, no build step; every
// request goes to this server's /v1 API.

import * as api from './api.js';
import { $, el, fmtTime, status } from './util.js';
import { Player } from './player.js';
import { Timeline, drawTemplate, drawCurves } from './plots.js';

const state = {
  featureSet: null,
  motions: [],
  motion: null, // the open MotionRecord
  traj: new Map(), // motion id → trajectories (cache)
  selection: null, // [from, to] native frames
  hits: [],
  examples: [], // {motion_id, from_frame, to_frame, name}
  templates: [],
  template: null,
  annotation: null,
};

const fail = (e) => { console.error(e); status(e.message || String(e), true); };

// ---------- library ----------

async function refreshLibrary() {
  const label = $('#label-filter').value;
  const all = await api.listMotions();
  const labels = [...new Set(all.map((m) => m.label).filter(Boolean))].sort();
  const sel = $('#label-filter');
  sel.replaceChildren(el('option', { value: '', text: 'all labels' }),
    ...labels.map((l) => el('option', { value: l, text: l, selected: l === label })));
  state.motions = label ? all.filter((m) => m.label === label) : all;
  $('#motions').replaceChildren(...state.motions.map((m) => el('li', { 'data-id': m.id, class: state.motion && state.motion.id === m.id ? 'open' : '' },
    el('button', { type: 'button', class: 'open-btn', title: `open ${m.name}`, onclick: () => openMotion(m.id).catch(fail) }, m.name),
    el('span', { class: 'meta' },
      el('span', { class: m.label ? 'label' : '', text: m.label || 'no label' }),
      el('span', { text: `${m.duration_s.toFixed(1)} s` }),
      el('span', { text: `${Math.round(m.fps)} Hz` }),
      el('span', { text: m.skeleton_name, title: 'skeleton' }),
      el('button', { type: 'button', class: 'del', 'aria-label': `delete ${m.name}`, title: 'delete', onclick: () => removeMotion(m) }, '✕')),
  )));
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
  $('#label-filter').addEventListener('change', () => refreshLibrary().catch(fail));
}

// ---------- motion view ----------

let player, timeline, cmpQuery, cmpHit;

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
  document.querySelectorAll('#motions li').forEach((li) => li.classList.toggle('open', li.dataset.id === id));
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
  $('#query-info').textContent = `${res.n_hits} hit(s)${res.n_hits > res.hits.length ? `, best ${res.hits.length} shown` : ''} in ${(res.took_us / 1000).toFixed(1)} ms — ${body.body_part || (body.features ? `F${body.features.join(',F')}` : 'all features')}, ${body.mode}`;
  $('#hits').replaceChildren(...res.hits.map((h, i) => {
    const self = h.motion_id === ex.motion_id && h.start_frame <= ex.to_frame && h.end_frame >= ex.from_frame;
    return el('li', { class: self ? 'self' : '', 'data-motion': h.motion_id, 'data-start': h.start_frame, 'data-end': h.end_frame },
      el('input', { type: 'checkbox', class: 'use', 'aria-label': `use hit ${i + 1} for a template` }), ' ',
      el('button', { type: 'button', 'aria-label': `play hit ${i + 1}`, onclick: () => compare(h).catch(fail) }, '▶'), ' ',
      `${h.name} ${fmtTime(h.start_s)}–${fmtTime(h.end_s)} · score ${h.score.toFixed(3)}${self ? ' (the example)' : ''}`);
  }));
  status(`${res.n_hits} hit(s)`);
}

async function compare(hit) {
  const [a, b] = currentRange();
  $('#compare').hidden = false;
  cmpQuery.load(await trajOf(state.motion.id), [a, b]);
  cmpHit.load(await trajOf(hit.motion_id), [hit.start_frame, hit.end_frame]);
  $('#cmp-query-cap').textContent = `query: ${state.motion.name} ${a}–${b}`;
  $('#cmp-hit-cap').textContent = `hit: ${hit.name} ${hit.start_frame}–${hit.end_frame} (score ${hit.score.toFixed(3)})`;
  cmpQuery.play(); cmpHit.play();
  $('#cmp-toggle').textContent = 'pause both';
}

// ---------- templates ----------

function renderExamples() {
  $('#tpl-examples').replaceChildren(...state.examples.map((x, i) => el('li', {},
    el('span', { text: `${x.name} ${x.from_frame}–${x.to_frame}` }),
    el('button', { type: 'button', 'aria-label': `remove example ${i + 1}`, onclick: () => { state.examples.splice(i, 1); renderExamples(); } }, '✕'))));
  $('#tpl-learn').disabled = state.examples.length === 0;
}

async function renderTemplates() {
  state.templates = await api.listTemplates();
  $('#templates').replaceChildren(...state.templates.map((t) => el('li', { class: state.template && state.template.id === t.id ? 'active' : '', 'data-id': t.id },
    el('button', { type: 'button', onclick: () => showTemplate(t) }, t.name),
    el('span', { class: 'muted', text: `${t.template.matrix.length} frames, ${t.examples.length} example(s)` }),
    el('button', { type: 'button', 'aria-label': `delete template ${t.name}`, onclick: async () => { try { await api.deleteTemplate(t.id); if (state.template && state.template.id === t.id) state.template = null; await renderTemplates(); } catch (e) { fail(e); } } }, '✕'))));
}

function showTemplate(t) {
  state.template = t;
  drawTemplate($('#tpl-picture'), t, state.featureSet);
  document.querySelectorAll('#templates li').forEach((li) => li.classList.toggle('active', li.dataset.id === t.id));
}

async function learn() {
  const name = $('#tpl-name').value.trim();
  if (!name) throw new Error('give the class a name');
  if (!state.examples.length) throw new Error('add examples first (a selection or checked hits)');
  status('learning…');
  const rec = await api.learnTemplate({ name, examples: state.examples.map(({ motion_id, from_frame, to_frame }) => ({ motion_id, from_frame, to_frame })) });
  state.examples = [];
  renderExamples();
  await renderTemplates();
  showTemplate(rec);
  status(`learnt template ${rec.name} (${rec.template.matrix.length} frames)`);
}

async function annotate() {
  if (!state.motion) throw new Error('open a motion to annotate');
  const tau = Number($('#tau').value || 0.1);
  status('annotating…');
  const ann = await api.annotate({ motion_id: state.motion.id, tau });
  state.annotation = ann;
  $('#curves-box').hidden = false;
  const colours = drawCurves($('#curves'), ann, tau, state.motion.n_frames / state.motion.fps);
  $('#curves-box').scrollIntoView({ block: 'nearest' });
  $('#curve-legend').replaceChildren(...[...colours].map(([l, c]) => el('li', { style: `--c:${c}`, text: l })));
  const fps = state.motion.fps;
  timeline.marks = ann.hits.map((h) => [Math.floor(h.start_s * fps), Math.max(0, Math.ceil(h.end_s * fps) - 1)]);
  timeline.draw();
  $('#ann-hits').replaceChildren(...ann.hits.map((h, i) => el('li', {},
    el('button', { type: 'button', 'aria-label': `play template hit ${i + 1}`, onclick: () => {
      const r = timeline.marks[i];
      player.setRange(r); player.seek(r[0]); player.play(); updatePlayButton();
    } }, '▶'), ` ${h.label} ${fmtTime(h.start_s)}–${fmtTime(h.end_s)} · Δ ${h.cost.toFixed(3)}`)));
  status(`${ann.hits.length} template hit(s) below τ = ${tau}`);
}

async function classify() {
  if (!state.motion) throw new Error('open a motion to classify');
  const [a, b] = currentRange();
  const res = await api.classify({ motion_id: state.motion.id, from_frame: a, to_frame: b });
  $('#classes').replaceChildren(...res.ranking.map((r) => el('li', { text: `${r.label} · ${r.cost === null ? 'too short' : `Δ ${r.cost.toFixed(3)}`}` })));
  if (!res.ranking.length) status('no templates to classify with: learn one first', true);
  else status(res.label === null ? `none of these (best: ${res.ranking[0].label}, above its τ ${res.ranking[0].tau})` : `class: ${res.label}`);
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
  renderExamples();
}

// ---------- tabs, start ----------

function setupTabs() {
  const tabs = [['#tab-query', '#panel-query'], ['#tab-templates', '#panel-templates']];
  for (const [t, p] of tabs) {
    $(t).addEventListener('click', () => {
      for (const [t2, p2] of tabs) { $(t2).setAttribute('aria-selected', String(t2 === t)); $(p2).hidden = p2 !== p; }
      if (p === '#panel-templates') renderTemplates().catch(fail);
    });
  }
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
    await refreshLibrary();
    player.draw();
    document.body.dataset.ready = 'true';
    status('ready');
  } catch (e) { fail(e); }
}

main();
