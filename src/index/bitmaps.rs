//! Bit columns of a sub-index snapshot: for each of the f code bits, one
//! bitmap over the global segment ids (bit `id` set when the segment's code
//! has that bit), and one bitmap of the ids that hold a segment at all.
//!
//! They are the bitmap-index form of the same inverted lists (column b is
//! the union of the lists L(v) of every v with bit b set), used when a query's
//! admissible sets are so large that walking their lists costs more than
//! evaluating 64 segment ids per machine word:
//!
//! * the admissible ids of a pattern, L(V) for V = {c : c & care = value},
//!   are the AND of |care| columns (or their complements) and `valid`;
//! * the shifted intersection ⋂ₙ (L(Vₙ) − n) of Eq. (1.7) is an AND of
//!   those bitmaps shifted right by n bits, computed block by block with
//!   every position's block built in L1 ([`and_terms`]);
//! * k mismatches are counted per id with k + 1 bit-sliced saturating
//!   counters (bit j of the count "at least j + 1 misses");
//! * maximal runs (adaptive hits) are followed by multi-word addition,
//!   [`run_ends`].
//!
//! Each loop is a plain pass over words with no data-dependent branch, so
//! the compiler vectorises it (compiled for AVX-512 and AVX2 too, chosen at
//! run time by [`crate::simd`]); the results are exact (no approximation: the
//! same hit sets as the list algorithms and the scans, which the tests
//! check).

// `dispatch!` defines `fn $name(args) -> R` running `$kernel(args)` built
// for the crate-wide SIMD level (`crate::simd`: AVX-512 or AVX2 when every
// feature of the level was detected, else the baseline target). The kernels
// are `#[inline(always)]` loops that the compiler vectorises for each;
// integer bit operations only, so every build gives the same bits.
use crate::simd::dispatch;

dispatch! {
    /// [`BitColumns::pattern_into`] for the CPU.
    fn pattern_into(cols: &BitColumns, n_bits: u32, care: u32, value: u32, out: &mut [u64]) -> ()
        = BitColumns::pattern_into_kernel
}

/// The bit columns (module docs). Ids ≥ the id space are zero in every
/// column, so a window running off the end never matches.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub(crate) struct BitColumns {
    n_words: usize,
    valid: Vec<u64>,
    /// Column b at `b * (n_words + 1) ..`, `n_words` words and one zero
    /// word of padding (so is `valid`), for shifted reads one word ahead.
    columns: Vec<u64>,
}

/// Sets id `id` in `valid` and in the columns (`stride` words apart) of
/// the bits of its code `c`.
#[inline]
fn set_code(valid: &mut [u64], columns: &mut [u64], stride: usize, id: usize, c: u32) {
    let (w, bit) = (id / 64, 1u64 << (id % 64));
    valid[w] |= bit;
    let mut rest = c;
    while rest != 0 {
        let b = rest.trailing_zeros() as usize;
        columns[b * stride + w] |= bit;
        rest &= rest - 1;
    }
}

impl BitColumns {
    /// The columns of `codes` (one per global id, `gap` at ids without a
    /// segment), `n_bits` code bits. Linear in the id space.
    pub(crate) fn new(codes: &[u32], n_bits: u32, gap: u32) -> BitColumns {
        let n_words = codes.len().div_ceil(64);
        let stride = n_words + 1;
        let mut valid = vec![0u64; stride];
        let mut columns = vec![0u64; stride * n_bits as usize];
        for (id, &c) in codes.iter().enumerate() {
            if c == gap {
                continue;
            }
            set_code(&mut valid, &mut columns, stride, id, c);
        }
        BitColumns {
            n_words,
            valid,
            columns,
        }
    }

    /// The columns after the ids in `changed` took the codes they have in
    /// `codes` (which may cover a larger id space than `self`): equal to
    /// [`BitColumns::new`] of `codes`, when every id whose code differs
    /// from the one `self` was built from lies in `changed`. The unchanged
    /// words are copied; linear in the words and the changed ids.
    pub(crate) fn updated(
        &self,
        codes: &[u32],
        n_bits: u32,
        gap: u32,
        changed: &[std::ops::Range<u32>],
    ) -> BitColumns {
        let n_words = codes.len().div_ceil(64);
        // the words kept (all of them: the id space only grows)
        let kept = self.n_words.min(n_words);
        let (old_stride, stride) = (self.n_words + 1, n_words + 1);
        let mut valid = vec![0u64; stride];
        valid[..kept].copy_from_slice(&self.valid[..kept]);
        let mut columns = vec![0u64; stride * n_bits as usize];
        if kept > 0 && self.columns.len() >= old_stride * n_bits as usize {
            for b in 0..n_bits as usize {
                columns[b * stride..b * stride + kept]
                    .copy_from_slice(&self.columns[b * old_stride..b * old_stride + kept]);
            }
        }
        for r in changed {
            let ids = r.start as usize..r.end as usize;
            for (id, &c) in ids.clone().zip(&codes[ids]) {
                let (w, bit) = (id / 64, 1u64 << (id % 64));
                valid[w] &= !bit;
                for b in 0..n_bits as usize {
                    columns[b * stride + w] &= !bit;
                }
                if c != gap {
                    set_code(&mut valid, &mut columns, stride, id, c);
                }
            }
        }
        BitColumns {
            n_words,
            valid,
            columns,
        }
    }

