// Canvas pictures drawn from the JSON endpoints: the feature matrix under
// the timeline (with segments, selection and playhead), a motion template
// (like the paper's Fig. 21) and Δ curves with τ and hits (Fig. 23).

import { fitCanvas } from './util.js';

const GUTTER = 52; // px for the row-group labels on the left
const ROW = 5; // px per feature row
const SEG = 8; // px of the segment strip above each group
const GAP = 4;
const GROUPS = ['upper', 'lower', 'mix'];

/**
 * Orders feature ids by sub-index (upper, lower, mix), keeping id order
 * within a group. `featureSet` is `GET /v1/features`.
 */
export function groupFeatures(ids, featureSet) {
  const sub = new Map(featureSet.features.map((f) => [f.id, f.sub_index]));
  return GROUPS.map((g) => ({ name: g, ids: ids.filter((id) => (sub.get(id) || 'mix') === g) }))
    .filter((g) => g.ids.length);
}

/** The feature matrix of one motion under the player's timeline. */
export class Timeline {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {{onSeek:(f:number)=>void, onSelect:(a:number,b:number)=>void, onHover:(text:string)=>void}} cb
   */
  constructor(canvas, cb) {
    this.canvas = canvas;
    this.cb = cb;
    this.data = null;
    this.playhead = 0;
    this.selection = null;
    this.marks = [];
    let down = null;
    canvas.addEventListener('pointerdown', (e) => {
      if (!this.data) return;
      down = { x: e.offsetX, f: this.frameAt(e.offsetX) };
      canvas.setPointerCapture(e.pointerId);
    });
    canvas.addEventListener('pointermove', (e) => {
      if (!this.data) return;
      this.cb.onHover(this.describe(e.offsetX, e.offsetY));
      if (down && Math.abs(e.offsetX - down.x) > 3) {
        const f = this.frameAt(e.offsetX);
        this.cb.onSelect(Math.min(down.f, f), Math.max(down.f, f));
      }
    });
    canvas.addEventListener('pointerup', (e) => {
      if (down && Math.abs(e.offsetX - down.x) <= 3) this.cb.onSeek(this.frameAt(e.offsetX));
      down = null;
    });
    canvas.addEventListener('pointerleave', () => this.cb.onHover(''));
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  /**
   * @param {object} features `GET /v1/motions/{id}/features?format=rows`
   * @param {object} segments `GET /v1/motions/{id}/segments`
   * @param {object} featureSet `GET /v1/features`
   */
  load(features, segments, featureSet) {
    const groups = groupFeatures(features.features, featureSet);
    const names = new Map(featureSet.features.map((f) => [f.id, f]));
    const segs = new Map(segments.sub_indices.map((s) => [s.sub_index, s.segments]));
    this.data = { features, segments, groups, names, segs, n: features.n_frames, fps: features.fps };
    this._image = this._render();
    this.draw();
  }

  /** Height in CSS px for the loaded data. */
  get height() {
    if (!this.data) return 60;
    return this.data.groups.reduce((h, g) => h + SEG + g.ids.length * ROW + GAP, 0) + 14;
  }

  frameAt(x) {
    const w = this.canvas.clientWidth - GUTTER;
    const f = Math.floor(((x - GUTTER) / w) * this.data.n);
    return Math.max(0, Math.min(this.data.n - 1, f));
  }

  xOf(frame) {
    const w = this.canvas.clientWidth - GUTTER;
    return GUTTER + (frame / this.data.n) * w;
  }

  /** The feature under (x, y), as text for the tooltip. */
  describe(x, y) {
    const f = this.frameAt(x);
    let top = 0;
    for (const g of this.data.groups) {
      const r0 = top + SEG;
      if (y >= r0 && y < r0 + g.ids.length * ROW) {
        const id = g.ids[Math.floor((y - r0) / ROW)];
        const ft = this.data.names.get(id);
        const on = (Number(BigInt(this.data.features.rows[f]) >> BigInt(id - 1)) & 1) === 1;
        return `F${id} ${ft ? ft.name : ''} (${g.name}) — ${ft ? ft.description : ''} — frame ${f}: ${on ? 'on' : 'off'}`;
      }
      if (y >= top && y < r0) {
        return `${g.name} segments — frame ${f}`;
      }
      top = r0 + g.ids.length * ROW + GAP;
    }
    return `frame ${f}`;
  }

  _render() {
    const d = this.data;
    const cols = Math.min(d.n, 4000);
    const rows = d.groups.reduce((a, g) => a + g.ids.length, 0);
    const off = document.createElement('canvas');
    off.width = Math.max(1, cols);
    off.height = Math.max(1, rows);
    const ctx = off.getContext('2d');
    const img = ctx.createImageData(off.width, off.height);
    const order = d.groups.flatMap((g) => g.ids);
    for (let c = 0; c < cols; c++) {
      const t = Math.floor((c / cols) * d.n);
      const row = d.features.rows[t];
      const lo = row % 2 ** 32;
      const hi = Math.floor(row / 2 ** 32);
      order.forEach((id, r) => {
        const bit = id <= 32 ? (lo >>> (id - 1)) & 1 : (hi >>> (id - 33)) & 1;
        const k = (r * off.width + c) * 4;
        const v = bit ? 20 : 238;
        img.data[k] = v; img.data[k + 1] = v; img.data[k + 2] = bit ? 60 : 238; img.data[k + 3] = 255;
      });
    }
    ctx.putImageData(img, 0, 0);
    return off;
  }

  draw() {
    const { ctx, w, h } = fitCanvas(this.canvas, this.height);
    ctx.fillStyle = '#ffffff';
    ctx.fillRect(0, 0, w, h);
    const d = this.data;
    if (!d) return;
    ctx.imageSmoothingEnabled = false;
    ctx.font = '11px system-ui, sans-serif';
    ctx.textBaseline = 'middle';
    let top = 0;
    let srcRow = 0;
    const pw = w - GUTTER;
    for (const g of d.groups) {
      // Segment strip: alternating shades per F-segment of this sub-index.
      const segs = d.segs.get(g.name) || [];
      // Native frames, the rate of the feature rows drawn below.
      segs.forEach(({ start_frame: first, end_frame: last }, i) => {
        const a = GUTTER + (first / d.n) * pw;
        const b = GUTTER + ((last + 1) / d.n) * pw;
        ctx.fillStyle = i % 2 ? '#7a8fb0' : '#c5d0e3';
        ctx.fillRect(a, top + 1, Math.max(1, b - a), SEG - 2);
      });
      const hRows = g.ids.length * ROW;
      ctx.drawImage(this._image, 0, srcRow, this._image.width, g.ids.length, GUTTER, top + SEG, pw, hRows);
      ctx.fillStyle = '#222';
      ctx.fillText(`${g.name} (${segs.length})`, 2, top + SEG + hRows / 2);
      srcRow += g.ids.length;
      top += SEG + hRows + GAP;
    }
    // Marks (e.g. template hits), selection, playhead.
    for (const m of this.marks) {
      const x0 = this.xOf(m[0]);
      const wm = Math.max(2, this.xOf(m[1] + 1) - x0);
      ctx.fillStyle = 'rgba(230, 126, 34, 0.15)';
      ctx.fillRect(x0, 0, wm, top);
      ctx.fillStyle = '#d35400';
      ctx.fillRect(x0, top - GAP, wm, GAP);
    }
    if (this.selection) {
      const [a, b] = this.selection;
      ctx.fillStyle = 'rgba(39, 174, 96, 0.28)';
      ctx.fillRect(this.xOf(a), 0, Math.max(2, this.xOf(b + 1) - this.xOf(a)), top);
      ctx.strokeStyle = '#1e8449';
      ctx.lineWidth = 1.5;
      ctx.strokeRect(this.xOf(a), 0.75, Math.max(2, this.xOf(b + 1) - this.xOf(a)), top - 1.5);
    }
    const x = this.xOf(this.playhead);
    ctx.strokeStyle = '#d35400';
    ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(x, 0); ctx.lineTo(x, h); ctx.stroke();
    ctx.fillStyle = '#222';
    ctx.textBaseline = 'bottom';
    ctx.fillText(`${(d.n / d.fps).toFixed(2)} s`, w - 44, h);
    ctx.fillText('0 s', GUTTER, h);
  }
}

/**
 * Draws a motion template (`template` of `GET /v1/templates/{id}`): rows
 * are features grouped upper/lower/mix, columns are 30 Hz frames; the top
 * half is the real-valued MT (0 black, 1 white, grey between), the bottom
 * half the quantised MT with threshold δ (0.5 shown in orange). Returns
 * the layout: `{x0, colW, k, rows: [{id, half, y, h}]}` (CSS px), for
 * mapping the pointer to cells.
 */
export function drawTemplate(canvas, rec, featureSet, opts = {}) {
  const t = rec.template;
  const groups = groupFeatures(t.features, featureSet);
  const order = groups.flatMap((g) => g.ids);
  const row = opts.row || Math.max(3, Math.min(6, Math.floor(180 / order.length)));
  const rows = [];
  const block = order.length * row + (groups.length - 1) * 2;
  const height = 2 * block + 40;
  const { ctx, w, h } = fitCanvas(canvas, height);
  ctx.fillStyle = '#fff';
  ctx.fillRect(0, 0, w, h);
  const k = t.matrix.length;
  const pw = w - GUTTER;
  const colW = pw / Math.max(1, k);
  const idx = new Map(t.features.map((id, i) => [id, i]));
  ctx.font = '11px system-ui, sans-serif';
  ctx.textBaseline = 'middle';
  for (const [half, quant] of [[0, false], [1, true]]) {
    const y0 = 14 + half * (block + 20);
    ctx.fillStyle = '#222';
    ctx.fillText(quant ? `quantised (δ = ${rec.delta})` : `MT “${rec.name}”, ${k} frames`, GUTTER, y0 - 8);
    let y = y0;
    for (const g of groups) {
      ctx.fillStyle = '#222';
      ctx.fillText(g.name, 2, y + (g.ids.length * row) / 2);
      for (const id of g.ids) {
        const i = idx.get(id);
        for (let c = 0; c < k; c++) {
          let v = t.matrix[c][i];
          if (quant) {
            v = v < rec.delta ? 0 : v > 1 - rec.delta ? 1 : 0.5;
            ctx.fillStyle = v === 0.5 ? '#e67e22' : v ? '#ffffff' : '#000000';
          } else {
            const g8 = Math.round(v * 255);
            ctx.fillStyle = `rgb(${g8},${g8},${g8})`;
          }
          ctx.fillRect(GUTTER + c * colW, y, Math.ceil(colW), row);
        }
        rows.push({ id, half, y, h: row });
        y += row;
      }
      y += 2;
    }
    ctx.strokeStyle = '#888';
    ctx.strokeRect(GUTTER - 0.5, y0 - 0.5, pw + 1, y - y0 - 1);
  }
  if (opts.highlight) {
    const [ids, c0, c1] = opts.highlight;
    ctx.strokeStyle = '#d35400';
    ctx.lineWidth = 2;
    for (const half of [0, 1]) {
      const rs = rows.filter((r) => r.half === half && ids.includes(r.id));
      if (!rs.length) continue;
      const top = Math.min(...rs.map((r) => r.y)), bot = Math.max(...rs.map((r) => r.y + r.h));
      ctx.strokeRect(GUTTER + c0 * colW, top, (c1 - c0 + 1) * colW, bot - top);
    }
    ctx.lineWidth = 1;
  }
  return { x0: GUTTER, colW, k, rows };
}

const CURVE_COLOURS = ['#1f5fbf', '#c0392b', '#1e8449', '#8e44ad', '#b9770e', '#117a8b', '#444444'];

/**
 * Draws Δ curves (`POST /v1/annotations`) against time, with the τ lines
 * (`tau`: one number, or a map class → τ_c) and hits as bands; `duration`
 * (s) aligns it with the timeline.
 * Returns the curve colours by label.
 */
export function drawCurves(canvas, ann, tau, duration) {
  const { ctx, w, h } = fitCanvas(canvas, 170);
  ctx.fillStyle = '#fff';
  ctx.fillRect(0, 0, w, h);
  const pw = w - GUTTER;
  const top = 8, bottom = h - 18;
  const ymax = 0.5;
  const yOf = (v) => bottom - (Math.min(v, ymax) / ymax) * (bottom - top);
  const xOf = (s) => GUTTER + (s / duration) * pw;
  ctx.font = '11px system-ui, sans-serif';
  ctx.fillStyle = '#222';
  ctx.textBaseline = 'middle';
  for (const v of [0, 0.1, 0.2, 0.3, 0.4, 0.5]) {
    ctx.fillText(v.toFixed(1), 4, yOf(v));
    ctx.strokeStyle = '#eee';
    ctx.beginPath(); ctx.moveTo(GUTTER, yOf(v)); ctx.lineTo(w, yOf(v)); ctx.stroke();
  }
  const labels = Object.keys(ann.curves).sort();
  const colour = new Map(labels.map((l, i) => [l, CURVE_COLOURS[i % CURVE_COLOURS.length]]));
  for (const hit of ann.hits) {
    ctx.fillStyle = 'rgba(230, 126, 34, 0.25)';
    ctx.fillRect(xOf(hit.start_s), top, Math.max(2, xOf(hit.end_s) - xOf(hit.start_s)), bottom - top);
  }
  for (const l of labels) {
    const c = ann.curves[l];
    ctx.strokeStyle = colour.get(l);
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    let pen = false;
    c.forEach((v, i) => {
      if (v === null) { pen = false; return; }
      const x = xOf(i / ann.curve_fps), y = yOf(v);
      if (pen) ctx.lineTo(x, y); else ctx.moveTo(x, y);
      pen = true;
    });
    ctx.stroke();
  }
  // One dashed line per threshold: a number for every class, or each
  // class's own τ_c (`taus` of the answer), labelled with its classes.
  const byTau = new Map();
  for (const l of labels) {
    const t = typeof tau === 'number' ? tau : tau[l];
    if (!byTau.has(t)) byTau.set(t, []);
    byTau.get(t).push(l);
  }
  for (const [t, ls] of byTau) {
    ctx.strokeStyle = '#d35400';
    ctx.setLineDash([5, 4]);
    ctx.beginPath(); ctx.moveTo(GUTTER, yOf(t)); ctx.lineTo(w, yOf(t)); ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = '#a04000';
    const text = `τ${typeof tau === 'number' ? '' : ` ${ls.join(', ')}`} = ${+t.toFixed(4)}`;
    ctx.fillText(text, Math.max(GUTTER, w - 8 - ctx.measureText(text).width), yOf(t) - 8);
  }
  ctx.fillStyle = '#222';
  ctx.textBaseline = 'bottom';
  ctx.fillText('Δ', 32, top + 6);
  ctx.fillText(`${duration.toFixed(2)} s`, w - 44, h);
  ctx.fillText('0 s', GUTTER, h);
  return colour;
}
