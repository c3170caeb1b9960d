//! Bounded, deterministic fuzz campaigns over the parsers that take outside input.
//!
//! Stable Rust has no libFuzzer, so this is a hand-rolled, mutation-based fuzzer: a seeded
//! [`Mutator`] (bit flips, byte insert and delete, interesting values, dictionary tokens,
//! number rewrites, splices, truncation) over a corpus of real inputs, with a cheap outcome
//! feedback instead of coverage: each target returns a 64-bit signature of what it made of an
//! input (which error, how many frames, ...), and an input with a signature not seen before
//! joins the corpus. Same seed, same inputs, same run: a failure in CI reproduces locally.
//!
//! # Layout
//! - [`Mutator`]: the byte mutations, driven by a `ChaCha8Rng` from a fixed seed.
//! - [`Campaign`]: replays the regression inputs of a target, then runs the mutation loop;
//!   a panicking input is written to `target/fuzz-crashes/<target>/` before the test fails.
//! - [`ByteReader`]: turns fuzz bytes into structured values (for targets that take a
//!   sequence of requests or samples rather than a file).
//! - [`iterations`] / [`seed`]: the per-target budget and the seed, overridable with
//!   `BALLOON_FUZZ_ITERATIONS` and `BALLOON_FUZZ_SEED` for long campaigns (`docs/fuzzing.md`).
//!
//! The targets are the integration tests of this crate (`tests/*.rs`); nothing depends on
//! this crate.
//!
//! Known limitations: no coverage feedback (the outcome signature is a weak stand-in), no
//! input minimisation (a crash input is saved as found).

use std::collections::HashSet;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::path::{Path, PathBuf};

use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The seed of every campaign unless `BALLOON_FUZZ_SEED` says otherwise.
pub const DEFAULT_SEED: u64 = 0xBA11_0011;

/// Inputs a target runs: `BALLOON_FUZZ_ITERATIONS` if set (a long campaign), else `default`
/// (the CI budget of that target).
pub fn iterations(default: u64) -> u64 {
    std::env::var("BALLOON_FUZZ_ITERATIONS")
        .ok()
        .and_then(|v| v.trim().replace('_', "").parse().ok())
        .unwrap_or(default)
}

/// The campaign seed: `BALLOON_FUZZ_SEED` if set, else [`DEFAULT_SEED`].
pub fn seed() -> u64 {
    std::env::var("BALLOON_FUZZ_SEED")
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(DEFAULT_SEED)
}

/// The crate's folder (for seeds and regression fixtures).
pub fn crate_dir() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The workspace root (for the shipped missions, configs and fixtures used as seeds).
pub fn workspace_dir() -> PathBuf {
    crate_dir().join("../..")
}

/// Every file in `dir` (relative to the workspace root) whose name ends with one of
/// `suffixes`, sorted by name so that the corpus order (and so the run) is fixed.
pub fn seed_files(dir: &str, suffixes: &[&str]) -> Vec<Vec<u8>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(workspace_dir().join(dir))
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    paths.retain(|p| {
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        suffixes.iter().any(|s| name.ends_with(s))
    });
    paths.sort();
    paths
        .iter()
        .map(|p| std::fs::read(p).unwrap_or_else(|e| panic!("seed {}: {e}", p.display())))
        .collect()
}

/// The regression inputs of `target` (`regressions/<target>/*`), sorted by name.
pub fn regressions(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = crate_dir().join("regressions").join(target);
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    paths.retain(|p| p.is_file());
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (p, bytes)
        })
        .collect()
}

/// Little-endian values worth trying at any offset: boundaries of the integer types.
const INTERESTING_8: [u8; 9] = [0, 1, 0x7F, 0x80, 0xFF, 0xFE, 0xFD, 16, 32];
const INTERESTING_16: [u16; 8] = [0, 1, 0x7FFF, 0x8000, 0xFFFF, 0x00FF, 0x0100, 1000];
const INTERESTING_32: [u32; 10] = [
    0,
    1,
    0x7FFF_FFFF,
    0x8000_0000,
    0xFFFF_FFFF,
    0x7FC0_0000, // f32 NaN
    0x7F80_0000, // f32 +inf
    0xFF80_0000, // f32 -inf
    0x0000_0001, // f32 smallest subnormal
    0x7F7F_FFFF, // f32 max
];
/// Numbers as text, for the text formats.
const INTERESTING_NUMBERS: [&str; 22] = [
    "0",
    "-0",
    "1",
    "-1",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "1e309",
    "-1e309",
    "1e-320",
    "65535",
    "65536",
    "4294967295",
    "4294967296",
    "18446744073709551616",
    "2147483647",
    "-2147483648",
    "255",
    "256",
    "0.5",
    "99999999999999999999999999999",
];