    /// Words per bitmap.
    pub(crate) fn n_words(&self) -> usize {
        self.n_words
    }

    /// Bytes held.
    pub(crate) fn heap_bytes(&self) -> usize {
        (self.valid.len() + self.columns.len()) * 8
    }

    /// Column b with its padding word (`n_words + 1` words).
    fn column(&self, b: u32) -> &[u64] {
        let (b, stride) = (b as usize, self.n_words + 1);
        &self.columns[b * stride..(b + 1) * stride]
    }

    /// The term of the pattern V = {c : c & care = value} read shifted by
    /// `shift` (for [`and_terms`]): the AND of the care columns, each
    /// flipped where the bit must be 0, and of `valid` unless some care bit
    /// must be 1 (a set bit implies a segment). `None` when a fixed bit
    /// lies above the code width (nothing matches).
    pub(crate) fn pattern_term(
        &self,
        n_bits: u32,
        care: u32,
        value: u32,
        shift: usize,
    ) -> Option<Term<'_>> {
        let full = super::query::low_bits(n_bits);
        if value & care & !full != 0 {
            return None;
        }
        let (care, value) = (care & full, value & care & full);
        let valid = (value == 0).then_some((self.valid.as_slice(), 0u64));
        let bits = (0..32)
            .filter(|b| care >> b & 1 == 1)
            .map(|b| (self.column(b), if value >> b & 1 == 1 { 0 } else { !0u64 }));
        let mut groups: Vec<Group> = Vec::with_capacity(MAX_GROUPS);
        let mut k = GROUP;
        for c in valid.into_iter().chain(bits) {
            if k == GROUP {
                groups.push([c; GROUP]);
                k = 0;
            }
            if let Some(g) = groups.last_mut() {
                g[k] = c;
            }
            k += 1;
        }
        Some(Term {
            groups,
            len: self.n_words + 1,
            shift,
        })
    }

    /// The ids of segments with `code & care == value` (among `n_bits`-bit
    /// codes), into `out[..n_words]`; `out[n_words..]` is zeroed (padding
    /// for shifted reads).
    pub(crate) fn pattern_into(&self, n_bits: u32, care: u32, value: u32, out: &mut [u64]) {
        pattern_into(self, n_bits, care, value, out)
    }

    /// The body of [`Self::pattern_into`]: the pattern's [`Term`] read
    /// unshifted.
    #[inline(always)]
    fn pattern_into_kernel(&self, n_bits: u32, care: u32, value: u32, out: &mut [u64]) {
        let n = self.n_words;
        let (head, tail) = out.split_at_mut(n);
        tail.fill(0);
        match self.pattern_term(n_bits, care, value, 0) {
            Some(t) => t.words_into(0, head),
            None => head.fill(0),
        }
    }

    /// The ids that hold a segment, into `out[..n_words]`, padding zeroed.
    pub(crate) fn valid_into(&self, out: &mut [u64]) {
        let n = self.n_words;
        out[..n].copy_from_slice(&self.valid[..n]);
        out[n..].fill(0);
    }
}

/// One factor of the shifted AND of [`and_terms`]: a bitmap M over the
/// ids, read shifted right by `shift` bits (bit k of the factor is bit
/// k + shift of M). Words past the end of M are zero (ids without a
/// segment).
#[derive(Clone)]
pub(crate) struct Term<'a> {
    /// M is the AND of the groups of (flipped) columns, every column `len`
    /// words long. A group that is not full repeats its first column
    /// (x & x = x).
    groups: Vec<Group<'a>>,
    len: usize,
    shift: usize,
}

/// At most this many columns are ANDed in one loop over the words.
const GROUP: usize = 5;

/// Groups of a term: `valid` and 32 code bits at most.
const MAX_GROUPS: usize = 33usize.div_ceil(GROUP);

impl<'a> Term<'a> {
    /// The term of a materialised bitmap `m` (zero past its end).
    pub(crate) fn bitmap(m: &'a [u64], shift: usize) -> Term<'a> {
        Term {
            groups: vec![[(m, 0); GROUP]],
            len: m.len(),
            shift,
        }
    }

    /// Words `lo ..` of M into `out` (zero past the end), one loop over the
    /// words per group of columns (so the columns of a group stay in
    /// registers and each is read once).
    #[inline(always)]
    fn words_into(&self, lo: usize, out: &mut [u64]) {
        let (groups, len) = (&self.groups, self.len);
        let avail = len.saturating_sub(lo).min(out.len());
        let (head, tail) = out.split_at_mut(avail);
        tail.fill(0);
        if avail == 0 {
            return;
        }
        for (i, g) in groups.iter().enumerate() {
            let [(a, fa), (b, fb), (c, fc), (d, fd), (e, fe)] =
                g.map(|(c, f)| (&c[lo..lo + avail], f));
            let words = head.iter_mut().zip(a.iter().zip(b).zip(c).zip(d).zip(e));
            for (o, ((((&a, &b), &c), &d), &e)) in words {
                let x = (a ^ fa) & (b ^ fb) & (c ^ fc) & (d ^ fd) & (e ^ fe);
                *o = if i == 0 { x } else { *o & x };
            }
        }
    }
}

/// A group of columns with their flips, ANDed in one loop.
type Group<'a> = [(&'a [u64], u64); GROUP];

