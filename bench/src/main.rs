//! meshworm-bench (being built).
fn main() {}
