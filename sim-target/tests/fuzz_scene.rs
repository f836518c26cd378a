//! Bounded property-test version of the cargo-fuzz target `sim-target/fuzz` `scene_parse`, run
//! in CI: arbitrary text, and the built-in scenes mutated line by line (values replaced by
//! hostile ones, lines dropped, doubled or moved, keys added, `base`/`without` overlays), into
//! the scene loader. Each either is refused with a typed error naming the file, or loads,
//! builds and runs 20 ms; none panics. `PROPTEST_CASES` overrides the case count (default 1500
//! per property).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

#[path = "../fuzz/harness.rs"]
mod harness;

use harness::Outcome;
use meshworm_sim::scene::Scene;
use proptest::prelude::*;

fn config() -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(1500);
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn builtin_texts() -> Vec<String> {
    Scene::builtin_names()
        .iter()
        .map(|name| {
            let path = format!("{}/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
            std::fs::read_to_string(path).unwrap()
        })
        .collect()
}

/// Values a hostile file might hold.
fn hostile_value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("0".to_owned()),
        Just("-1".to_owned()),
        Just("0.0".to_owned()),
        Just("-0.0".to_owned()),
        Just("1e308".to_owned()),
        Just("-1e308".to_owned()),
        Just("1e-308".to_owned()),
        Just("nan".to_owned()),
        Just("inf".to_owned()),
        Just("-inf".to_owned()),
        Just("9223372036854775807".to_owned()),
        Just("18446744073709551615".to_owned()),
        Just("\"paper\"".to_owned()),
        Just("\"\"".to_owned()),
        Just("true".to_owned()),
        Just("[]".to_owned()),
        Just("[1, 2, 3]".to_owned()),
        Just("{ a = 1 }".to_owned()),
        Just("1979-05-27T07:32:00Z".to_owned()),
        (-1e6f64..1e6).prop_map(|v| format!("{v}")),
        (0u64..100_000).prop_map(|v| v.to_string()),
        "[a-z_]{0,8}".prop_map(|s| format!("\"{s}\"")),
    ]
}

#[derive(Debug, Clone)]
enum Mutation {
    Value(usize, String),
    Drop(usize),
    Double(usize),
    Move(usize, usize),
    Insert(usize, String),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), hostile_value()).prop_map(|(i, v)| Mutation::Value(i, v)),
        1 => any::<usize>().prop_map(Mutation::Drop),
        1 => any::<usize>().prop_map(Mutation::Double),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::Move(a, b)),
        1 => (any::<usize>(), "[a-z_]{1,12}", hostile_value())
            .prop_map(|(i, k, v)| Mutation::Insert(i, format!("{k} = {v}"))),
        1 => (any::<usize>(), "[a-z_]{1,10}").prop_map(|(i, s)| Mutation::Insert(i, format!("[{s}]"))),
        1 => (any::<usize>(), prop::sample::select(Scene::builtin_names().to_vec()))
            .prop_map(|(i, s)| Mutation::Insert(i, format!("base = \"{s}\""))),
        1 => (any::<usize>(), "[a-z_]{1,10}")
            .prop_map(|(i, s)| Mutation::Insert(i, format!("without = [\"{s}\"]"))),
    ]
}

fn mutate(text: &str, mutations: &[Mutation]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    for m in mutations {
        if lines.is_empty() {
            lines.push(String::new());
        }
        let n = lines.len();
        match m {
            Mutation::Value(i, v) => {
                let line = &mut lines[i % n];
                if let Some(eq) = line.find('=') {
                    *line = format!("{}= {v}", &line[..eq]);
                }
            }
            Mutation::Drop(i) => {
                lines.remove(i % n);
            }
            Mutation::Double(i) => {
                let line = lines[i % n].clone();
                lines.insert(i % n, line);
            }
            Mutation::Move(a, b) => {
                let line = lines.remove(a % n);
                lines.insert(b % n, line);
            }
            Mutation::Insert(i, line) => lines.insert(i % (n + 1), line.clone()),
        }
    }
    lines.join("\n")
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn arbitrary_text_is_refused_or_loaded_never_a_panic(text in any::<String>()) {
        if let Err(violation) = harness::run(&text) {
            prop_assert!(false, "{violation}");
        }
    }

    #[test]
    fn mutated_builtin_scenes_are_refused_or_loaded_never_a_panic(
        which in any::<prop::sample::Index>(),
        mutations in prop::collection::vec(mutation(), 1..4),
    ) {
        let texts = builtin_texts();
        let text = mutate(&texts[which.index(texts.len())], &mutations);
        match harness::run(&text) {
            Ok(_) => {}
            Err(violation) => prop_assert!(false, "{violation}\n--- scene ---\n{text}"),
        }
    }
}

/// The mutations reach every stage (so the property is not vacuous): refusals, and scenes that
/// build and run.
#[test]
fn every_builtin_scene_loads_builds_and_runs() {
    for text in builtin_texts() {
        assert_eq!(harness::run(&text), Ok(Outcome::Ran), "{text}");
    }
    assert_eq!(harness::run("[board\nchannels = 8"), Ok(Outcome::Invalid));
    assert_eq!(
        harness::run("base = \"paper\"\n[wire]\ndiameter_m = -1.0"),
        Ok(Outcome::Invalid)
    );
}
