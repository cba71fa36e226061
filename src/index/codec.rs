//! The byte format of a [`MotionIndex`] (the serializer of the index; the
//! server stores these bytes). Little endian, LEB128 varints (`v`):
//!
//! ```text
//! magic  "RELMOIX\0"                       8 bytes
//! version u32                              FORMAT_VERSION
//! body_len u64
//! body:
//!   next_doc v, n_docs v
//!   per document: id v, name_len v, name (UTF-8), fps f64, n_frames v, step v, n_frames_30 v
//!   n_parts v
//!   per sub-index: mask u64, id_space v, n_docs v
//!     per document: id v, base v, n_segments v, then per segment: code v, len v
//!     n_lists v; per list: code v, n_bytes v, roaring bitmap (portable format)
//! checksum u64                             FNV-1a 64 of the body
//! ```
//!
//! Segment start frames are not stored (prefix sums of the lengths).
//! Decoding never panics: truncation, a bad checksum, an unknown version,
//! impossible counts, invalid segment tables, or lists that disagree with
//! the segment tables are [`IndexError`]s.

use std::collections::BTreeMap;

use roaring::RoaringBitmap;

use super::error::IndexError;
use super::writer::lists::{DocSegments, InvertedIndex};
use super::writer::{DocInfo, MotionIndex};
use super::DocId;
use crate::segment::Segment;

/// The format version written.
pub const FORMAT_VERSION: u32 = 1;
/// The oldest format version this build reads.
pub const OLDEST_SUPPORTED_VERSION: u32 = 1;
const MAGIC: &[u8; 8] = b"RELMOIX\0";

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn put_v(out: &mut Vec<u8>, mut x: u64) {
    while x >= 0x80 {
        out.push((x as u8) | 0x80);
        x >>= 7;
    }
    out.push(x as u8);
}

/// fps f64, n_frames v, step v, n_frames_30 v.
fn put_doc_info(b: &mut Vec<u8>, d: &DocInfo) {
    b.extend_from_slice(&d.fps.to_le_bytes());
    put_v(b, d.n_frames as u64);
    put_v(b, d.step as u64);
    put_v(b, d.n_frames_30 as u64);
}

impl MotionIndex {
    /// Serialises the index (format in the `codec` module's docs).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::new();
        put_v(&mut b, self.next_doc as u64);
        put_v(&mut b, self.docs.len() as u64);
        for (&id, d) in &self.docs {
            put_v(&mut b, id as u64);
            put_v(&mut b, d.name.len() as u64);
            b.extend_from_slice(d.name.as_bytes());
            put_doc_info(&mut b, d);
        }
        put_v(&mut b, self.parts.len() as u64);
        for p in &self.parts {
            b.extend_from_slice(&p.projection().mask().to_le_bytes());
            put_v(&mut b, p.id_space() as u64);
            put_v(&mut b, p.n_documents() as u64);
            for (id, e) in p.documents() {
                put_v(&mut b, id as u64);
                put_v(&mut b, e.base as u64);
                put_v(&mut b, e.segments.len() as u64);
                for s in &e.segments {
                    put_v(&mut b, s.code as u64);
                    put_v(&mut b, s.len as u64);
                }
            }
            put_v(&mut b, p.n_lists() as u64);
            for (code, list) in p.lists() {
                put_v(&mut b, code as u64);
                put_v(&mut b, list.serialized_size() as u64);
                list.serialize_into(&mut b)
                    .expect("writing into a Vec cannot fail");
            }
        }
        let mut out = Vec::with_capacity(b.len() + 28);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(b.len() as u64).to_le_bytes());
        out.extend_from_slice(&b);
        out.extend_from_slice(&fnv1a(&b).to_le_bytes());
        out
    }

    /// Reads an index written by [`MotionIndex::to_bytes`], checking it
    /// completely (see the `codec` module's docs).
    pub fn from_bytes(bytes: &[u8]) -> Result<MotionIndex, IndexError> {
        let corrupt = |m: String| IndexError::Corrupt(m);
        if bytes.len() < 20 || &bytes[..8] != MAGIC {
            return Err(corrupt("not a relmo index (bad magic bytes)".into()));
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        if !(OLDEST_SUPPORTED_VERSION..=FORMAT_VERSION).contains(&version) {
            return Err(IndexError::IncompatibleVersion {
                found: version,
                oldest: OLDEST_SUPPORTED_VERSION,
                newest: FORMAT_VERSION,
            });
        }
        let body_len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
        let rest = &bytes[20..];
        if body_len.checked_add(8) != Some(rest.len() as u64) {
            return Err(corrupt(format!(
                "body length {body_len} does not match the {} bytes present",
                rest.len().saturating_sub(8)
            )));
        }
        let (body, sum) = rest.split_at(body_len as usize);
        let sum = u64::from_le_bytes(sum.try_into().expect("8 bytes"));
        if fnv1a(body) != sum {
            return Err(corrupt("checksum mismatch".into()));
        }
        decode_body(&mut Reader { b: body, pos: 0 })
    }
}

