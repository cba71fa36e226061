// Editing a motion template (`PUT /v1/templates/{id}`): keep only some
// features (or one body part's), crop its columns, set cells to 0, ½
// (don't care) or 1 by dragging over the picture or by typing a range;
// the real-valued and the quantised pictures follow each change. Save
// sends `{name, delta, template: {name, features, fps, matrix, weights}}`.

import { $, el } from './util.js';
import { drawTemplate, groupFeatures } from './plots.js';

/**
 * The features of each body part (Table 1 numbering), as the server's
 * `BodyPart::feature_ids` (src/index/query.rs) has them.
 */
export const PART_FEATURES = {
  'right-arm': [1, 3, 5, 7, 11, 13, 27, 33],
  'left-arm': [2, 4, 6, 8, 12, 14, 28, 34],
  'right-leg': [15, 17, 20, 25, 29],
  'left-leg': [16, 18, 21, 26, 30],
  legs: [15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 29, 30],
  torso: [31, 32, 35, 36, 37, 38, 39],
};

/**
 * The edited template JSON: the draft's columns `c0..=c1` and the kept
 * features (in the template's order), weights cropped alike.
 */
export function editedTemplate(d) {
  const idx = d.features.map((id, i) => [id, i]).filter(([id]) => d.keep.has(id));
  const cols = [];
  for (let c = d.c0; c <= d.c1; c++) cols.push(idx.map(([, i]) => d.matrix[c][i]));
  return { name: d.name, features: idx.map(([id]) => id), fps: d.fps, matrix: cols, weights: d.weights.slice(d.c0, d.c1 + 1) };
}

export class TemplateEditor {
  /**
   * @param {{featureSet: object, save: (id:string, body:object)=>Promise<object>, saved: (rec:object)=>void, fail: (e:Error)=>void}} cb
   */
  constructor(cb) {
    this.cb = cb;
    this.dialog = $('#tpl-editor');
    this.canvas = $('#ed-picture');
    this.rec = null;
    this.d = null;
    this.layout = null;
    let down = null;
    this.canvas.addEventListener('pointerdown', (e) => {
      const cell = this.cellAt(e.offsetX, e.offsetY);
      if (!cell) return;
      down = cell;
      this.canvas.setPointerCapture(e.pointerId);
    });
    this.canvas.addEventListener('pointermove', (e) => {
      const cell = this.cellAt(e.offsetX, e.offsetY);
      const ft = cell && this.cb.featureSet.features.find((f) => f.id === cell.id);
      $('#ed-hover').textContent = cell ? `F${cell.id} ${ft ? ft.name : ''}, column ${cell.col}: ${this.value(cell.id, cell.col + this.d.c0).toFixed(2)}` : '\u00a0';
      if (down && cell) this.draw([this.rowsBetween(down.id, cell.id), Math.min(down.col, cell.col), Math.max(down.col, cell.col)]);
    });
    this.canvas.addEventListener('pointerup', (e) => {
      const cell = this.cellAt(e.offsetX, e.offsetY);
      if (down && cell) this.setCells(this.rowsBetween(down.id, cell.id), Math.min(down.col, cell.col), Math.max(down.col, cell.col));
      down = null;
    });
    $('#ed-crop').addEventListener('click', () => this.run(() => this.crop(Number($('#ed-from').value), Number($('#ed-to').value))));
    $('#ed-set').addEventListener('click', () => this.run(() => {
      const ids = this.parseIds($('#ed-cell-features').value);
      this.setCells(ids, Number($('#ed-cell-from').value), Number($('#ed-cell-to').value));
    }));
    $('#ed-features').addEventListener('change', (e) => {
      const id = Number(e.target.value);
      if (e.target.checked) this.d.keep.add(id); else this.d.keep.delete(id);
      this.changed();
    });
    this.dialog.querySelectorAll('[data-part]').forEach((b) => b.addEventListener('click', () => this.run(() => {
      const p = b.dataset.part;
      const ids = p === 'all' ? this.d.features : this.d.features.filter((id) => PART_FEATURES[p].includes(id));
      if (!ids.length) throw new Error(`the template has no ${p.replace('-', ' ')} features`);
      this.d.keep = new Set(ids);
      this.syncChecks();
      this.changed();
    })));
    $('#ed-delta').addEventListener('input', () => this.draw());
    $('#ed-reset').addEventListener('click', () => this.open(this.rec));
    $('#ed-cancel').addEventListener('click', () => this.dialog.close());
    $('#ed-save').addEventListener('click', () => this.save().catch((e) => this.error(e)));
  }

  run(f) { try { f(); } catch (e) { this.error(e); } }

  error(e) {
    $('#ed-info').textContent = e.message || String(e);
    $('#ed-info').classList.add('error');
  }

