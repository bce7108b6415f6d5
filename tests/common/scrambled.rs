//! A mesh under other numbers, for tests of numbering-independence: include with
//! `#[path = "common/scrambled.rs"] mod scrambled;`.
#![allow(dead_code)]

use shadow_volume::mesh::Mesh;

/// A deterministic generator (xorshift64*), so the scramble is the same on every run.
pub fn generator(seed: u64) -> impl FnMut() -> u64 {
    let mut state = seed | 1;
    move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        state.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
}

/// `mesh` with its vertex ids shuffled (as a scanner leaves them), its faces shuffled and each
/// face's corners rotated (the winding is kept): the same surface under other numbers.
pub fn scrambled(mesh: &Mesh, seed: u64) -> Mesh {
    let mut next = generator(seed);
    let n = mesh.positions().len();
    let mut order: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        order.swap(i, (next() % (i as u64 + 1)) as usize);
    }
    let mut new_id = vec![0u32; n];
    for (new, &old) in order.iter().enumerate() {
        new_id[old as usize] = new as u32;
    }
    let positions = order.iter().map(|&old| mesh.positions()[old as usize]).collect();
    let mut triangles: Vec<[u32; 3]> = mesh
        .triangles()
        .iter()
        .map(|t| {
            let mut t = t.map(|i| new_id[i as usize]);
            t.rotate_left((next() % 3) as usize);
            t
        })
        .collect();
    for i in (1..triangles.len()).rev() {
        triangles.swap(i, (next() % (i as u64 + 1)) as usize);
    }
    Mesh::new(positions, triangles).unwrap()
}
