//! Writes the seed corpora to `fuzz/corpus/<target>/` (gitignored): `cargo run --bin make_seeds`.

use std::path::Path;

fn main() -> std::io::Result<()> {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (target, name, bytes) in shadow_volume_fuzz::seeds(&here.join("../fixtures")) {
        let dir = here.join("corpus").join(target);
        std::fs::create_dir_all(&dir)?;
        std::fs::write(dir.join(&name), &bytes)?;
        println!("{target}/{name}: {} bytes", bytes.len());
    }
    Ok(())
}