  /** Opens the dialog on a stored template (`GET /v1/templates/{id}`). */
  open(rec) {
    this.rec = rec;
    const t = rec.template;
    this.d = {
      name: rec.name, fps: t.fps, features: [...t.features], matrix: t.matrix.map((c) => [...c]), weights: [...t.weights],
      keep: new Set(t.features), c0: 0, c1: t.matrix.length - 1,
    };
    $('#ed-title').textContent = `“${rec.name}”`;
    $('#ed-name').value = rec.name;
    $('#ed-delta').value = String(rec.delta);
    const groups = groupFeatures(t.features, this.cb.featureSet);
    const names = new Map(this.cb.featureSet.features.map((f) => [f.id, f.name]));
    $('#ed-features').replaceChildren(...groups.map((g) => el('fieldset', { class: 'ed-group' }, el('legend', { text: g.name }),
      ...g.ids.map((id) => el('label', { title: names.get(id) || '' }, el('input', { type: 'checkbox', value: String(id), checked: true }), ` F${id} ${names.get(id) || ''}`)))));
    $('#ed-info').textContent = '';
    $('#ed-info').classList.remove('error');
    $('#ed-from').value = '0';
    $('#ed-to').value = String(t.matrix.length - 1);
    if (!this.dialog.open) this.dialog.showModal();
    this.changed();
  }

  syncChecks() {
    this.dialog.querySelectorAll('#ed-features input').forEach((c) => { c.checked = this.d.keep.has(Number(c.value)); });
  }

  parseIds(text) {
    const t = text.trim();
    if (!t) return [...this.d.keep];
    const ids = t.split(/[\s,]+/).filter(Boolean).map((x) => Number(x.replace(/^F/i, '')));
    const bad = ids.filter((id) => !this.d.keep.has(id));
    if (bad.length) throw new Error(`F${bad.join(', F')}: not among the template's kept features`);
    return ids;
  }

  /** Kept feature ids from `a` to `b` in the picture's row order. */
  rowsBetween(a, b) {
    const order = this.layout.rows.filter((r) => r.half === 0).map((r) => r.id);
    const i = order.indexOf(a), j = order.indexOf(b);
    return order.slice(Math.min(i, j), Math.max(i, j) + 1);
  }

  /** The cell under (x, y) of the picture: `{id, col}` (col in the cropped template), or null. */
  cellAt(x, y) {
    const L = this.layout;
    if (!L) return null;
    const col = Math.floor((x - L.x0) / L.colW);
    const r = L.rows.find((q) => y >= q.y && y < q.y + q.h);
    if (!r || col < 0 || col >= L.k) return null;
    return { id: r.id, col };
  }

  value(id, col) { return this.d.matrix[col][this.d.features.indexOf(id)]; }

  /** Keeps columns `a..=b` of the current crop. */
  crop(a, b) {
    const n = this.d.c1 - this.d.c0 + 1;
    if (!(Number.isInteger(a) && Number.isInteger(b) && a >= 0 && b < n && a <= b)) throw new Error(`columns ${a}–${b}: give 0 ≤ first ≤ last ≤ ${n - 1}`);
    this.d.c1 = this.d.c0 + b;
    this.d.c0 += a;
    $('#ed-from').value = '0';
    $('#ed-to').value = String(b - a);
    this.changed();
  }

  /** Sets the cells of features `ids`, columns `a..=b` (of the crop) to the chosen value. */
  setCells(ids, a, b) {
    const n = this.d.c1 - this.d.c0 + 1;
    if (!(Number.isInteger(a) && Number.isInteger(b) && a >= 0 && b < n && a <= b)) throw new Error(`columns ${a}–${b}: give 0 ≤ first ≤ last ≤ ${n - 1}`);
    const v = Number($('#ed-value').value);
    for (const id of ids) {
      const i = this.d.features.indexOf(id);
      for (let c = a; c <= b; c++) this.d.matrix[this.d.c0 + c][i] = v;
    }
    $('#ed-info').classList.remove('error');
    $('#ed-info').textContent = `set ${ids.length} feature(s) × ${b - a + 1} column(s) to ${v}`;
    this.changed(false);
  }

  changed(clearInfo = true) {
    const n = this.d.c1 - this.d.c0 + 1;
    $('#ed-from').max = $('#ed-to').max = $('#ed-cell-from').max = $('#ed-cell-to').max = String(n - 1);
    if (clearInfo) { $('#ed-info').textContent = ''; $('#ed-info').classList.remove('error'); }
    $('#ed-shape').textContent = `${this.d.keep.size} of ${this.d.features.length} features × ${n} of ${this.d.matrix.length} columns (from column ${this.d.c0} of the stored template)`;
    $('#ed-save').disabled = this.d.keep.size === 0;
    this.draw();
  }

  draw(highlight) {
    const delta = Number($('#ed-delta').value);
    const t = editedTemplate(this.d);
    this.layout = drawTemplate(this.canvas, { name: $('#ed-name').value || this.d.name, delta: delta >= 0 && delta < 0.5 ? delta : this.rec.delta, template: t }, this.cb.featureSet, { row: 7, highlight });
  }

  async save() {
    const name = $('#ed-name').value.trim();
    const delta = Number($('#ed-delta').value);
    this.d.name = name;
    const body = { name, delta, template: editedTemplate(this.d) };
    const rec = await this.cb.save(this.rec.id, body);
    this.dialog.close();
    this.cb.saved(rec);
  }
}