/// Magic bytes of one document's record ([`MotionIndex::document_bytes`]).
const DOC_MAGIC: &[u8; 4] = b"RXD1";

impl MotionIndex {
    /// One document as its own record, so that a store persists a change
    /// of the index at the cost of the documents changed, whatever the
    /// index's size:
    ///
    /// ```text
    /// magic "RXD1", doc id v, fps f64, n_frames v, step v, n_frames_30 v,
    /// n_parts v; per sub-index: mask u64, n_segments v, per segment: code v, len v;
    /// checksum u64 (FNV-1a 64 of everything before it)
    /// ```
    ///
    /// The name is not in it (the store keys the record by it). `None` when
    /// the document is not in the index.
    pub fn document_bytes(&self, doc: DocId) -> Option<Vec<u8>> {
        let d = self.docs.get(&doc)?;
        let mut b = DOC_MAGIC.to_vec();
        put_v(&mut b, doc as u64);
        put_doc_info(&mut b, d);
        put_v(&mut b, self.parts.len() as u64);
        for p in &self.parts {
            b.extend_from_slice(&p.projection().mask().to_le_bytes());
            let segs = p.document(doc).map_or(&[][..], |e| e.segments.as_slice());
            put_v(&mut b, segs.len() as u64);
            for s in segs {
                put_v(&mut b, s.code as u64);
                put_v(&mut b, s.len as u64);
            }
        }
        let sum = fnv1a(&b);
        b.extend_from_slice(&sum.to_le_bytes());
        Some(b)
    }

    /// The document id of a record written by [`MotionIndex::document_bytes`].
    pub fn document_id(bytes: &[u8]) -> Result<DocId, IndexError> {
        let body = checked_document(bytes)?;
        Reader { b: body, pos: 4 }.v32("document id")
    }