/// A seeded source of byte mutations.
#[derive(Debug, Clone)]
pub struct Mutator {
    rng: ChaCha8Rng,
}

impl Mutator {
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// A number in `0..n` (0 if `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            self.rng.random_range(0..n)
        }
    }

    /// A random `u64`.
    pub fn u64(&mut self) -> u64 {
        self.rng.next_u64()
    }

    /// `input` changed by 1 to 8 stacked mutations, at most `max_len` bytes long. `corpus`
    /// supplies splice partners, `dict` tokens of the format (keywords, delimiters).
    pub fn mutate(
        &mut self,
        input: &[u8],
        corpus: &[Vec<u8>],
        dict: &[Vec<u8>],
        max_len: usize,
    ) -> Vec<u8> {
        let mut out = input.to_vec();
        let n = 1 + self.below(8);
        for _ in 0..n {
            self.mutate_once(&mut out, corpus, dict);
        }
        out.truncate(max_len);
        out
    }

    fn mutate_once(&mut self, buf: &mut Vec<u8>, corpus: &[Vec<u8>], dict: &[Vec<u8>]) {
        let len = buf.len();
        match self.below(14) {
            // Flip one bit.
            0 if len > 0 => {
                let i = self.below(len);
                buf[i] ^= 1 << self.below(8);
            }
            // Replace one byte.
            1 if len > 0 => {
                let i = self.below(len);
                buf[i] = self.rng.random();
            }
            // An interesting byte.
            2 if len > 0 => {
                let i = self.below(len);
                buf[i] = INTERESTING_8[self.below(INTERESTING_8.len())];
            }
            // An interesting u16 / u32, little or big endian.
            3 if len >= 2 => {
                let i = self.below(len - 1);
                let v = INTERESTING_16[self.below(INTERESTING_16.len())];
                let b = if self.rng.random() {
                    v.to_le_bytes()
                } else {
                    v.to_be_bytes()
                };
                buf[i..i + 2].copy_from_slice(&b);
            }
            4 if len >= 4 => {
                let i = self.below(len - 3);
                let v = INTERESTING_32[self.below(INTERESTING_32.len())];
                let b = if self.rng.random() {
                    v.to_le_bytes()
                } else {
                    v.to_be_bytes()
                };
                buf[i..i + 4].copy_from_slice(&b);
            }
            // Insert random bytes.
            5 => {
                let i = self.below(len + 1);
                let k = 1 + self.below(16);
                let bytes: Vec<u8> = (0..k).map(|_| self.rng.random()).collect();
                buf.splice(i..i, bytes);
            }
            // Delete a range.
            6 if len > 0 => {
                let i = self.below(len);
                let k = 1 + self.below((len - i).min(32));
                buf.drain(i..i + k);
            }
            // Duplicate a range in place.
            7 if len > 0 => {
                let i = self.below(len);
                let k = 1 + self.below((len - i).min(64));
                let chunk = buf[i..i + k].to_vec();
                let at = self.below(len + 1);
                buf.splice(at..at, chunk);
            }
            // Splice: a range of another corpus entry inserted or overwriting.
            8 if !corpus.is_empty() => {
                let other = &corpus[self.below(corpus.len())];
                if other.is_empty() {
                    return;
                }
                let i = self.below(other.len());
                let k = 1 + self.below((other.len() - i).min(256));
                let chunk = other[i..i + k].to_vec();
                let at = self.below(len + 1);
                if self.rng.random() {
                    buf.splice(at..at, chunk);
                } else {
                    let end = (at + k).min(len);
                    buf.splice(at..end, chunk);
                }
            }
            // Truncate.
            9 if len > 0 => {
                let at = self.below(len);
                buf.truncate(at);
            }
            // A dictionary token inserted or overwriting.
            10 if !dict.is_empty() => {
                let token = dict[self.below(dict.len())].clone();
                let at = self.below(len + 1);
                if self.rng.random() {
                    buf.splice(at..at, token);
                } else {
                    let end = (at + token.len()).min(len);
                    buf.splice(at..end, token);
                }
            }
            // A number in text replaced with an interesting one.
            11 if len > 0 => {
                let start = self.below(len);
                let Some(off) = buf[start..]
                    .iter()
                    .position(|b| b.is_ascii_digit() || *b == b'-')
                else {
                    return;
                };
                let from = start + off;
                let to = from
                    + 1
                    + buf[from + 1..]
                        .iter()
                        .position(|b| !(b.is_ascii_digit() || matches!(b, b'.' | b'e' | b'E')))
                        .unwrap_or(len - from - 1);
                let num = INTERESTING_NUMBERS[self.below(INTERESTING_NUMBERS.len())];
                buf.splice(from..to, num.bytes());
            }
            // Add or subtract a small amount from a byte (a length, an id, a digit).
            12 if len > 0 => {
                let i = self.below(len);
                let d = 1 + self.below(16) as u8;
                buf[i] = if self.rng.random() {
                    buf[i].wrapping_add(d)
                } else {
                    buf[i].wrapping_sub(d)
                };
            }
            // Swap two ranges' order (lines, frames).
            13 if len > 2 => {
                let a = self.below(len / 2);
                let b = len / 2 + self.below(len - len / 2);
                buf[a..b].rotate_left(self.below(b - a).max(1).min(b - a));
            }
            _ => {}
        }
    }
}

