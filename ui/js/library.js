// The library at archive scale: a virtualised list of the catalogue. The
// server searches, sorts and pages (`GET /v1/motions?q&label&sort&order`);
// this list asks for blocks of rows as they scroll into view and keeps in
// the DOM only the rows on screen (plus a few), so 5,000 motions or 500,000
// cost the same to draw. Keyboard: ↑/↓ one row, PgUp/PgDn a screen,
// Home/End first/last, Enter opens, Delete deletes; one row at a time is in
// the tab order (roving tabindex).

import { el } from './util.js';

/** Height of one row in CSS px (two lines: name, then label · duration · rate · skeleton). */
export const ROW_H = 44;
/** Rows fetched per request. */
const BLOCK = 200;
/** Rows drawn above and below the visible ones. */
const OVERSCAN = 6;

/** Duration as h:mm:ss (or m:ss under an hour). */
export function fmtDuration(s) {
  const t = Math.round(s);
  const h = Math.floor(t / 3600), m = Math.floor((t % 3600) / 60), r = t % 60;
  const mm = String(m).padStart(h ? 2 : 1, '0'), ss = String(r).padStart(2, '0');
  return h ? `${h}:${mm}:${ss}` : `${mm}:${ss}`;
}

export class Library {
  /**
   * @param {HTMLElement} scroller the scrolling box
   * @param {HTMLUListElement} list the list inside it
   * @param {{fetchPage:(params:object, offset:number, limit:number)=>Promise<object>,
   *   onOpen:(m:object)=>void, onDelete:(m:object)=>void, onPage:(page:object)=>void}} cb
   */
  constructor(scroller, list, cb) {
    this.scroller = scroller;
    this.list = list;
    this.cb = cb;
    this.params = {};
    this.total = 0;
    this.blocks = new Map(); // block index → Promise | array of records
    this.rows = new Map(); // row index → <li>
    this.active = 0; // the row in the tab order
    this.openId = null;
    this.gen = 0;
    this._raf = 0;
    scroller.addEventListener('scroll', () => this._schedule(), { passive: true });
    new ResizeObserver(() => this._schedule()).observe(scroller);
    list.addEventListener('keydown', (e) => this._key(e));
    list.addEventListener('focusin', (e) => {
      const li = e.target.closest('li[data-index]');
      if (li) this._setActive(Number(li.dataset.index), false);
    });
  }

  /** Lists from the start with new parameters ({q, label, sort, order}). */
  async reset(params) {
    this.params = params;
    this.active = 0;
    this.scroller.scrollTop = 0;
    await this.reload();
  }

  /** Lists again with the same parameters, keeping the scroll position. */
  async reload() {
    const gen = ++this.gen;
    this.blocks = new Map();
    const first = Math.floor(this.scroller.scrollTop / ROW_H / BLOCK);
    const page = await this.cb.fetchPage(this.params, first * BLOCK, BLOCK);
    if (gen !== this.gen) return;
    performance.mark('library-api');
    this.total = page.total;
    this.blocks.set(first, page.results);
    this.cb.onPage(page);
    // The rows are made anew; a keyboard user in the list stays on its
    // active row (else the focus would fall to the page's body).
    const hadFocus = this.list.contains(document.activeElement);
    for (const li of this.rows.values()) li.remove();
    this.rows.clear();
    this.active = Math.min(this.active, Math.max(0, this.total - 1));
    this.list.style.height = `${this.total * ROW_H}px`;
    this.list.setAttribute('aria-busy', 'false');
    this._render();
    if (hadFocus) this.rows.get(this.active)?.querySelector('.open-btn').focus({ preventScroll: true });
    // After the next paint: the row's pixels are on screen.
    requestAnimationFrame(() => {
      const ch = new MessageChannel();
      ch.port1.onmessage = () => {
        performance.mark('library-painted');
        performance.measure('library-first-paint', 'library-api', 'library-painted');
      };
      ch.port2.postMessage(0);
    });
  }

  /** The record at row `i`, or undefined while its block loads. */
  record(i) {
    const b = this.blocks.get(Math.floor(i / BLOCK));
    return Array.isArray(b) ? b[i % BLOCK] : undefined;
  }

  /** Marks the open motion's row. */
  setOpen(id) {
    this.openId = id;
    for (const li of this.rows.values()) li.classList.toggle('open', li.dataset.id === id);
  }

  _schedule() {
    if (this._raf) return;
    this._raf = requestAnimationFrame(() => { this._raf = 0; this._render(); });
  }

  _range() {
    const top = this.scroller.scrollTop;
    const h = this.scroller.clientHeight || 400;
    const a = Math.max(0, Math.floor(top / ROW_H) - OVERSCAN);
    const b = Math.min(this.total - 1, Math.ceil((top + h) / ROW_H) + OVERSCAN);
    return [a, b];
  }