    /// Adds a document from its record ([`MotionIndex::document_bytes`])
    /// under its recorded id and `name`, checking it completely (the
    /// layout must be this index's, the segments valid). Documents added in
    /// increasing id order rebuild the index that wrote them.
    pub fn insert_document(&mut self, name: &str, bytes: &[u8]) -> Result<DocId, IndexError> {
        let corrupt = |m: String| IndexError::Corrupt(m);
        let r = &mut Reader {
            b: checked_document(bytes)?,
            pos: 4,
        };
        let doc = r.v32("document id")?;
        if self.docs.contains_key(&doc) {
            return Err(IndexError::DuplicateDocument { doc });
        }
        let fps = f64::from_le_bytes(r.take(8, "fps")?.try_into().expect("8 bytes"));
        let n_frames = r.v32("frame count")?;
        let step = r.v32("decimation step")?;
        let n_frames_30 = r.v32("30 Hz frame count")?;
        if !(fps.is_finite() && fps > 0.0) || step == 0 {
            return Err(corrupt(format!("document {doc}: fps {fps}, step {step}")));
        }
        let n_parts = r.count("sub-index count", 9)?;
        if n_parts != self.parts.len() {
            return Err(corrupt(format!(
                "document {doc} has {n_parts} sub-indices, the index {}",
                self.parts.len()
            )));
        }
        let mut tables = Vec::with_capacity(n_parts);
        for p in &self.parts {
            let mask = r.u64("sub-index mask")?;
            if mask != p.projection().mask() {
                return Err(corrupt(format!(
                    "document {doc}: sub-index mask {mask:#x}, the index has {:#x}",
                    p.projection().mask()
                )));
            }
            let n = r.count("segment count", 2)?;
            let mut segs = Vec::with_capacity(n);
            let mut start = 0u32;
            for _ in 0..n {
                let code = r.v32("segment code")?;
                let len = r.v32("segment length")?;
                segs.push(Segment { code, start, len });
                start = start
                    .checked_add(len)
                    .ok_or_else(|| corrupt(format!("document {doc}: segments overflow")))?;
            }
            if start != n_frames_30 {
                return Err(corrupt(format!(
                    "document {doc}: segments cover {start} of {n_frames_30} frames"
                )));
            }
            tables.push(segs);
        }
        if r.remaining() != 0 {
            return Err(corrupt(format!("document {doc}: trailing bytes")));
        }
        let mut tables = tables.into_iter();
        self.add_document(
            doc,
            DocInfo {
                name: name.to_string(),
                fps,
                n_frames,
                step,
                n_frames_30,
            },
            |part, _| part.add_segments(doc, tables.next().unwrap_or_default()),
        )?;
        Ok(doc)
    }
}

