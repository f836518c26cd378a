//! Scenes: every built-in loads, models are only built where needed, bad files are reported
//! with file, line and field.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::physics::World;
use meshworm_sim::scene::{Scene, SceneError};

#[test]
fn every_builtin_loads_and_builds() {
    assert_eq!(Scene::builtin_names()[0], "paper");
    for name in Scene::builtin_names() {
        let scene = Scene::builtin(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(scene.name, *name);
        assert!(!scene.description.is_empty());
        let world = World::new(&scene, 1).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(world.channels(), scene.board.channels);
    }
}

#[test]
fn active_models_follow_the_sections() {
    let paper = Scene::builtin("paper").unwrap();
    assert_eq!(
        paper.active_models(),
        vec![
            "supply",
            "thermal",
            "phase",
            "mesh-thermal",
            "mechanics",
            "tendons",
            "ground",
            "hall"
        ]
    );
    let bench = Scene::builtin("segment-bench").unwrap();
    assert_eq!(bench.segments(), 1);
    let m = bench.active_models();
    assert!(m.contains(&"mechanics") && !m.contains(&"ground") && !m.contains(&"tendons"));
    let pins = Scene::builtin("pins-only").unwrap();
    assert_eq!(pins.active_models(), vec!["hall-constant"]);
    let thermal = Scene::builtin("thermal-only").unwrap();
    assert_eq!(thermal.active_models(), vec!["supply", "thermal"]);
    assert_eq!(Scene::builtin("worm-100").unwrap().segments(), 100);
}

#[test]
fn pins_only_has_no_physics_and_a_constant_adc() {
    let scene = Scene::builtin("pins-only").unwrap();
    let mut world = World::new(&scene, 3).unwrap();
    world.advance(1.0, &[1.0; 8]).unwrap();
    assert_eq!(world.time(), 1.0);
    for ch in 0..8 {
        assert_eq!(world.hall_counts(ch), 512);
    }
    assert_eq!(world.hall_counts(8), 0);
    let truth = world.truth();
    assert_eq!(truth.energy_j, 0.0);
    assert!(world.mechanics().is_none() && world.wire().is_none());
}

#[test]
fn unknown_builtin_is_an_error() {
    match Scene::builtin("nope") {
        Err(SceneError::UnknownBuiltin { name, known }) => {
            assert_eq!(name, "nope");
            assert!(known.contains("paper"));
        }
        other => panic!("{other:?}"),
    }
}

fn invalid(text: &str) -> (String, usize, String, String) {
    match Scene::from_toml(text, "bad.toml") {
        Err(SceneError::Invalid {
            file,
            line,
            field,
            message,
        }) => (file, line, field, message),
        other => panic!("expected Invalid, got {other:?}"),
    }
}

const GOOD_HEAD: &str =
    "name = \"t\"\ndescription = \"d\"\n[board]\nchannels = 1\nadc_channels = 1\n";

#[test]
fn unknown_field_names_file_line_and_field() {
    let text = format!("{GOOD_HEAD}[supply]\ncurrent_a = 0.4\ncurent = 3\n[wire]\n");
    let (file, line, field, message) = invalid(&text);
    assert_eq!(file, "bad.toml");
    assert_eq!(line, 8, "{message}");
    assert_eq!(field, "supply.curent", "{message}");
    assert!(message.contains("unknown field"), "{message}");
}

#[test]
fn wrong_type_names_the_field() {
    let text = format!("{GOOD_HEAD}[supply]\ncurrent_a = \"lots\"\n[wire]\n");
    let (_, line, field, message) = invalid(&text);
    assert_eq!(line, 7, "{message}");
    assert_eq!(field, "supply.current_a", "{message}");
}

#[test]
fn out_of_range_value_names_the_field() {
    let text = format!("{GOOD_HEAD}[supply]\ncurrent_a = 0.4\n[wire]\ndiameter_m = -1.0\n");
    let (_, line, field, message) = invalid(&text);
    assert_eq!(line, 9, "{message}");
    assert_eq!(field, "wire.diameter_m");
    assert!(message.contains("positive"));
}

#[test]
fn syntax_error_has_a_line() {
    let text = format!("{GOOD_HEAD}[supply\ncurrent_a = 0.4\n");
    let (_, line, _, _) = invalid(&text);
    assert_eq!(line, 6);
}

#[test]
fn inherited_scene_errors_name_the_child_line() {
    let text = "base = \"paper\"\nname = \"x\"\n[mesh]\nbraid_turnz = 1.0\n";
    let (_, line, field, message) = invalid(text);
    assert_eq!(line, 4, "{message}");
    assert_eq!(field, "mesh.braid_turnz", "{message}");
    let text = "base = \"paper\"\n[coil]\nwraps = -2.0\n";
    let (_, line, field, _) = invalid(text);
    assert_eq!((line, field.as_str()), (3, "coil.wraps"));
    let text = "base = \"nothing\"\n";
    let (_, line, field, _) = invalid(text);
    assert_eq!((line, field.as_str()), (1, "base"));
}

#[test]
fn missing_section_dependency_is_reported() {
    let text = format!("{GOOD_HEAD}[ground]\n");
    let (_, line, field, _) = invalid(&text);
    assert_eq!(field, "ground");
    assert_eq!(line, 6);
}

#[test]
fn scene_files_on_disk_parse_like_the_builtins() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    for name in Scene::builtin_names() {
        let from_disk = Scene::from_path(&dir.join(format!("{name}.toml"))).unwrap();
        assert_eq!(from_disk, Scene::builtin(name).unwrap());
    }
    assert!(matches!(
        Scene::from_path(&dir.join("missing.toml")),
        Err(SceneError::Io { .. })
    ));
}
