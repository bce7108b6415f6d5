//! Runs the README's engine snippet against the library with default features off.

include!(concat!(env!("OUT_DIR"), "/readme_snippet.rs"));

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The snippet's paths are relative to the repository root, as in the README's doctest.
    std::env::set_current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))?;
    readme_snippet()?;
    println!("the README's engine snippet ran");
    Ok(())
}
