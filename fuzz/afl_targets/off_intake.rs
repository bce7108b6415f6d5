//! AFL++ entry point (persistent mode); the checks live in `shadow_volume_fuzz::off_intake`.

fn main() {
    afl::fuzz!(|data: &[u8]| shadow_volume_fuzz::off_intake(data));
}