/// Words per block of [`and_terms`]: a block that is empty skips the
/// remaining terms, and a term's columns at one block are still in L1 for
/// the next term (the positions of one query read the same columns at
/// nearby words). Measured on the benchmark's corpus: 32–128 words pay more
/// per block than they save, 2048 lose the L1 reuse.
const BLOCK: usize = 256;

dispatch! {
    /// `acc &= ⋀ₜ (Mₜ >> shiftₜ)` over the terms (`acc =` when `assign`),
    /// the shifted intersection ⋂ₙ (L(Vₙ) − n) of Eq. (1.7) as bitmaps,
    /// computed block by block ([`BLOCK`] words), terms in the order given
    /// (most selective first): each term's block is built from its columns
    /// in a buffer (every column word read once) and ANDed in shifted, and
    /// a block left as soon as it is empty. Returns
    /// whether any bit of `acc` is set. With no terms, `acc` is unchanged
    /// (or zero when `assign`). `scratch` holds the block buffer: at least
    /// [`scratch_words`] words.
    pub(crate) fn and_terms(terms: &[Term], acc: &mut [u64], scratch: &mut [u64], assign: bool) -> bool = and_terms_kernel
}

/// The scratch words [`and_terms`] needs for a bitmap of `words` words:
/// one block and a word.
pub(crate) fn scratch_words(words: usize) -> usize {
    BLOCK.min(words) + 1
}

/// The body of [`and_terms`].
#[inline(always)]
fn and_terms_kernel(terms: &[Term], acc: &mut [u64], scratch: &mut [u64], assign: bool) -> bool {
    if terms.is_empty() {
        if assign {
            acc.fill(0);
        }
        return acc.iter().any(|&w| w != 0);
    }
    let mut any = false;
    for (b, out) in acc.chunks_mut(BLOCK).enumerate() {
        let w0 = b * BLOCK;
        let m = &mut scratch[..=out.len()];
        for (i, t) in terms.iter().enumerate() {
            let (q, s) = (t.shift / 64, (t.shift % 64) as u32);
            t.words_into(w0 + q, m);
            let live = if assign && i == 0 {
                and_block::<true>(out, m, s)
            } else {
                and_block::<false>(out, m, s)
            };
            if !live {
                break;
            }
            if i + 1 == terms.len() {
                any = true;
            }
        }
    }
    any
}

/// `out (&)= (m >> s)` for `m` one word longer than `out`; whether any bit
/// of `out` is set.
#[inline(always)]
fn and_block<const ASSIGN: bool>(out: &mut [u64], m: &[u64], s: u32) -> bool {
    let mut any = 0u64;
    let mut put = |o: &mut u64, x: u64| {
        *o = if ASSIGN { x } else { *o & x };
        any |= *o;
    };
    if s == 0 {
        for (o, &x) in out.iter_mut().zip(m) {
            put(o, x);
        }
    } else {
        for (o, (&x, &y)) in out.iter_mut().zip(m.iter().zip(&m[1..])) {
            put(o, (x >> s) | (y << (64 - s)));
        }
    }
    any != 0
}

/// Word `w` of the bitmap `m` shifted right by `shift` bits (bit k of the
/// result = bit k + shift of `m`), for every `w` at once: calls
/// `f(word index, shifted word)`. `m` must be padded: `m.len() ≥ n + shift / 64 + 1`.
#[inline]
pub(crate) fn shifted_words(m: &[u64], shift: usize, n: usize, mut f: impl FnMut(usize, u64)) {
    let (q, s) = (shift / 64, (shift % 64) as u32);
    let lo = &m[q..q + n];
    if s == 0 {
        for (w, &x) in lo.iter().enumerate() {
            f(w, x);
        }
    } else {
        let hi = &m[q + 1..q + 1 + n];
        for (w, (&x, &y)) in lo.iter().zip(hi).enumerate() {
            f(w, (x >> s) | (y << (64 - s)));
        }
    }
}

dispatch! {
    /// acc &= (m >> shift), word by word; returns whether any bit survived.
    pub(crate) fn and_shifted(acc: &mut [u64], m: &[u64], shift: usize) -> bool = and_shifted_kernel
}

