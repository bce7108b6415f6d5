//! Extracts the README's engine snippet (the first Rust block under "Using it from an engine")
//! into a function, so the example runs exactly what the README shows.

use std::path::Path;

fn main() {
    let readme_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md");
    println!("cargo::rerun-if-changed={}", readme_path.display());
    let readme = std::fs::read_to_string(&readme_path).expect("the README is readable");
    let section = readme.split_once("## Using it from an engine").expect("the README has the engine section").1;
    let block = section.split_once("```rust\n").expect("the engine section has a Rust block").1;
    let body = block.split_once("```").expect("the Rust block is closed").0;
    // rustdoc's hidden lines (`# ...`) are the doctest's scaffolding, which the function replaces.
    let visible: String = body
        .lines()
        .filter(|line| !(line.starts_with("# ") || *line == "#"))
        .map(|line| format!("    {line}\n"))
        .collect();
    let source = format!("fn readme_snippet() -> Result<(), Box<dyn std::error::Error>> {{\n{visible}    Ok(())\n}}\n");
    let out = Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("readme_snippet.rs");
    std::fs::write(out, source).expect("OUT_DIR is writable");
}
