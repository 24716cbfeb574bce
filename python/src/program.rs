//! `secmpc.Program`: a compiled program, immutable and shared by the controllers built on it.

use std::sync::Arc;

use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use secmpc::runtime::program::{Pose, Program as RtProgram};

/// A compiled program: the robot's joints, the objects, the phases of the skeleton.
///
/// Get one with `secmpc.compile(path)` or `Program.from_json(text)`.
#[pyclass(frozen, module = "secmpc")]
#[derive(Debug, Clone)]
pub struct Program {
    pub(crate) inner: Arc<RtProgram>,
}

impl From<RtProgram> for Program {
    fn from(p: RtProgram) -> Self {
        Self { inner: Arc::new(p) }
    }
}

/// Two float64 arrays: a pose's position and quaternion, or a sample's `q` and `qdot`.
pub(crate) type ArrayPair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// A pose as Python sees it: `(position [m] ndarray(3), quaternion ndarray(4) as w, x, y, z)`.
fn pose_to_py<'py>(py: Python<'py>, pose: &Pose) -> ArrayPair<'py> {
    (PyArray1::from_slice(py, &pose.translation), PyArray1::from_slice(py, &pose.rotation))
}

#[pymethods]
impl Program {
    /// The configuration's joint names, in order (the order of `q`, `qdot` and `home`).
    #[getter]
    fn joints(&self) -> Vec<String> {
        self.inner.joints.iter().map(|j| j.name.clone()).collect()
    }

    /// The home configuration [rad or m per joint], ndarray(joints).
    #[getter]
    fn home<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_iter(py, self.inner.joints.iter().map(|j| j.home))
    }

    /// The object names, in program order.
    #[getter]
    fn objects(&self) -> Vec<String> {
        self.inner.objects.iter().map(|o| o.name.clone()).collect()
    }

    /// `{name: (position [m] ndarray(3), quaternion ndarray(4) as w, x, y, z)}`: where each
    /// object starts, in the world frame.
    #[getter]
    fn initial_poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for o in &self.inner.objects {
            d.set_item(&o.name, pose_to_py(py, &o.initial_pose))?;
        }
        Ok(d)
    }

    /// The phase names (`label.phase`), in order.
    #[getter]
    fn phases(&self) -> Vec<String> {
        self.inner.phases.iter().map(|p| p.name.clone()).collect()
    }

    /// The program as pretty JSON (what `secmpc compile` writes; `Program.from_json` reads it).
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// Reads a program written by `to_json` (or `secmpc compile`); every index and graph is
    /// checked. Raises `ValueError` for malformed or inconsistent JSON.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        RtProgram::from_json(text).map(Self::from).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    fn __repr__(&self) -> String {
        let p = &self.inner;
        format!(
            "<secmpc.Program {}: {} joints, {} objects, {} phases>",
            p.source.root,
            p.joints.len(),
            p.objects.len(),
            p.phases.len()
        )
    }
}
