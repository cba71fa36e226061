// Help when a query by example finds little: looser variants of a query
// (`POST /v1/queries` bodies), each one step away from it. The UI counts
// the hits of each and offers them as one-click buttons.

/** The body parts a query can be narrowed to (one at a time). */
export const PARTS = ['left-arm', 'right-arm', 'torso', 'left-leg', 'right-leg'];
const EXPAND = { arms: ['left-arm', 'right-arm'], legs: ['left-leg', 'right-leg'] };

/** Whether a hit is the query's own example (same motion, overlapping frames). */
export function isExample(hit, example) {
  return hit.motion_id === example.motion_id && hit.start_frame <= example.to_frame && hit.end_frame >= example.from_frame;
}

/**
 * The relaxations of a query body: `[{kind, label, body}]`, where `body` is
 * the looser query. Kinds: `part` (fewer features: one body part),
 * `mismatch` (1–2 positions may fail), `mode` (exact → fuzzy, fuzzy →
 * adaptive), `range` (a shorter example: its middle, first or second half).
 */
export function relaxations(body) {
  const out = [];
  const base = { ...body, example: { ...body.example } };
  delete base.limit;
  // Fewer features: each single body part of the query's parts (all five
  // when it uses every feature).
  let parts = [];
  if (body.body_part) parts = body.body_part.split('+').flatMap((p) => EXPAND[p] || [p]).filter((p) => PARTS.includes(p));
  else if (!body.features) parts = PARTS;
  if (parts.length > 1 || (!body.body_part && !body.features)) {
    // An exact query cannot leave features out (a part's mask splits its
    // sub-index), so such a query becomes adaptive, the mode made for masks.
    const exact = body.mode === 'exact';
    for (const p of parts) {
      const b = { ...base, body_part: p, mode: exact ? 'adaptive' : body.mode };
      delete b.features;
      if (b.mode === 'adaptive') delete b.mismatches;
      out.push({ kind: 'part', label: `only the ${p.replace('-', ' ')}${exact ? ' (adaptive)' : ''}`, body: b });
    }
  }
  // Mismatches: adaptive queries take none, so those become fuzzy ones.
  const k = body.mismatches || 0;
  for (const m of [1, 2]) {
    if (m <= k) continue;
    const mode = body.mode === 'adaptive' ? 'fuzzy' : body.mode;
    out.push({ kind: 'mismatch', label: `${mode}, ${m} mismatch${m > 1 ? 'es' : ''}`, body: { ...base, mode, mismatches: m } });
  }
  // A looser mode.
  if (body.mode === 'exact') out.push({ kind: 'mode', label: 'exact → fuzzy', body: { ...base, mode: 'fuzzy' } });
  if (body.mode === 'exact' || body.mode === 'fuzzy') {
    const b = { ...base, mode: 'adaptive' };
    delete b.mismatches;
    out.push({ kind: 'mode', label: `${body.mode} → adaptive`, body: b });
  }
  // A shorter example range.
  const { from_frame: a, to_frame: z } = body.example;
  const n = z - a + 1;
  if (n >= 8) {
    const q = Math.floor(n / 4), h = Math.floor(n / 2);
    for (const [label, from, to] of [['the middle half', a + q, z - q], ['the first half', a, a + h - 1], ['the second half', a + h, z]]) {
      out.push({ kind: 'range', label: `${label} of the example (frames ${from}–${to})`, body: { ...base, example: { ...base.example, from_frame: from, to_frame: to } } });
    }
  }
  return out;
}
