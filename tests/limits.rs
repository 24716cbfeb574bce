//! Joint acceleration limits from the source to the program: the URDF's `<limit
//! acceleration>`, the `max_acceleration (...)` clause, the built-in quadrotor's, the program
//! file (round trip, older files, validation).

use secmpc::runtime::program::Program;

fn compile(text: &str) -> Program {
    secmpc::compile_text("limits.seq", text).unwrap_or_else(|e| panic!("{e}"))
}

fn accelerations(p: &Program) -> Vec<f64> {
    p.joints.iter().map(|j| j.max_acceleration).collect()
}

#[test]
fn limits_come_from_the_urdf_the_clause_or_the_built_in_model() {
    let panda = compile("robot panda = urdf(\"std/robots/panda.urdf\")");
    assert_eq!(accelerations(&panda), [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]);
    let declared = compile("robot panda = urdf(\"std/robots/panda.urdf\") max_acceleration (1, 2, 3, 4, 5, 6, 7)");
    assert_eq!(accelerations(&declared), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
    let one_for_all = compile("robot bot = point(2) max_acceleration (2.5)");
    assert_eq!(accelerations(&one_for_all), [2.5, 2.5]);
    assert_eq!(accelerations(&compile("robot bot = point(3)")), [f64::INFINITY; 3]);
    let drone = compile("robot drone = quadrotor()");
    let per_axis = 8.0 / 3f64.sqrt();
    assert!(accelerations(&drone).iter().all(|a| (a - per_axis).abs() < 1e-12), "{:?}", accelerations(&drone));
    // The box of per-axis limits lies in the plant's 8 m/s² ball.
    assert!((3.0 * per_axis * per_axis).sqrt() <= 8.0 + 1e-12);
}

#[test]
fn the_program_file_carries_the_limits_and_older_files_load_unlimited() {
    let p = compile("robot panda = urdf(\"std/robots/panda.urdf\")");
    let json = p.to_json();
    let back = Program::from_json(&json).expect("round trip");
    assert_eq!(accelerations(&back), accelerations(&p));
    // A file written before the field existed: no `max_acceleration` anywhere.
    let unlimited = compile("robot bot = point(2)");
    let old = unlimited.to_json();
    assert!(!old.contains("max_acceleration"), "an unlimited joint writes no field");
    let limited = compile("robot bot = point(2) max_acceleration (3)").to_json();
    assert!(limited.contains("max_acceleration"));
    assert_eq!(accelerations(&Program::from_json(&old).expect("loads")), [f64::INFINITY; 2]);
    for bad in [0.0, -1.0, f64::NAN] {
        let mut q = p.clone();
        q.joints[3].max_acceleration = bad;
        assert!(q.validate().is_err(), "max_acceleration = {bad} must be invalid");
    }
}

#[test]
fn a_mimic_joints_acceleration_limit_narrows_its_drivers() {
    // `follower = 2 · driver`: its 6 rad/s² allow the driver 3; the driver's own 5 is wider.
    let urdf = r#"<robot name="arm">
  <link name="base"/><link name="a"/><link name="b"/>
  <joint name="driver" type="revolute"><parent link="base"/><child link="a"/>
    <limit lower="-1" upper="1" velocity="2" acceleration="5"/></joint>
  <joint name="follower" type="revolute"><parent link="a"/><child link="b"/>
    <limit lower="-2" upper="2" velocity="2" acceleration="6"/><mimic joint="driver" multiplier="2"/></joint>
</robot>"#;
    let loader = secmpc::loader()
        .with_file("arm.urdf", urdf.as_bytes().to_vec())
        .with_file("arm.seq", b"robot arm = urdf(\"arm.urdf\")".to_vec());
    let c = secmpc::compiler::compile(std::path::Path::new("arm.seq"), &loader);
    let p = c.program.unwrap_or_else(|| panic!("{:?}", c.diagnostics));
    assert_eq!(accelerations(&p), [3.0]);
}
