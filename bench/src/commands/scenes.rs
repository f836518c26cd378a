//! `scenes`: the built-in scenes `--sim` takes, with their channels and active models.

use anyhow::Result;
use meshworm_sim::scene::Scene;
use serde_json::json;

use super::Context;
use crate::output::Table;
use crate::output::table::Align;

/// Runs `scenes`.
pub fn run(ctx: &Context) -> Result<()> {
    let mut scenes = Vec::new();
    for name in Scene::builtin_names() {
        scenes.push((*name, Scene::builtin(name)?));
    }
    if ctx.out.is_json() {
        let rows: Vec<_> = scenes
            .iter()
            .map(|(name, scene)| {
                json!({
                    "name": name,
                    "channels": scene.board.channels,
                    "models": scene.active_models(),
                    "description": scene.description,
                })
            })
            .collect();
        return ctx.out.json(&json!({ "scenes": rows }));
    }
    let mut table = Table::new(&["scene", "channels", "models", "description"]).aligned(&[
        Align::Left,
        Align::Right,
        Align::Left,
        Align::Left,
    ]);
    for (name, scene) in &scenes {
        let channels = scene.board.channels.to_string();
        let models = scene.active_models().join(",");
        table.row(&[
            name,
            channels.as_str(),
            models.as_str(),
            scene.description.as_str(),
        ]);
    }
    ctx.out.say(table);
    Ok(())
}
