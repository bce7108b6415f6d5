//! AFL++ entry point (persistent mode); the checks live in `shadow_volume_fuzz::svol_reader`.

fn main() {
    afl::fuzz!(|data: &[u8]| shadow_volume_fuzz::svol_reader(data));
}
