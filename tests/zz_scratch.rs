use secmpc::sim::sim::{RunConfig, Simulation};
#[test]
fn scratch() {
    let f = std::env::var("SCRATCH").unwrap();
    let text = std::fs::read_to_string(&f).unwrap();
    let program = secmpc::compile_text(&f, &text).unwrap();
    let mut sim = Simulation::new(&program, RunConfig { duration: 60.0, ..RunConfig::default() }).unwrap();
    let mut last = String::new();
    while let Some(r) = sim.step().unwrap() {
        let w: Vec<String> = r
            .command
            .warnings
            .iter()
            .map(|w| {
                let d = w.describe(&program);
                d.chars().take(150).collect()
            })
            .collect();
        let poses: Vec<String> = r
            .plant
            .object_poses()
            .iter()
            .map(|p| format!("({:.2},{:.2},{:.3})", p.translation[0], p.translation[1], p.translation[2]))
            .collect();
        let line = format!("{} {:?}", program.phases[r.command.phase].name, w);
        if line != last {
            eprintln!("{:.2} {line} {}", r.command.time, poses.join(" "));
            last = line;
        }
    }
}
