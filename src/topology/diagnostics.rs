//! Mesh diagnostics: the counts that decide whether a mesh makes a correct shadow volume.

use super::Topology;
use crate::mesh::Mesh;

/// What a mesh looks like to the shadow-volume pipeline, judged after welding once collapsed
/// triangles are dropped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshDiagnostics {
    /// Vertices as given, before welding.
    pub vertices: usize,
    /// Vertices after welding.
    pub welded_vertices: usize,
    /// Triangles after dropping those that collapsed in the weld.
    pub triangles: usize,
    /// Triangles collapsed by the weld plus remaining zero-area ones (exact test).
    pub degenerate_triangles: usize,
    /// Distinct undirected edges.
    pub edges: usize,
    pub boundary_edges: usize,
    pub non_manifold_edges: usize,
    pub inconsistent_edges: usize,
    /// Vertex-connected components (of vertices used by some triangle).
    pub components: usize,
    /// Every edge manifold and consistently wound.
    pub closed: bool,
    /// V − E + F over the vertices used by some triangle.
    pub euler_characteristic: i64,
    /// Components − χ/2 when closed (the sum of each component's genus); `None` when the mesh
    /// is not closed, or when χ is odd, as pinched (non-manifold) vertices can make it.
    pub genus: Option<i64>,
    /// Negative when the mesh is wound inward.
    pub signed_volume: f64,
}

impl MeshDiagnostics {
    /// Diagnoses a welded mesh. `vertices_before_weld` and `collapsed_triangles` come from the
    /// weld (pass the mesh's own vertex count and 0 when there was none).
    ///
    /// ```
    /// use shadow_volume::{mesh::shapes, topology::{MeshDiagnostics, Topology}};
    ///
    /// let torus = shapes::torus(2.0, 0.5, 24, 12);
    /// let d = MeshDiagnostics::compute(&torus, &Topology::build(&torus), torus.positions().len(), 0);
    /// assert!(d.closed);
    /// assert_eq!((d.euler_characteristic, d.genus), (0, Some(1)));
    /// ```
    pub fn compute(
        welded: &Mesh,
        topology: &Topology,
        vertices_before_weld: usize,
        collapsed_triangles: usize,
    ) -> MeshDiagnostics {
        let positions = welded.positions();
        let triangles = welded.triangles();
        let zero_area = triangles.iter().filter(|t| is_zero_area(t.map(|i| positions[i as usize]))).count();

        let mut used = vec![false; positions.len()];
        let mut components = UnionFind::new(positions.len());
        for t in triangles {
            t.iter().for_each(|&i| used[i as usize] = true);
            components.union(t[0], t[1]);
            components.union(t[1], t[2]);
        }
        let used_vertices = used.iter().filter(|&&u| u).count();
        let component_count =
            (0..positions.len() as u32).filter(|&v| used[v as usize] && components.find(v) == v).count();

        let counts = topology.counts();
        let euler = used_vertices as i64 - counts.edges as i64 + triangles.len() as i64;
        let closed = topology.is_closed();
        let genus = (closed && euler % 2 == 0).then(|| component_count as i64 - euler / 2);

        let origin = welded.bounds().center().as_dvec3();
        let signed_volume = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| positions[i as usize].as_dvec3() - origin);
                a.dot(b.cross(c))
            })
            .sum::<f64>()
            / 6.0;

        MeshDiagnostics {
            vertices: vertices_before_weld,
            welded_vertices: positions.len(),
            triangles: triangles.len(),
            degenerate_triangles: collapsed_triangles + zero_area,
            edges: counts.edges,
            boundary_edges: counts.boundary,
            non_manifold_edges: counts.non_manifold,
            inconsistent_edges: counts.inconsistent,
            components: component_count,
            closed,
            euler_characteristic: euler,
            genus,
            signed_volume,
        }
    }
}

/// Exactly zero area: the cross product vanishes, that is, all three axis projections are
/// exactly collinear (decided with exact predicates, so slivers are not misreported).
fn is_zero_area(p: [glam::Vec3; 3]) -> bool {
    let project = |axes: fn(glam::Vec3) -> [f32; 2]| {
        let [a, b, c] = p.map(|v| {
            let [x, y] = axes(v);
            robust::Coord { x, y }
        });
        robust::orient2d(a, b, c) == 0.0
    };
    project(|v| [v.x, v.y]) && project(|v| [v.y, v.z]) && project(|v| [v.z, v.x])
}

/// Union-find with path halving and union by size, over u32 ids.
struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    fn new(n: usize) -> UnionFind {
        UnionFind { parent: (0..n as u32).collect(), size: vec![1; n] }
    }

    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let grandparent = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = grandparent;
            x = grandparent;
        }
        x
    }

    fn union(&mut self, a: u32, b: u32) {
        let (mut a, mut b) = (self.find(a), self.find(b));
        if a == b {
            return;
        }
        if self.size[a as usize] < self.size[b as usize] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b as usize] = a;
        self.size[a as usize] += self.size[b as usize];
    }
}
