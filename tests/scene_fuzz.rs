//! Property test over the scene loader and validator: 100,000 scenes mutated
//! from the shipped and the bad ones (truncations, byte flips, extreme and
//! non-finite numbers, dropped and repeated pieces) never panic, and every
//! rejection names the file, the place and the reason. Validation only, no
//! stepping. A longer run for developers: `FUZZ_SCENES=10000000 cargo test
//! --release --test scene_fuzz`.

use bevy_fluid::scene::{FluidScene, SceneError};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;

/// Deterministic xorshift64*.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const EXTREMES: [&str; 16] = [
    "NaN",
    "inf",
    "-inf",
    "-1.0",
    "0",
    "0.0",
    "1e-30",
    "1e30",
    "3.4e38",
    "-3.4e38",
    "4294967295",
    "-0.0",
    "1e-7",
    "65536",
    "1e999",
    "\"x\"",
];

fn seeds() -> Vec<String> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut out = Vec::new();
    for dir in ["assets/scenes", "tests/bad_scenes"] {
        let mut files: Vec<_> = std::fs::read_dir(root.join(dir))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "ron"))
            .collect();
        files.sort();
        out.extend(files.iter().map(|f| std::fs::read_to_string(f).unwrap()));
    }
    out
}

/// Byte ranges of the numbers in `text`.
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit() || (b[i] == b'-' && b.get(i + 1).is_some_and(u8::is_ascii_digit)) {
            let s = i;
            i += 1;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'.' || b[i] == b'-') {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

fn mutate(rng: &mut Rng, seed: &str) -> Vec<u8> {
    let mut text = seed.to_string();
    for _ in 0..1 + rng.below(3) {
        let nums = numbers(&text);
        match rng.below(6) {
            // An extreme value in place of a number.
            0 | 1 if !nums.is_empty() => {
                let (a, b) = nums[rng.below(nums.len())];
                text.replace_range(a..b, EXTREMES[rng.below(EXTREMES.len())]);
            }
            // A random number of random size.
            2 if !nums.is_empty() => {
                let (a, b) = nums[rng.below(nums.len())];
                let e = rng.below(80) as i32 - 40;
                let v = format!("{:e}", (rng.next() % 1000) as f64 * 10f64.powi(e));
                text.replace_range(a..b, &v);
            }
            // Drop a piece.
            3 => {
                let a = rng.below(text.len());
                let b = (a + rng.below(40)).min(text.len());
                if text.is_char_boundary(a) && text.is_char_boundary(b) {
                    text.replace_range(a..b, "");
                }
            }
            // Repeat a piece.
            4 => {
                let a = rng.below(text.len());
                let b = (a + rng.below(60)).min(text.len());
                if text.is_char_boundary(a) && text.is_char_boundary(b) {
                    let piece = text[a..b].to_string();
                    text.insert_str(b, &piece);
                }
            }
            _ => {}
        }
    }
    let mut bytes = text.into_bytes();
    match rng.below(8) {
        // Truncate.
        0 => bytes.truncate(rng.below(bytes.len() + 1)),
        // Flip a byte (may break UTF-8).
        1 if !bytes.is_empty() => {
            let i = rng.below(bytes.len());
            bytes[i] ^= 1 << rng.below(8);
        }
        _ => {}
    }
    bytes
}

#[test]
fn mutated_scenes_never_panic_and_every_rejection_names_its_place() {
    let n: usize = std::env::var("FUZZ_SCENES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let seeds = seeds();
    assert!(seeds.len() >= 30, "seed scenes missing");
    let dir = std::env::temp_dir().join("bevy_fluid_fuzz");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("case.ron");
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut accepted, mut parse, mut invalid) = (0, 0, 0);
    for case in 0..n {
        let seed = &seeds[case % seeds.len()];
        let bytes = mutate(&mut rng, seed);
        // One case in a hundred through the file reader (UTF-8 check), the
        // rest straight from text.
        let result = if case % 100 == 0 {
            std::fs::write(&file, &bytes).unwrap();
            catch_unwind(AssertUnwindSafe(|| FluidScene::load(&file)))
        } else {
            let text = String::from_utf8_lossy(&bytes).into_owned();
            catch_unwind(AssertUnwindSafe(|| FluidScene::from_ron(&text, "case.ron")))
        };
        let Ok(result) = result else {
            panic!(
                "case {case} panicked on:\n{}",
                String::from_utf8_lossy(&bytes)
            );
        };
        match result {
            Ok(_) => accepted += 1,
            Err(SceneError::Parse {
                file,
                line,
                column,
                message,
            }) => {
                parse += 1;
                assert!(file.ends_with("case.ron"), "case {case}: file {file}");
                assert!(line >= 1 && column >= 1, "case {case}: {line}:{column}");
                assert!(!message.is_empty(), "case {case}");
            }
            Err(SceneError::Invalid { file, error }) => {
                invalid += 1;
                assert!(file.ends_with("case.ron"), "case {case}: file {file}");
                assert!(!error.field.is_empty(), "case {case}: {error}");
                assert!(!error.expected.is_empty(), "case {case}: {error}");
            }
            Err(e @ SceneError::Io { .. }) => panic!("case {case}: {e}"),
        }
    }
    println!("{n} scenes: {accepted} accepted, {parse} syntax errors, {invalid} invalid values");
    // The mutations exercise all three outcomes.
    assert!(accepted > n / 50 && parse > n / 50 && invalid > n / 50);
}