/// The body of [`and_shifted`].
#[inline(always)]
fn and_shifted_kernel(acc: &mut [u64], m: &[u64], shift: usize) -> bool {
    let n = acc.len();
    let (q, s) = (shift / 64, (shift % 64) as u32);
    let lo = &m[q..q + n];
    let mut any = 0u64;
    if s == 0 {
        for (a, &x) in acc.iter_mut().zip(lo) {
            *a &= x;
            any |= *a;
        }
    } else {
        let hi = &m[q + 1..q + 1 + n];
        for ((a, &x), &y) in acc.iter_mut().zip(lo).zip(hi) {
            *a &= (x >> s) | (y << (64 - s));
            any |= *a;
        }
    }
    any != 0
}

dispatch! {
    /// Σ lens[i] over the codes with `codes[i] & care == value`: the size
    /// |L(V)| of a pattern from the table of occurring codes and their list
    /// lengths, one branch-free pass (vectorised, dispatched like the others).
    pub(crate) fn pattern_count(codes: &[u32], lens: &[u32], care: u32, value: u32) -> usize
        = pattern_count_kernel
}

#[inline(always)]
fn pattern_count_kernel(codes: &[u32], lens: &[u32], care: u32, value: u32) -> usize {
    // u32 lanes: a list holds < 2^32 ids and the sum is taken per 2^16 codes
    let mut total = 0usize;
    for (c, l) in codes.chunks(1 << 16).zip(lens.chunks(1 << 16)) {
        let mut sum = 0u64;
        for (&c, &l) in c.iter().zip(l) {
            sum += u64::from(if c & care == value { l } else { 0 });
        }
        total += sum as usize;
    }
    total
}

/// The run starts of `m`: bits set in `m` whose predecessor is not,
/// m & ¬(m << 1) across words.
pub(crate) fn run_starts(m: &[u64], out: &mut [u64]) {
    let mut carry = 0u64;
    for (o, &x) in out.iter_mut().zip(m) {
        *o = x & !(x << 1 | carry);
        carry = x >> 63;
    }
}

/// For every run of ones in `m` that holds a bit of `alive` at its start,
/// the bit just after the run's end: (m + alive) & ¬m, one multi-word
/// addition whose carries run through the runs (the bit-parallel trick of
/// Myers-style matchers). `alive` must lie on run starts of `m`; a carry out
/// of the last word is dropped (callers pad with a zero word). Returns
/// whether any bit is set.
pub(crate) fn run_ends(m: &[u64], alive: &[u64], out: &mut [u64]) -> bool {
    let mut carry = false;
    let mut any = 0u64;
    for ((o, &x), &a) in out.iter_mut().zip(m).zip(alive) {
        let (s1, c1) = x.overflowing_add(a);
        let (s2, c2) = s1.overflowing_add(u64::from(carry));
        carry = c1 | c2;
        *o = s2 & !x;
        any |= *o;
    }
    any != 0
}

/// `m` with the bit order reversed over `m.len() * 64` bits: bit i of the
/// result is bit `64 m.len() − 1 − i` of `m`.
pub(crate) fn reversed(m: &[u64], out: &mut [u64]) {
    for (o, &x) in out.iter_mut().zip(m.iter().rev()) {
        *o = x.reverse_bits();
    }
}

/// Whether any bit in `from ..= to` is set (bits past the end are unset).
pub(crate) fn any_in(words: &[u64], from: u32, to: u32) -> bool {
    let n_bits = words.len() * 64;
    let (from, to) = (from as usize, (to as usize).min(n_bits.saturating_sub(1)));
    if from > to || from >= n_bits {
        return false;
    }
    let (wa, wb) = (from / 64, to / 64);
    let head = !0u64 << (from % 64);
    let tail = !0u64 >> (63 - to % 64);
    if wa == wb {
        return words[wa] & head & tail != 0;
    }
    words[wa] & head != 0 || words[wa + 1..wb].iter().any(|&w| w != 0) || words[wb] & tail != 0
}

/// The first id ≥ `from` whose bit is unset (`words.len() * 64` when there
/// is none).
pub(crate) fn next_zero(words: &[u64], from: u32) -> u32 {
    let mut w = from as usize / 64;
    let Some(&first) = words.get(w) else {
        return from.max((words.len() * 64) as u32);
    };
    let mut x = !first & (!0u64 << (from % 64));
    while x == 0 {
        w += 1;
        match words.get(w) {
            Some(&y) => x = !y,
            None => return (words.len() * 64) as u32,
        }
    }
    (w * 64) as u32 + x.trailing_zeros()
}

/// Whether bit `id` is set (false past the end).
#[inline]
pub(crate) fn test(words: &[u64], id: u32) -> bool {
    words
        .get(id as usize / 64)
        .is_some_and(|w| w >> (id % 64) & 1 == 1)
}

/// Sets bits `from ..= to` (clamped to the bitmap).
pub(crate) fn set_range(words: &mut [u64], from: usize, to: usize) {
    if words.is_empty() {
        return;
    }
    let to = to.min(words.len() * 64 - 1);
    if from > to {
        return;
    }
    let (wa, wb) = (from / 64, to / 64);
    let head = !0u64 << (from % 64);
    let tail = !0u64 >> (63 - to % 64);
    if wa == wb {
        words[wa] |= head & tail;
        return;
    }
    words[wa] |= head;
    for w in &mut words[wa + 1..wb] {
        *w = !0;
    }
    words[wb] |= tail;
}