  _load(block) {
    if (this.blocks.has(block)) return;
    const gen = this.gen;
    const p = this.cb.fetchPage(this.params, block * BLOCK, BLOCK).then((page) => {
      if (gen !== this.gen) return;
      this.blocks.set(block, page.results);
      if (page.total !== this.total) { this.reload(); return; }
      this._render();
    }, (e) => {
      if (gen === this.gen) this.blocks.delete(block);
      console.error(e);
    });
    this.blocks.set(block, p);
  }

  _render() {
    const t0 = performance.now();
    this._renderRows();
    // The longest render so far (ms), for the browser tests to print.
    const ms = performance.now() - t0;
    if (ms > (this.maxRenderMs || 0)) {
      this.maxRenderMs = ms;
      this.list.dataset.maxRenderMs = ms.toFixed(2);
    }
  }

  _renderRows() {
    const [a, b] = this._range();
    const want = new Set();
    for (let i = a; i <= b; i++) want.add(i);
    if (this.total) want.add(this.active); // the focusable row stays in the DOM
    for (const [i, li] of this.rows) {
      if (!want.has(i) && !li.contains(document.activeElement)) { li.remove(); this.rows.delete(i); }
    }
    for (const i of [...want].sort((x, y) => x - y)) {
      if (i < 0 || i >= this.total) continue;
      const m = this.record(i);
      if (!m) this._load(Math.floor(i / BLOCK));
      let li = this.rows.get(i);
      if (!li) {
        li = this._row(i);
        this.rows.set(i, li);
        this.list.append(li);
      }
      this._fill(li, m);
    }
  }

  _row(i) {
    const open = el('button', { type: 'button', class: 'open-btn' });
    const del = el('button', { type: 'button', class: 'del' }, '✕');
    const meta = el('span', { class: 'meta' },
      el('span', { class: 'label' }), el('span', { class: 'dur' }), el('span', { class: 'fps' }), el('span', { class: 'skel' }));
    const li = el('li', { 'data-index': String(i), 'aria-posinset': String(i + 1) }, open, del, meta);
    li.style.top = `${i * ROW_H}px`;
    open.addEventListener('click', () => { const m = this.record(i); if (m) this.cb.onOpen(m); });
    del.addEventListener('click', () => { const m = this.record(i); if (m) this.cb.onDelete(m); });
    return li;
  }

  _fill(li, m) {
    const i = Number(li.dataset.index);
    li.setAttribute('aria-setsize', String(this.total));
    const [open, del, meta] = li.children;
    const tab = i === this.active ? '0' : '-1';
    open.tabIndex = Number(tab);
    del.tabIndex = Number(tab);
    if (!m) {
      li.dataset.id = '';
      li.classList.add('pending');
      open.textContent = 'loading…';
      open.title = '';
      del.setAttribute('aria-label', `row ${i + 1} is loading`);
      return;
    }
    if (li.dataset.id === m.id && !li.classList.contains('pending')) return;
    li.classList.remove('pending');
    li.dataset.id = m.id;
    li.classList.toggle('open', m.id === this.openId);
    open.textContent = m.name;
    open.title = `open ${m.name}`;
    del.setAttribute('aria-label', `delete ${m.name}`);
    del.title = 'delete';
    const [lab, dur, fps, skel] = meta.children;
    lab.textContent = m.label || 'no label';
    lab.className = m.label ? 'label' : 'label none';
    lab.title = m.label || '';
    dur.textContent = `${m.duration_s.toFixed(1)} s`;
    fps.textContent = `${Math.round(m.fps)} Hz`;
    skel.textContent = m.skeleton_name;
    skel.title = `skeleton ${m.skeleton_name}`;
  }

  _setActive(i, focus) {
    if (!this.total) return;
    i = Math.max(0, Math.min(this.total - 1, i));
    const prev = this.active;
    this.active = i;
    for (const j of [prev, i]) {
      const li = this.rows.get(j);
      if (li) this._fill(li, this.record(j));
    }
    if (!focus) return;
    const top = i * ROW_H, s = this.scroller;
    if (top < s.scrollTop) s.scrollTop = top;
    else if (top + ROW_H > s.scrollTop + s.clientHeight) s.scrollTop = top + ROW_H - s.clientHeight;
    this._render();
    this.rows.get(i)?.querySelector('.open-btn').focus({ preventScroll: true });
  }

  _key(e) {
    const li = e.target.closest('li[data-index]');
    if (!li || e.altKey || e.ctrlKey || e.metaKey) return;
    const i = Number(li.dataset.index);
    const page = Math.max(1, Math.floor(this.scroller.clientHeight / ROW_H) - 1);
    const to = { ArrowDown: i + 1, ArrowUp: i - 1, PageDown: i + page, PageUp: i - page, Home: 0, End: this.total - 1 }[e.key];
    if (to !== undefined) {
      e.preventDefault();
      e.stopPropagation(); // not the player's keys
      this._setActive(to, true);
    } else if (e.key === 'Delete') {
      e.preventDefault();
      const m = this.record(i);
      if (m) this.cb.onDelete(m);
    } else if (e.key === 'ArrowLeft' || e.key === 'ArrowRight' || e.key === ' ') {
      e.stopPropagation();
    }
  }
}