/// What a campaign did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Report {
    /// Inputs run, regressions and seeds included.
    pub inputs: u64,
    /// Distinct outcome signatures seen.
    pub outcomes: usize,
    /// Corpus size at the end.
    pub corpus: usize,
}

/// One target's campaign: seeds, dictionary, budget.
#[derive(Debug, Clone)]
pub struct Campaign {
    name: String,
    seed: u64,
    iterations: u64,
    max_len: usize,
    max_corpus: usize,
    corpus: Vec<Vec<u8>>,
    dict: Vec<Vec<u8>>,
}

impl Campaign {
    /// A campaign named `name` (the folder of its regressions and crashes) running
    /// [`iterations`]`(default_iterations)` mutated inputs with the [`seed`].
    pub fn new(name: &str, default_iterations: u64) -> Self {
        Self {
            name: name.to_string(),
            // Each target gets its own stream of the same campaign seed.
            seed: seed() ^ fnv(name.as_bytes()),
            iterations: iterations(default_iterations),
            max_len: 4096,
            max_corpus: 512,
            corpus: Vec::new(),
            dict: Vec::new(),
        }
    }

    /// Adds seed inputs.
    pub fn seeds(mut self, seeds: impl IntoIterator<Item = Vec<u8>>) -> Self {
        self.corpus.extend(seeds);
        self
    }

    /// Adds format tokens for the mutator.
    pub fn dict(mut self, tokens: &[&str]) -> Self {
        self.dict
            .extend(tokens.iter().map(|t| t.as_bytes().to_vec()));
        self
    }

    /// The longest input generated, bytes.
    pub fn max_len(mut self, max_len: usize) -> Self {
        self.max_len = max_len;
        self
    }