/// The set bits of `words` in increasing order.
pub(crate) fn ids_of(words: &[u64]) -> Vec<u32> {
    let mut ids = Vec::new();
    for_each_one(words, |k| ids.push(k));
    ids
}

/// Calls `f(id)` for every set bit, in increasing order; runs of eight
/// empty words are skipped at once.
#[inline]
pub(crate) fn for_each_one(words: &[u64], mut f: impl FnMut(u32)) {
    let mut each = |w: usize, x: u64| {
        let mut x = x;
        while x != 0 {
            f((w * 64) as u32 + x.trailing_zeros());
            x &= x - 1;
        }
    };
    let chunks = words.chunks_exact(8);
    let rest = chunks.remainder();
    for (c, chunk) in chunks.enumerate() {
        let chunk: &[u64; 8] = chunk.try_into().expect("eight words");
        if chunk.iter().fold(0, |a, &w| a | w) == 0 {
            continue;
        }
        for (j, &x) in chunk.iter().enumerate() {
            each(c * 8 + j, x);
        }
    }
    let base = words.len() - rest.len();
    for (j, &x) in rest.iter().enumerate() {
        each(base + j, x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count_ones(words: &[u64]) -> usize {
        words.iter().map(|w| w.count_ones() as usize).sum()
    }

    const GAP: u32 = u32::MAX;

    /// The set bits, bit by bit (the oracle of `for_each_one` / `ids_of`).
    fn ids(words: &[u64]) -> Vec<u32> {
        (0..(words.len() * 64) as u32)
            .filter(|&i| test(words, i))
            .collect()
    }

    #[test]
    fn patterns_select_the_codes_bit_by_bit() {
        // 130 ids (three words), codes cycling 0..8 with a gap every 7th id
        let codes: Vec<u32> = (0..130u32)
            .map(|i| if i % 7 == 6 { GAP } else { i % 8 })
            .collect();
        let cols = BitColumns::new(&codes, 3, GAP);
        assert_eq!(cols.n_words(), 3);
        let mut out = vec![!0u64; 5];
        for care in 0..8u32 {
            for value in 0..8u32 {
                cols.pattern_into(3, care, value, &mut out);
                let want: Vec<u32> = (0..130u32)
                    .filter(|&i| {
                        codes[i as usize] != GAP && codes[i as usize] & care == value & care
                    })
                    .collect();
                assert_eq!(ids(&out), want, "care {care:03b} value {value:03b}");
                assert_eq!(&out[3..], &[0, 0]);
            }
        }
        // a fixed bit above the code width matches nothing
        cols.pattern_into(3, 0b1000, 0b1000, &mut out);
        assert_eq!(count_ones(&out), 0);
        cols.valid_into(&mut out);
        assert_eq!(count_ones(&out), 130 - 130 / 7 - usize::from(130 % 7 == 0));
    }

    /// `n` pseudo-random codes of `bits` bits, a gap at every id ≡ `at`
    /// (mod `every`).
    fn scrambled(n: u32, every: u32, at: u32, bits: u32) -> Vec<u32> {
        (0..n)
            .map(|i| {
                if i % every == at {
                    GAP
                } else {
                    i.wrapping_mul(2_654_435_761) >> (32 - bits)
                }
            })
            .collect()
    }

    /// The portable build of every kernel gives what the dispatched one
    /// (AVX-512 or AVX2 where the CPU has them) gives.
    #[test]
    fn portable_kernels_equal_the_dispatched_ones() {
        let codes = scrambled(1000, 13, 0, 6);
        let cols = BitColumns::new(&codes, 6, GAP);
        let n = cols.n_words();
        for (care, value) in [
            (0u32, 0u32),
            (0b1, 1),
            (0b110101, 0b100001),
            (63, 17),
            (0b11, 0),
        ] {
            let (mut a, mut b) = (vec![0u64; n + 2], vec![0u64; n + 2]);
            cols.pattern_into(6, care, value, &mut a);
            cols.pattern_into_kernel(6, care, value, &mut b);
            assert_eq!(a, b);
            for shift in [0, 3, 64, 70] {
                let (mut x, mut y) = (vec![!0u64; n], vec![!0u64; n]);
                let mut m = a.clone();
                m.resize(n + shift / 64 + 1, 0);
                assert_eq!(
                    and_shifted(&mut x, &m, shift),
                    and_shifted_kernel(&mut y, &m, shift)
                );
                assert_eq!(x, y);
            }
            let lens: Vec<u32> = (0..codes.len() as u32).map(|i| i % 7).collect();
            assert_eq!(
                pattern_count(&codes, &lens, care, value),
                pattern_count_kernel(&codes, &lens, care, value)
            );
        }
    }

    #[test]
    fn run_ends_mark_the_bit_after_each_marked_run() {
        // runs of ones across word boundaries, every other run marked
        let n = 4;
        let mut m = vec![0u64; n];
        let runs = [(0usize, 3usize), (10, 70), (72, 72), (100, 190), (192, 250)];
        for &(a, b) in &runs {
            set_range(&mut m, a, b);
        }
        let mut alive = vec![0u64; n];
        for &(a, _) in runs.iter().step_by(2) {
            alive[a / 64] |= 1 << (a % 64);
        }
        let mut starts = vec![0u64; n];
        run_starts(&m, &mut starts);
        assert_eq!(
            ids(&starts),
            runs.iter().map(|r| r.0 as u32).collect::<Vec<_>>()
        );
        let mut out = vec![0u64; n];
        assert!(run_ends(&m, &alive, &mut out));
        let want: Vec<u32> = runs.iter().step_by(2).map(|r| r.1 as u32 + 1).collect();
        assert_eq!(ids(&out), want);
        let mut r = vec![0u64; n];
        reversed(&m, &mut r);
        let back: Vec<u32> = ids(&r).iter().map(|&i| 255 - i).rev().collect();
        assert_eq!(back, ids(&m));
    }

    #[test]
    fn ranges_set_exactly_their_bits() {
        for (from, to) in [
            (0, 0),
            (3, 70),
            (64, 127),
            (5, 5),
            (60, 200),
            (190, 400),
            (10, 9),
        ] {
            let mut w = vec![0u64; 3];
            set_range(&mut w, from, to);
            let want: Vec<u32> = (0..192u32)
                .filter(|&i| i as usize >= from && i as usize <= to)
                .collect();
            assert_eq!(ids(&w), want, "{from}..={to}");
            assert!(want.iter().all(|&i| test(&w, i)));
            assert!(!test(&w, 192));
            for (a, b) in [
                (0u32, 0u32),
                (0, 191),
                (4, 9),
                (60, 66),
                (120, 130),
                (150, 300),
                (191, 191),
            ] {
                let any = (a..=b).any(|i| test(&w, i));
                assert_eq!(any_in(&w, a, b), any, "{from}..={to}: {a}..={b}");
            }
        }
    }

    /// The blocked AND of shifted terms equals materialising every
    /// pattern and ANDing it shifted, one term after another; patterns and
    /// materialised bitmaps, shifts inside and across words and past the
    /// end, several blocks, the portable kernel included.
    #[test]
    fn blocked_terms_equal_shifted_ands_one_by_one() {
        let codes = scrambled((160 * BLOCK + 77) as u32, 11, 5, 7);
        let cols = BitColumns::new(&codes, 7, GAP);
        let n = cols.n_words();
        assert!(n > 2 * BLOCK);
        // up to five columns are read directly, more go through the buffer
        let pats = [
            (0u32, 0u32),
            (0b1, 1),
            (0b10110, 0b00100),
            (0b1111, 0b1010),
            (0b11111, 7),
            (0b1111, 0),
            (0b111_1111, 0b101_0101),
            (0b11_1111, 0),
        ];
        let shifts = [
            0usize,
            1,
            17,
            63,
            64,
            130,
            64 * BLOCK + 3,
            64 * n - 2,
            64 * n + 70,
        ];
        let longest = shifts.iter().max().unwrap() / 64 + 2;
        let mats: Vec<Vec<u64>> = pats
            .iter()
            .map(|&(care, value)| {
                let mut m = vec![0u64; n + longest];
                cols.pattern_into(7, care, value, &mut m);
                m
            })
            .collect();
        let start: Vec<u64> = (0..n as u64)
            .map(|w| w.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1 << (w % 64))
            .collect();
        for (case, &a) in shifts.iter().enumerate() {
            // two to four terms: patterns and materialised bitmaps
            let picks: Vec<(usize, usize, bool)> = (0..2 + case % 3)
                .map(|j| {
                    (
                        (case + 2 * j) % pats.len(),
                        shifts[(case * 3 + j * 5) % shifts.len()].min(a + 40 * j),
                        j % 2 == 1,
                    )
                })
                .collect();
            let terms: Vec<Term> = picks
                .iter()
                .map(|&(p, shift, mat)| {
                    if mat {
                        Term::bitmap(&mats[p][..n + 1], shift)
                    } else {
                        cols.pattern_term(7, pats[p].0, pats[p].1, shift).unwrap()
                    }
                })
                .collect();
            for assign in [false, true] {
                let mut want = if assign {
                    vec![!0u64; n]
                } else {
                    start.clone()
                };
                for &(p, shift, _) in &picks {
                    and_shifted(&mut want, &mats[p], shift);
                }
                let mut got = start.clone();
                let mut scratch = vec![0u64; scratch_words(n)];
                let any = and_terms(&terms, &mut got, &mut scratch, assign);
                assert_eq!(got, want, "case {case} {picks:?} assign {assign}");
                assert_eq!(any, count_ones(&want) > 0);
                assert_eq!(ids_of(&got), ids(&want));
                let mut portable = start.clone();
                and_terms_kernel(&terms, &mut portable, &mut scratch, assign);
                assert_eq!(portable, want);
            }
        }
        // a term reaching past the end after one that filled the buffer:
        // its words past the columns are zero, not the last term's
        for tail in [64 * n - 2, 64 * n + 70, 64 * (n - 3)] {
            for mat in [false, true] {
                let second = if mat {
                    Term::bitmap(&mats[1][..n + 1], tail)
                } else {
                    cols.pattern_term(7, pats[1].0, pats[1].1, tail).unwrap()
                };
                let terms = [cols.pattern_term(7, 0, 0, 0).unwrap(), second];
                let mut want = vec![!0u64; n];
                and_shifted(&mut want, &mats[0], 0);
                and_shifted(&mut want, &mats[1], tail);
                let mut got = vec![0u64; n];
                and_terms(&terms, &mut got, &mut vec![!0; scratch_words(n)], true);
                assert_eq!(got, want, "past the end at {tail}, bitmap {mat}");
            }
        }
        // no terms: unchanged, or nothing when assigning
        let mut acc = start.clone();
        assert!(and_terms(&[], &mut acc, &mut [], false));
        assert_eq!(acc, start);
        assert!(!and_terms(&[], &mut acc, &mut [], true));
        assert_eq!(acc, vec![0; n]);
        // a fixed bit above the code width admits nothing
        assert!(cols.pattern_term(7, 1 << 7, 1 << 7, 0).is_none());
    }

    #[test]
    fn next_zero_finds_the_first_unset_bit_from_a_start() {
        let mut w = vec![0u64; 4];
        set_range(&mut w, 3, 130);
        set_range(&mut w, 140, 255);
        assert_eq!(next_zero(&[!0u64; 2], 5), 128);
        for from in 0..300u32 {
            let want = (from..).find(|&i| !test(&w, i)).unwrap();
            // bits past the end count as unset, as in `test`
            assert_eq!(next_zero(&w, from), want, "from {from}");
        }
    }

    #[test]
    fn pattern_counts_add_the_lengths_of_matching_codes() {
        let codes: Vec<u32> = (0..300).map(|i| (i * 7) % 64).collect();
        let lens: Vec<u32> = (0..300).map(|i| i % 5 + 1).collect();
        for (care, value) in [(0, 0), (0b1, 1), (0b101, 0b100), (63, 21), (0b1000000, 0)] {
            let want: usize = codes
                .iter()
                .zip(&lens)
                .filter(|(&c, _)| c & care == value)
                .map(|(_, &l)| l as usize)
                .sum();
            assert_eq!(
                pattern_count(&codes, &lens, care, value),
                want,
                "{care:b} {value:b}"
            );
        }
    }

    #[test]
    fn shifted_and_keeps_bits_whose_successor_is_set() {
        for shift in [0usize, 1, 5, 63, 64, 65, 127, 130] {
            let n = 3;
            let pad = n + shift / 64 + 1;
            let mut m = vec![0u64; pad];
            let set: Vec<usize> = (0..(n * 64))
                .filter(|i| i % 3 == 0 || i % 11 == 0)
                .collect();
            for &i in &set {
                m[i / 64] |= 1 << (i % 64);
            }
            let mut acc = vec![!0u64; n];
            let any = and_shifted(&mut acc, &m, shift);
            let want: Vec<u32> = (0..(n * 64))
                .filter(|&k| set.contains(&(k + shift)))
                .map(|k| k as u32)
                .collect();
            assert_eq!(ids(&acc), want, "shift {shift}");
            assert_eq!(any, !want.is_empty());
            let mut got = vec![0u64; n];
            shifted_words(&m, shift, n, |w, x| got[w] = x);
            assert_eq!(got, acc, "shift {shift}");
        }
    }
}

/// Every kernel built by `dispatch!`, at every SIMD level this CPU has,
/// against its portable build on random inputs: lengths that are not
/// multiples of 64 ids, of the vector widths or of [`BLOCK`], shifts inside,
/// across and past the words, dense and sparse words.
#[cfg(test)]
mod dispatch_tests {
    use super::*;
    use crate::simd::compare_levels;
    use proptest::prelude::*;

    const GAP: u32 = u32::MAX;

    /// splitmix64: the words of the random inputs from one seed.
    fn words(seed: u64) -> impl FnMut() -> u64 {
        let mut x = seed;
        move || {
            x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }
    }

    /// `n` words of density `kind`: all ones, dense, sparse, very sparse.
    fn bitmap(seed: u64, n: usize, kind: u8) -> Vec<u64> {
        let mut r = words(seed);
        (0..n)
            .map(|_| match kind % 4 {
                0 => !0,
                1 => r(),
                2 => r() & r(),
                _ => r() & r() & r() & r() & r(),
            })
            .collect()
    }

    /// `n` codes of `bits` bits, about one in `gap_every` a gap.
    fn codes(seed: u64, n: usize, bits: u32, gap_every: u64) -> Vec<u32> {
        let mut r = words(seed);
        (0..n)
            .map(|_| {
                let x = r();
                if x % gap_every == 0 {
                    GAP
                } else {
                    (x >> 32) as u32 & super::super::query::low_bits(bits)
                }
            })
            .collect()
    }

    fn check(r: Result<Vec<crate::simd::Level>, String>) -> Result<(), TestCaseError> {
        r.map(|_| ()).map_err(TestCaseError::fail)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]

        #[test]
        fn pattern_into_at_every_level_equals_the_portable_build(
            seed in any::<u64>(),
            n in 0usize..5000,
            bits in 1u32..=12,
            gap_every in 2u64..20,
            care in any::<u32>(),
            value in any::<u32>(),
            narrow in any::<bool>(),
            pad in 0usize..3,
        ) {
            let codes = codes(seed, n, bits, gap_every);
            let cols = BitColumns::new(&codes, bits, GAP);
            // mostly patterns inside the code width, sometimes a fixed bit above it
            let mask = if narrow { super::super::query::low_bits(bits) } else { !0 };
            let (care, value) = (care & mask, value & mask);
            let len = cols.n_words() + pad;
            let mut want = vec![!0u64; len];
            cols.pattern_into_kernel(bits, care, value, &mut want);
            check(compare_levels(&want, || {
                let mut out = vec![!0u64; len];
                pattern_into(&cols, bits, care, value, &mut out);
                out
            }))?;
        }

        #[test]
        fn and_terms_at_every_level_equals_the_portable_build(
            seed in any::<u64>(),
            n in 0usize..(3 * BLOCK * 64 + 1000),
            bits in 1u32..=8,
            terms in prop::collection::vec(
                (any::<bool>(), any::<u32>(), any::<u32>(), 0usize..1 << 16, 0u8..4, 0usize..4),
                0..6,
            ),
            assign in any::<bool>(),
            kind in 0u8..4,
        ) {
            let codes = codes(seed, n, bits, 7);
            let cols = BitColumns::new(&codes, bits, GAP);
            let nw = cols.n_words();
            let full = super::super::query::low_bits(bits);
            // shifts inside and across words, up to past the end
            let shifts: Vec<usize> = terms.iter().map(|t| t.3 % (64 * nw + 130)).collect();
            let mats: Vec<Vec<u64>> = terms
                .iter()
                .enumerate()
                .map(|(i, t)| bitmap(seed ^ i as u64, nw + t.5, t.4))
                .collect();
            let terms: Vec<Term> = terms
                .iter()
                .zip(&shifts)
                .zip(&mats)
                .filter_map(|((t, &shift), m)| {
                    if t.0 {
                        cols.pattern_term(bits, t.1 & full, t.2, shift)
                    } else {
                        Some(Term::bitmap(m, shift))
                    }
                })
                .collect();
            let start = bitmap(!seed, nw, kind);
            let run = |f: fn(&[Term], &mut [u64], &mut [u64], bool) -> bool| {
                let mut acc = start.clone();
                // a dirty scratch buffer: no result may depend on it
                let mut scratch = bitmap(seed, scratch_words(nw) + 1, 1);
                let any = f(&terms, &mut acc, &mut scratch, assign);
                (any, acc)
            };
            let want = run(and_terms_kernel);
            check(compare_levels(&want, || run(and_terms)))?;
        }

        #[test]
        fn and_shifted_at_every_level_equals_the_portable_build(
            seed in any::<u64>(),
            n in 0usize..1500,
            shift in 0usize..(64 * 9),
            extra in 0usize..3,
            kinds in (0u8..4, 0u8..4),
        ) {
            let acc = bitmap(seed, n, kinds.0);
            let m = bitmap(!seed, n + shift / 64 + 1 + extra, kinds.1);
            let mut a = acc.clone();
            let want = (and_shifted_kernel(&mut a, &m, shift), a);
            check(compare_levels(&want, || {
                let mut a = acc.clone();
                (and_shifted(&mut a, &m, shift), a)
            }))?;
        }

        #[test]
        fn pattern_count_at_every_level_equals_the_portable_build(
            seed in any::<u64>(),
            // past the 2^16 codes summed per chunk now and then
            n in prop_oneof![0usize..3000, 60_000usize..140_000],
            bits in 1u32..=16,
            care in any::<u32>(),
            value in any::<u32>(),
            len_bits in 1u32..=32,
        ) {
            let codes = codes(seed, n, bits, u64::MAX);
            let mut r = words(!seed);
            let lens: Vec<u32> = (0..n).map(|_| (r() as u32) >> (32 - len_bits)).collect();
            let care = care & super::super::query::low_bits(bits + 1);
            let value = if seed % 3 == 0 { value } else { value & care };
            let want = pattern_count_kernel(&codes, &lens, care, value);
            check(compare_levels(&want, || pattern_count(&codes, &lens, care, value)))?;
        }
    }
}
