// 3-D skeleton playback on a <canvas>: a small perspective projection of
// the joint positions (metres, Y up), orbit by dragging, zoom with the wheel.

import { fitCanvas } from './util.js';

const LEFT = '#1f5fbf';
const RIGHT = '#c0392b';
const CENTRE = '#333333';

/** Plays one motion's trajectories, optionally looping a frame range. */
export class Player {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {(frame:number)=>void} onFrame called whenever the shown frame changes
   */
  constructor(canvas, onFrame = () => {}) {
    this.canvas = canvas;
    this.onFrame = onFrame;
    this.traj = null;
    this.frame = 0;
    this.pos = 0; // fractional frame
    this.playing = false;
    this.speed = 1;
    this.range = null; // [from, to] native frames, inclusive
    this.yaw = 0.6;
    this.pitch = 0.25;
    this.dist = 3.2;
    this._last = null;
    this._drag = null;
    canvas.addEventListener('pointerdown', (e) => {
      this._drag = { x: e.clientX, y: e.clientY, yaw: this.yaw, pitch: this.pitch };
      canvas.setPointerCapture(e.pointerId);
    });
    canvas.addEventListener('pointermove', (e) => {
      if (!this._drag) return;
      this.yaw = this._drag.yaw + (e.clientX - this._drag.x) * 0.01;
      this.pitch = Math.max(-1.2, Math.min(1.4, this._drag.pitch + (e.clientY - this._drag.y) * 0.01));
      this.draw();
    });
    const end = () => { this._drag = null; };
    canvas.addEventListener('pointerup', end);
    canvas.addEventListener('pointercancel', end);
    canvas.addEventListener('wheel', (e) => {
      e.preventDefault();
      this.dist = Math.max(1.5, Math.min(20, this.dist * Math.exp(e.deltaY * 0.001)));
      this.draw();
    }, { passive: false });
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  /** Number of frames of the loaded motion (0 when none). */
  get nFrames() { return this.traj ? this.traj.positions.length : 0; }

  /** Loads trajectories (`GET /v1/motions/{id}/trajectories`). */
  load(traj, range = null) {
    this.traj = traj;
    const names = traj.joints;
    this.parents = traj.parents || names.map(() => null);
    this.side = names.map((n) => (n.startsWith('l') ? LEFT : n.startsWith('r') && n !== 'root' ? RIGHT : CENTRE));
    // Floor height and the centre of the motion, for the camera.
    let minY = Infinity;
    for (const f of traj.positions) for (const p of f) minY = Math.min(minY, p[1]);
    this.floor = Number.isFinite(minY) ? minY : 0;
    this.setRange(range);
    this.seek(range ? range[0] : 0);
  }

  /** Loops playback within [from, to] (native frames), or the whole motion for null. */
  setRange(range) {
    this.range = range;
  }

  _bounds() {
    const n = this.nFrames;
    if (!this.range) return [0, Math.max(0, n - 1)];
    return [Math.max(0, this.range[0]), Math.min(n - 1, this.range[1])];
  }

  /** Shows frame `f` (clamped). */
  seek(f) {
    const n = this.nFrames;
    if (!n) return;
    this.pos = Math.max(0, Math.min(n - 1, f));
    this.frame = Math.round(this.pos);
    this.onFrame(this.frame);
    this.draw();
  }

  /** Moves by `d` frames. */
  step(d) { this.seek(this.frame + d); }

  play() {
    if (!this.nFrames || this.playing) return;
    const [a, b] = this._bounds();
    if (this.frame >= b) this.seek(a);
    this.playing = true;
    this._last = null;
    requestAnimationFrame((t) => this._tick(t));
  }

  pause() { this.playing = false; }

  toggle() { if (this.playing) this.pause(); else this.play(); }

  _tick(t) {
    if (!this.playing) return;
    if (this._last !== null) {
      const dt = Math.min(0.1, (t - this._last) / 1000);
      const [a, b] = this._bounds();
      let p = this.pos + dt * this.traj.fps * this.speed;
      if (p > b) p = this.range ? a : b;
      if (p < a) p = a;
      this.pos = p;
      const fr = Math.round(p);
      if (fr !== this.frame) { this.frame = fr; this.onFrame(fr); }
      this.draw();
      if (!this.range && p >= b) { this.playing = false; this.onFrame(this.frame); return; }
    }
    this._last = t;
    requestAnimationFrame((x) => this._tick(x));
  }

  /** Draws the current frame. */
  draw() {
    const { ctx, w, h } = fitCanvas(this.canvas);
    ctx.fillStyle = '#f7f7f4';
    ctx.fillRect(0, 0, w, h);
    if (!this.traj || !this.nFrames) {
      ctx.fillStyle = '#555';
      ctx.font = '14px system-ui, sans-serif';
      ctx.fillText('no motion loaded', 12, 24);
      return;
    }
    const frame = this.traj.positions[this.frame];
    const root = frame[0];
    const cx = root[0], cz = root[2], cy = this.floor + 0.9;
    const cyaw = Math.cos(this.yaw), syaw = Math.sin(this.yaw);
    const cp = Math.cos(this.pitch), sp = Math.sin(this.pitch);
    const f = 0.9 * Math.min(w, h) * 1.4;
    const project = (p) => {
      const x = p[0] - cx, y = p[1] - cy, z = p[2] - cz;
      const x1 = cyaw * x - syaw * z;
      const z1 = syaw * x + cyaw * z;
      const y2 = cp * y - sp * z1;
      const z2 = sp * y + cp * z1 + this.dist;
      if (z2 < 0.1) return null;
      return [w / 2 + (f * x1) / z2, h * 0.55 - (f * y2) / z2, z2];
    };
    // Floor grid around the root.
    ctx.strokeStyle = '#d0d0c8';
    ctx.lineWidth = 1;
    const gx = Math.round(cx), gz = Math.round(cz);
    for (let i = -3; i <= 3; i++) {
      for (const [a, b] of [
        [[gx + i, this.floor, gz - 3], [gx + i, this.floor, gz + 3]],
        [[gx - 3, this.floor, gz + i], [gx + 3, this.floor, gz + i]],
      ]) {
        const pa = project(a), pb = project(b);
        if (!pa || !pb) continue;
        ctx.beginPath(); ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]); ctx.stroke();
      }
    }
    const pts = frame.map(project);
    // Bones, far ones first.
    const bones = [];
    this.parents.forEach((p, j) => { if (p !== null && p !== undefined && pts[j] && pts[p]) bones.push([j, p]); });
    bones.sort((a, b) => (pts[b[0]][2] + pts[b[1]][2]) - (pts[a[0]][2] + pts[a[1]][2]));
    ctx.lineCap = 'round';
    for (const [j, p] of bones) {
      ctx.strokeStyle = this.side[j];
      ctx.lineWidth = Math.max(2, 14 / pts[j][2]);
      ctx.beginPath(); ctx.moveTo(pts[p][0], pts[p][1]); ctx.lineTo(pts[j][0], pts[j][1]); ctx.stroke();
    }
    ctx.fillStyle = '#111';
    for (const q of pts) if (q) { ctx.beginPath(); ctx.arc(q[0], q[1], Math.max(2, 10 / q[2]), 0, 7); ctx.fill(); }
  }
}
