//! One feature-graph leaf evaluated on its own, for the Jacobian tests.

use secmpc::runtime::distance::Shapes;
use secmpc::runtime::feature::{EvalContext, Tape};
use secmpc::runtime::kin::{FrameTable, Kinematics};
use secmpc::runtime::program::{FeatureGraph, Node, Op, Program};

/// Frame poses at `q` (objects at their declared poses), with `columns` Jacobian columns.
pub fn table_at(p: &Program, q: &[f64], columns: usize) -> (Kinematics, FrameTable) {
    let kin = Kinematics::new(p);
    let mut table = FrameTable::new(p.scene.frames.len(), columns);
    kin.update_robot(q, &mut table);
    for (o, obj) in p.objects.iter().enumerate() {
        kin.set_object_pose(o, &obj.initial_pose, &mut table);
    }
    (kin, table)
}

/// The value and Jacobian (row-major) of a one-leaf graph at `q`; the local columns are
/// `[q | q̇]` when `qdot` is given (non-empty), else `[q]`.
pub fn eval_leaf(p: &Program, shapes: &Shapes, op: Op, q: &[f64], qdot: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = p.joints.len();
    let columns = if qdot.is_empty() { n } else { 2 * n };
    let (kin, table) = table_at(p, q, columns);
    let graph = FeatureGraph { nodes: vec![Node { op, args: vec![] }], output: 0 };
    let tape = Tape::new(&graph, &p.dofs, kin.scope()).expect("tape");
    let ctx = EvalContext {
        kin: &kin,
        frames: &table,
        dofs: &[],
        dof_offsets: &[],
        dof_columns: &[],
        qdot,
        qdot_column: (!qdot.is_empty()).then_some(n),
        shapes,
    };
    let mut w = tape.work(columns, n);
    tape.eval(&ctx, &mut w);
    (tape.value(&w).to_vec(), tape.jacobian(&w).to_vec())
}
