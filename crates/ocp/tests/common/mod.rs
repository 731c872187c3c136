//! Shared by the integration tests that solve a shipped example problem.

use std::path::Path;

use lgrhp_ocp::io::CycleProblemJson;

/// A shipped example problem (`examples/NAME`).
pub fn example(name: &str) -> CycleProblemJson {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(name);
    let text = std::fs::read_to_string(&path).expect("read the example problem");
    serde_json::from_str(&text).expect("a cycle problem")
}
