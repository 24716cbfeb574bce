//! The reach-K skeleton of the scaling benchmark and the long-skeleton tests: the Panda's
//! tool centre point through K spheres drawn from a fixed seed inside its workspace — radius
//! 0.35–0.65 m from the base axis, azimuth ±1 rad, height 0.2–0.6 m. The targets of a
//! shorter skeleton are the first ones of a longer one.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// The `.seq` text of a K-target reach from seed 7.
pub fn reach_text(k: usize) -> String {
    let mut rng = StdRng::seed_from_u64(7);
    let mut text = String::from(
        "import std.reach\nrobot panda = urdf(\"std/robots/panda.urdf\") home (0, -0.785, 0, -2.356, 0, 1.571, 0.785)\n",
    );
    for i in 0..k {
        let (r, a, z) = (rng.random_range(0.35..0.65), rng.random_range(-1.0..1.0f64), rng.random_range(0.2..0.6));
        text.push_str(&format!("object t{i} shape sphere(0.02) at ({:.3}, {:.3}, {z:.3})\n", r * a.cos(), r * a.sin()));
    }
    text.push_str("skeleton {\n");
    for i in 0..k {
        text.push_str(&format!("  reach(tool: panda.tcp, target: t{i})\n"));
    }
    text.push_str("}\n");
    text
}