    /// Runs the regressions, the seeds and then the mutated inputs through `target`, which
    /// must panic on a broken invariant and returns a signature of the outcome. Prints the
    /// number of inputs run. A panicking input is saved and the panic goes on.
    pub fn run(mut self, mut target: impl FnMut(&[u8]) -> u64) -> Report {
        assert!(!self.corpus.is_empty(), "{}: no seed inputs", self.name);
        let mut run_one = |name: &str, input: &[u8], what: &str| -> u64 {
            match catch_unwind(AssertUnwindSafe(|| target(input))) {
                Ok(sig) => sig,
                Err(panic) => {
                    let path = save_crash(name, input);
                    eprintln!(
                        "fuzz target {name}: {what} panicked; input saved to {} \
                         (copy it to crates/fuzz/regressions/{name}/ once fixed)",
                        path.display()
                    );
                    resume_unwind(panic)
                }
            }
        };
        let mut inputs = 0u64;
        let mut outcomes = HashSet::new();
        for (path, bytes) in regressions(&self.name) {
            outcomes.insert(run_one(&self.name, &bytes, &format!("{}", path.display())));
            inputs += 1;
            self.corpus.push(bytes);
        }
        for i in 0..self.corpus.len() {
            let input = self.corpus[i].clone();
            outcomes.insert(run_one(&self.name, &input, "a seed"));
            inputs += 1;
        }
        let mut m = Mutator::new(self.seed);
        for n in 0..self.iterations {
            let parent = &self.corpus[m.below(self.corpus.len())];
            let input = m.mutate(parent, &self.corpus, &self.dict, self.max_len);
            let sig = run_one(&self.name, &input, &format!("mutated input {n}"));
            inputs += 1;
            if outcomes.insert(sig) && self.corpus.len() < self.max_corpus {
                self.corpus.push(input);
            }
        }
        let report = Report {
            inputs,
            outcomes: outcomes.len(),
            corpus: self.corpus.len(),
        };
        println!(
            "fuzz target {}: {} inputs run ({} distinct outcomes, corpus {}, seed {:#x})",
            self.name, report.inputs, report.outcomes, report.corpus, self.seed
        );
        report
    }
}

fn save_crash(name: &str, input: &[u8]) -> PathBuf {
    let dir = workspace_dir()
        .join("target")
        .join("fuzz-crashes")
        .join(name);
    let path = dir.join(format!("crash-{:016x}.bin", fnv(input)));
    if std::fs::create_dir_all(&dir).is_ok() {
        let _ = std::fs::write(&path, input);
    }
    path
}

/// FNV-1a: a stable hash for outcome signatures and file names (std's hasher is seeded
/// per process).
pub fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h = (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Folds `v` into signature `h`.
pub fn mix(h: u64, v: u64) -> u64 {
    (h ^ v.wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .rotate_left(27)
        .wrapping_mul(0x0100_0000_01b3)
}

/// Reads structured values from fuzz bytes; past the end every read is 0 (so every byte
/// string is a valid input).
#[derive(Debug, Clone)]
pub struct ByteReader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> ByteReader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0 }
    }

    /// Whether every byte has been read.
    pub fn is_empty(&self) -> bool {
        self.at >= self.bytes.len()
    }

    pub fn u8(&mut self) -> u8 {
        let b = self.bytes.get(self.at).copied().unwrap_or(0);
        self.at += 1;
        b
    }

    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }

    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }

    pub fn i32(&mut self) -> i32 {
        self.u32() as i32
    }

    pub fn f32(&mut self) -> f32 {
        f32::from_bits(self.u32())
    }

    pub fn f64(&mut self) -> f64 {
        f64::from_bits(u64::from(self.u32()) | (u64::from(self.u32()) << 32))
    }
}

/// Writes the values a [`ByteReader`] reads back, to build seed inputs of structured targets.
#[derive(Debug, Clone, Default)]
pub struct ByteWriter {
    pub bytes: Vec<u8>,
}

impl ByteWriter {
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.bytes.push(v);
        self
    }
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.u32(v as u32)
    }
    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.u32(v.to_bits())
    }
    pub fn f64(&mut self, v: f64) -> &mut Self {
        let b = v.to_bits();
        self.u32(b as u32).u32((b >> 32) as u32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mutator_is_deterministic() {
        let seed = b"QGC WPL 110\n0\t0\t0\t16\n".to_vec();
        let run = || {
            let mut m = Mutator::new(7);
            (0..1000)
                .map(|_| m.mutate(&seed, std::slice::from_ref(&seed), &[b"\t".to_vec()], 64))
                .collect::<Vec<_>>()
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn a_byte_reader_reads_what_a_writer_wrote_and_zeros_past_the_end() {
        let mut w = ByteWriter::default();
        w.u8(3).u16(513).f32(1.5).f64(-2.25).i32(-7);
        let mut r = ByteReader::new(&w.bytes);
        assert_eq!(
            (r.u8(), r.u16(), r.f32(), r.f64(), r.i32()),
            (3, 513, 1.5, -2.25, -7)
        );
        assert!(r.is_empty());
        assert_eq!(r.u32(), 0);
    }
}
