//! Fuzzing of the surfaces users feed files to (docs/reliability.md): campaign files, batch
//! specifications and override keys, mutated from the corpus in `tests/fuzz/` and the built-in
//! campaigns. Every input must give a value or an error with a message — never a panic. Seeded
//! and bounded (a few thousand cases, well under a second each), so it runs in the suite.

use std::panic::{catch_unwind, AssertUnwindSafe};

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Tokens that break parsers: numbers at their limits, structure, quotes, long runs.
const TOKENS: [&str; 16] = [
    "1e309",
    "-1e309",
    "nan",
    "inf",
    "-0",
    "0",
    "99999999999999999999",
    "\"",
    "=",
    "[[test]]",
    "[",
    "]",
    "{",
    "}",
    ",",
    "\u{1F697}",
];

fn mutate(rng: &mut Rng, text: &str) -> String {
    let mut s: Vec<char> = text.chars().collect();
    for _ in 0..1 + rng.below(4) {
        let at = if s.is_empty() { 0 } else { rng.below(s.len()) };
        match rng.below(5) {
            0 if !s.is_empty() => {
                s.remove(at);
            }
            1 => {
                let t = TOKENS[rng.below(TOKENS.len())];
                for (k, c) in t.chars().enumerate() {
                    s.insert(at + k, c);
                }
            }
            2 if !s.is_empty() => {
                // Duplicate a stretch (repeated keys and sections).
                let end = (at + 1 + rng.below(40)).min(s.len());
                let part: Vec<char> = s[at..end].to_vec();
                for (k, c) in part.into_iter().enumerate() {
                    s.insert(end + k, c);
                }
            }
            3 if !s.is_empty() => s[at] = (b' ' + rng.below(95) as u8) as char,
            _ => s.truncate(at),
        }
    }
    s.into_iter().collect()
}

fn corpus(name: &str) -> String {
    std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz").join(name))
        .unwrap()
}

#[test]
fn campaign_files_never_panic() {
    let mut seeds = vec![corpus("campaign-small.toml")];
    seeds.extend(evsc_campaign::spec::BUILTIN.iter().map(|(_, t)| t.to_string()));
    let mut rng = Rng(0x00C0_FFEE);
    for k in 0..3000 {
        let text = mutate(&mut rng, &seeds[k % seeds.len()]);
        let r = catch_unwind(AssertUnwindSafe(|| evsc_campaign::spec::Campaign::parse(&text, "fuzz.toml")));
        match r {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => assert!(!e.to_string().is_empty()),
            Err(_) => panic!("Campaign::parse panicked on:\n{text}"),
        }
    }
}

#[test]
fn batch_specifications_never_panic() {
    let seed = corpus("specs.jsonl");
    let mut rng = Rng(0x0BA7_C400);
    for _ in 0..3000 {
        let text = mutate(&mut rng, &seed);
        let r = catch_unwind(AssertUnwindSafe(|| evsc_campaign::batch::parse_specs(&text, "fuzz.jsonl")));
        match r {
            Ok(Ok(specs)) => {
                // What parses has a key (the run's name) without panicking either.
                for s in specs {
                    assert!(!s.key().is_empty());
                }
            }
            Ok(Err(e)) => assert!(!format!("{e:#}").is_empty()),
            Err(_) => panic!("parse_specs panicked on:\n{text}"),
        }
    }
}

#[test]
fn override_keys_and_values_never_panic() {
    let keys: Vec<String> = corpus("overrides.txt").lines().map(str::to_string).collect();
    let values = [
        toml::Value::Float(f64::NAN),
        toml::Value::Float(1e308),
        toml::Value::Integer(i64::MIN),
        toml::Value::Boolean(true),
        toml::Value::String("x".repeat(10_000)),
        toml::Value::Array(vec![]),
        toml::Value::Float(-0.0),
    ];
    let base = evsc_sim::params::SimParams::default();
    let mut rng = Rng(0x0F0F_1234);
    for _ in 0..2000 {
        let pick = rng.below(keys.len());
        let key = mutate(&mut rng, &keys[pick]);
        let value = values[rng.below(values.len())].clone();
        let edits = [(key.clone(), value)];
        let r = catch_unwind(AssertUnwindSafe(|| evsc_config::with_edits(&base, &edits, "overrides")));
        match r {
            Ok(Ok(p)) => assert!(p.validate().is_ok(), "{key}: an accepted edit is a valid set"),
            Ok(Err(e)) => assert!(!e.to_string().is_empty()),
            Err(_) => panic!("with_edits panicked on {key:?}"),
        }
    }
}