/// The body of a document record, its magic and checksum checked.
fn checked_document(bytes: &[u8]) -> Result<&[u8], IndexError> {
    if bytes.len() < 12 || &bytes[..4] != DOC_MAGIC {
        return Err(IndexError::Corrupt(
            "not a relmo index document (bad magic bytes)".into(),
        ));
    }
    let (body, sum) = bytes.split_at(bytes.len() - 8);
    if fnv1a(body) != u64::from_le_bytes(sum.try_into().expect("8 bytes")) {
        return Err(IndexError::Corrupt("document checksum mismatch".into()));
    }
    Ok(body)
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn err(&self, what: &str) -> IndexError {
        IndexError::Corrupt(format!("truncated or invalid {what} at byte {}", self.pos))
    }

    fn remaining(&self) -> usize {
        self.b.len() - self.pos
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], IndexError> {
        if self.remaining() < n {
            return Err(self.err(what));
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn v(&mut self, what: &str) -> Result<u64, IndexError> {
        let mut x = 0u64;
        for shift in (0..64).step_by(7) {
            let byte = *self.b.get(self.pos).ok_or_else(|| self.err(what))?;
            self.pos += 1;
            x |= ((byte & 0x7f) as u64) << shift;
            if byte & 0x80 == 0 {
                return Ok(x);
            }
        }
        Err(self.err(what))
    }

    fn v32(&mut self, what: &str) -> Result<u32, IndexError> {
        let x = self.v(what)?;
        u32::try_from(x)
            .map_err(|_| IndexError::Corrupt(format!("{what} {x} does not fit 32 bits")))
    }

    /// A count of items that take at least `min_bytes` each.
    fn count(&mut self, what: &str, min_bytes: usize) -> Result<usize, IndexError> {
        let n = self.v(what)?;
        if n > (self.remaining() / min_bytes.max(1)) as u64 {
            return Err(IndexError::Corrupt(format!(
                "{what} {n} is more than the remaining {} bytes can hold",
                self.remaining()
            )));
        }
        Ok(n as usize)
    }

    fn u64(&mut self, what: &str) -> Result<u64, IndexError> {
        Ok(u64::from_le_bytes(
            self.take(8, what)?.try_into().expect("8 bytes"),
        ))
    }
}

fn decode_body(r: &mut Reader<'_>) -> Result<MotionIndex, IndexError> {
    let corrupt = |m: String| IndexError::Corrupt(m);
    let next_doc = r.v32("next document id")?;
    let n_docs = r.count("document count", 12)?;
    let mut docs = BTreeMap::new();
    for _ in 0..n_docs {
        let id = r.v32("document id")?;
        let len = r.count("name length", 1)?;
        let name = std::str::from_utf8(r.take(len, "document name")?)
            .map_err(|_| corrupt(format!("document {id}: name is not utf-8")))?
            .to_string();
        let fps = f64::from_bits(r.u64("frame rate")?);
        let n_frames = r.v32("frame count")?;
        let step = r.v32("decimation step")?;
        let n_frames_30 = r.v32("30 hz frame count")?;
        if !(fps.is_finite() && fps > 0.0) || step == 0 || id >= next_doc {
            return Err(corrupt(format!(
                "document {id}: invalid rate {fps}, step {step} or id (next id {next_doc})"
            )));
        }
        let info = DocInfo {
            name,
            fps,
            n_frames,
            step,
            n_frames_30,
        };
        if docs.insert(id, info).is_some() {
            return Err(corrupt(format!("document {id} appears twice")));
        }
    }
    let n_parts = r.count("sub-index count", 10)?;
    let mut masks = Vec::with_capacity(n_parts);
    let mut decoded = Vec::with_capacity(n_parts);
    for part in 0..n_parts {
        let mask = r.u64("sub-index mask")?;
        let id_space = r.v32("id space")?;
        let n = r.count("document count", 3)?;
        let mut pdocs = BTreeMap::new();
        for _ in 0..n {
            let id = r.v32("document id")?;
            let base = r.v32("segment base")?;
            let n_segs = r.count("segment count", 2)?;
            let mut segments = Vec::with_capacity(n_segs);
            let mut start = 0u32;
            for _ in 0..n_segs {
                let code = r.v32("segment code")?;
                let len = r.v32("segment length")?;
                segments.push(Segment { code, start, len });
                start = start.checked_add(len).ok_or_else(|| {
                    corrupt(format!("sub-index {part}, document {id}: frames overflow"))
                })?;
            }
            let info = docs.get(&id).ok_or_else(|| {
                corrupt(format!(
                    "sub-index {part}: document {id} is not in the document table"
                ))
            })?;
            if start != info.n_frames_30 {
                return Err(corrupt(format!(
                    "sub-index {part}, document {id}: segments cover {start} frames, the table says {}",
                    info.n_frames_30
                )));
            }
            if pdocs.insert(id, DocSegments { base, segments }).is_some() {
                return Err(corrupt(format!(
                    "sub-index {part}: document {id} appears twice"
                )));
            }
        }
        if pdocs.len() != docs.len() {
            return Err(corrupt(format!(
                "sub-index {part} has {} documents, the table {}",
                pdocs.len(),
                docs.len()
            )));
        }
        let n_lists = r.count("list count", 2)?;
        let mut lists = BTreeMap::new();
        for _ in 0..n_lists {
            let code = r.v32("list code")?;
            let nb = r.count("list size", 1)?;
            let bytes = r.take(nb, "list")?;
            let list = RoaringBitmap::deserialize_from(bytes)
                .map_err(|e| corrupt(format!("sub-index {part}, list {code}: {e}")))?;
            if lists.insert(code, list).is_some() {
                return Err(corrupt(format!(
                    "sub-index {part}: list {code} appears twice"
                )));
            }
        }
        masks.push(mask);
        decoded.push((pdocs, lists, id_space));
    }
    if r.remaining() != 0 {
        return Err(corrupt(format!(
            "{} unexpected bytes after the last sub-index",
            r.remaining()
        )));
    }
    let mut index = MotionIndex::with_layout(&masks).map_err(|e| corrupt(e.to_string()))?;
    for (i, (pdocs, lists, id_space)) in decoded.into_iter().enumerate() {
        let projection = *index.parts[i].projection();
        index.parts[i] = InvertedIndex::from_parts(projection, pdocs, lists, id_space)
            .map_err(|m| corrupt(format!("sub-index {i}: {m}")))?;
    }
    index.docs = docs;
    index.next_doc = next_doc;
    Ok(index)
}
